"""The messages of a game over Zenoh: immutable values, one encode and one decode each.

Every message is a msgpack map with three envelope fields, then its own:

    {"v": 1, "t": <kind>, "game": <game id>, ...}

`encode(msg)` packs any message; `decode(kind, raw, game, bounds)` unpacks bytes that must
be a message of that `kind` for that game and validates every field (types, ranges, ids
within the game's agent count, cells within the arena). Anything else raises
`MessageRejected` with a short `reason` ("malformed", "version", "kind", "other-game",
"out-of-range", ...); the receiving loop then counts it in a `Rejections` and logs it, and
goes on: a bad message never crashes a process. Staleness (a move for another cycle) and
foreign moves (a token that is not the robot's) are judged by the coordinator, which alone
knows the cycle and the tokens; they are counted the same way.

The same holds for the messages between the coordinator and the XBee gateway (`GameStart`,
`CycleGoal`, `MovesReport`, `HealthReport`): every message between processes is one of
these. `docs/protocol.md` describes each message for a newcomer.
"""

from __future__ import annotations

import logging
import math
from collections import Counter
from dataclasses import dataclass
from typing import Any, TypeAlias, TypeVar

import msgpack

from chaincatch.errors import ConfigError, ProtocolError
from chaincatch.protocol.keys import NAME_PATTERN
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import NO_AGENT, ROLE_NAMES, GameState

VERSION = 1
MAX_MESSAGE = 1 << 20  # bytes; a state of 1000 agents is about 12 kB
MAX_AGENTS = 10_000
MAX_COORD = 1 << 16
TOKEN_CHARS = 32
MAX_STEP = 1 << 31
MAX_REASON = 200  # characters of a robot's failure kept from a report
HEALTH_VALUE = (int, float, str, bool)

log = logging.getLogger("chaincatch.protocol")


class MessageRejected(ProtocolError):
    """A message that fails validation; `reason` is the counter's name for it."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


@dataclass(frozen=True)
class Bounds:
    """What a game's messages must fit: its agent count and its arena."""

    agents: int
    width: int
    height: int

    @classmethod
    def of(cls, params: Params) -> Bounds:
        return cls(params.agents, params.width, params.height)


# --- the messages --------------------------------------------------------------------------


@dataclass(frozen=True)
class JoinRequest:
    """A robot asks the coordinator for its seat: by name (the query on `join`)."""

    KIND = "join"
    game: str
    name: str


@dataclass(frozen=True)
class JoinReply:
    """The coordinator's answer: the robot's id, its secret token, where and what it is now.

    `cycle` is the next cycle to be played (1 at the start); `x`, `y` and `role` are the
    robot's cell and role at that moment (its start cell before the game begins).
    """

    KIND = "seat"
    game: str
    name: str
    id: int
    token: str
    cycle: int
    x: int
    y: int
    role: str
    params: Params
    names: tuple[str, ...]


GAME_OVER = "the game is over"  # a JoinRefused's reason when the game has ended


@dataclass(frozen=True)
class JoinRefused:
    """No seat: an unknown robot name, or a game that is over (`reason` GAME_OVER)."""

    KIND = "refused"
    game: str
    name: str
    reason: str


@dataclass(frozen=True)
class SeatDeclined:
    """A robot turns its seat down, and says why: it cannot play the game's strategies
    (a plugin it does not have). The coordinator says so at once, and names the reason if
    the game cannot start without that robot; it goes on waiting (anyone may send one)."""

    KIND = "declined"
    game: str
    name: str
    reason: str  # at most MAX_REASON characters


@dataclass(frozen=True)
class StateMsg:
    """The snapshot every agent decides from, published before cycle `step + 1`."""

    KIND = "state"
    game: str
    step: int
    positions: tuple[tuple[int, int], ...]
    roles: tuple[int, ...]
    chain: tuple[int, ...]
    leader: int
    target: int
    grace: tuple[tuple[int, int], ...]

    @property
    def cycle(self) -> int:
        """The cycle this state asks moves for."""
        return self.step + 1

    @classmethod
    def of(cls, game: str, state: GameState) -> StateMsg:
        return cls(
            game,
            state.step,
            tuple(map(tuple, state.positions.tolist())),
            tuple(state.roles.tolist()),
            tuple(state.chain),
            state.leader,
            state.target,
            tuple(sorted(state.grace)),
        )

    def to_state(self, params: Params, names: tuple[str, ...] = ()) -> GameState:
        return GameState.from_wire(params, self._wire_state(), names)

    def _wire_state(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "positions": [c for cell in self.positions for c in cell],
            "roles": list(self.roles),
            "chain": list(self.chain),
            "leader": self.leader,
            "target": self.target,
            "grace": [list(link) for link in self.grace],
        }


@dataclass(frozen=True)
class MoveMsg:
    """Robot `id`'s chosen cell for `cycle`, signed with its token; how long it took to decide."""

    KIND = "move"
    game: str
    cycle: int
    id: int
    token: str
    x: int
    y: int
    decide_us: int = 0


@dataclass(frozen=True)
class EventsMsg:
    """What cycle `cycle` did: catches (by, caught), rejected (by, caught, reason), missed ids."""

    KIND = "events"
    game: str
    cycle: int
    catches: tuple[tuple[int, int], ...] = ()
    rejected: tuple[tuple[int, int, str], ...] = ()
    missed: tuple[int, ...] = ()


@dataclass(frozen=True)
class GameOverMsg:
    """The game is over (or was stopped: `aborted`), with its result object (docs/rules.md §4).

    `aborted` is the wire's name for what the result object calls `"stopped"`: both are true
    together (coordinator/node.py sets them at one place)."""

    KIND = "over"
    game: str
    cycle: int
    result: dict[str, Any]
    aborted: bool = False


# --- the coordinator and the XBee gateway ---------------------------------------------


@dataclass(frozen=True)
class GameStart:
    """Where every robot stands now, what it is, and the cycle: what a gateway starts from.

    `step` is the last cycle played (0 before the first); the next goal is for `step + 1`.
    The coordinator publishes it once before the first cycle and answers it on `start` at
    any time with the game as it is then, so that a gateway that arrives or restarts
    mid-game starts its robots where they are now, not on their start cells.
    """

    KIND = "start"
    game: str
    step: int
    width: int
    height: int
    names: tuple[str, ...]  # by id
    positions: tuple[tuple[int, int], ...]  # by id
    roles: tuple[str, ...]  # by id: catcher, escapee or chain

    @classmethod
    def of(cls, game: str, state: GameState) -> GameStart:
        return cls(
            game,
            state.step,
            state.params.width,
            state.params.height,
            tuple(state.names),
            tuple(map(tuple, state.positions.tolist())),
            tuple(ROLE_NAMES[r] for r in state.roles.tolist()),
        )

    @property
    def bounds(self) -> Bounds:
        return Bounds(len(self.names), self.width, self.height)


@dataclass(frozen=True)
class CycleGoal:
    """Where every robot must stand after cycle `step` (ids index `positions`).

    In hardware mode the coordinator publishes it after the cycle's moves are applied,
    before the next state goes out, and again every resend until the gateway reports the
    cycle. `roles` (by id, after the cycle) is what a robot that reboots is started with
    again; empty from a coordinator that did not send them.
    """

    KIND = "goal"
    game: str
    step: int
    positions: tuple[tuple[int, int], ...]
    roles: tuple[str, ...] = ()


@dataclass(frozen=True)
class MovesReport:
    """Cycle `cycle`'s moves (0: the starts): who finished where, who failed and why."""

    KIND = "moves-done"
    game: str
    cycle: int
    done: tuple[tuple[str, int, int], ...] = ()  # (robot name, x, y) it reports standing at
    failed: tuple[tuple[str, str], ...] = ()  # (robot name, reason)

    @property
    def robots(self) -> frozenset[str]:
        return frozenset(n for n, _, _ in self.done) | frozenset(n for n, _ in self.failed)


@dataclass(frozen=True)
class HealthReport:
    """Each robot's link counters (the monitor's `link_health` map) and the port's state."""

    KIND = "link-health"
    game: str
    cycle: int  # the last cycle the gateway sent moves for
    port_up: bool
    robots: dict[str, dict[str, Any]]  # robot name -> {counter: int | float | str | bool}
    bad_messages: int = 0  # messages the gateway rejected so far
    radio_resets: int = 0  # modem status "reset" frames from the base station
    port_losses: int = 0  # times the serial port disappeared


@dataclass(frozen=True)
class RobotPose:
    """Where the camera saw one robot: continuous x, y in cells (cell (cx, cy) covers
    cx <= x < cx + 1), its heading in degrees counter-clockwise from +x, and how sure it is
    (0 to 1). A robot not seen in the frame has seen False and zeros elsewhere.
    """

    seen: bool
    x: float = 0.0
    y: float = 0.0
    heading: float = 0.0
    confidence: float = 0.0

    @property
    def cell(self) -> tuple[int, int]:
        return (math.floor(self.x), math.floor(self.y))


@dataclass(frozen=True)
class ObservedPoses:
    """One camera frame's robots (`chaincatch camera`): frame number, its time in seconds
    (the camera's clock, from its first frame) and each robot of the robot file by name.
    """

    KIND = "observed-poses"
    game: str
    frame: int
    time: float  # seconds ("t" is the envelope's kind)
    robots: dict[str, RobotPose]


@dataclass(frozen=True)
class CameraImage:
    """The camera's latest frame with its detections drawn on it, as a JPEG, for the page
    and Foxglove (a few a second at most; the poses go in ObservedPoses, every frame)."""

    KIND = "camera-image"
    game: str
    frame: int
    time: float
    jpeg: bytes


Message: TypeAlias = (
    JoinRequest
    | JoinReply
    | JoinRefused
    | SeatDeclined
    | StateMsg
    | MoveMsg
    | EventsMsg
    | GameOverMsg
    | GameStart
    | CycleGoal
    | MovesReport
    | HealthReport
    | ObservedPoses
    | CameraImage
)
M = TypeVar("M", bound=Message)


# --- encode ----------------------------------------------------------------------------------


def encode(msg: Message) -> bytes:
    body: dict[str, Any] = {"v": VERSION, "t": msg.KIND}
    for name, value in vars(msg).items():
        body[name] = _plain(value)
    packed: bytes = msgpack.packb(body, use_bin_type=True)
    return packed


def _plain(value: Any) -> Any:
    if isinstance(value, RobotPose):
        return [value.seen, value.x, value.y, value.heading, value.confidence]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, Params):
        return value.to_dict()
    if isinstance(value, tuple):
        if value and isinstance(value[0], tuple):
            return [list(v) for v in value]  # cells, pairs, rejected catches: two levels
        return list(value)
    return value


# --- decode ----------------------------------------------------------------------------------


def unpack(raw: bytes) -> dict[str, Any]:
    """The msgpack map in `raw`, or MessageRejected("malformed")."""
    if not isinstance(raw, bytes | bytearray | memoryview):
        raise MessageRejected("malformed", f"a message is bytes, got {type(raw).__name__}")
    if len(raw) > MAX_MESSAGE:
        raise MessageRejected("malformed", f"{len(raw)} bytes is more than {MAX_MESSAGE}")
    try:
        data = msgpack.unpackb(bytes(raw), raw=False, strict_map_key=True, use_list=True)
    except (ValueError, TypeError, msgpack.UnpackException, RecursionError) as exc:
        raise MessageRejected("malformed", f"not msgpack ({type(exc).__name__})") from None
    if not isinstance(data, dict):
        raise MessageRejected("malformed", f"a message is a map, got {type(data).__name__}")
    return data


def decode(kind: type[M], raw: bytes, game: str, bounds: Bounds | None = None) -> M:
    """A validated message of `kind` for `game`, or MessageRejected with the reason."""
    data = unpack(raw)
    check_envelope(data, kind.KIND, game)
    return build_message(kind, data, bounds)


def check_envelope(data: dict[str, Any], kind: str, game: str) -> None:
    if data.get("v") != VERSION:
        raise MessageRejected(
            "version", f"version {data.get('v')!r}, this release speaks {VERSION}"
        )
    if data.get("t") != kind:
        raise MessageRejected("kind", f"expected a {kind!r} message, got {data.get('t')!r}")
    if data.get("game") != game:
        raise MessageRejected("other-game", f"message of game {data.get('game')!r}, not {game!r}")


def build_message(kind: type[M], data: dict[str, Any], bounds: Bounds | None) -> M:
    """Build `kind` from an unpacked map whose envelope was checked."""
    builder = _BUILDERS[kind.KIND]
    try:
        msg = builder(data, bounds)
    except MessageRejected:
        raise
    except KeyError as exc:
        raise MessageRejected("malformed", f"{kind.KIND} lacks {exc.args[0]!r}") from None
    assert isinstance(msg, kind)
    return msg


# One set of validators for every message: each takes the value and what it is (for the reason).


def _int(value: Any, what: str, lo: int, hi: int) -> int:
    if type(value) is not int:  # not a bool, not a float
        raise MessageRejected("malformed", f"{what!r} must be an integer, got {value!r}")
    if not lo <= value <= hi:
        raise MessageRejected("out-of-range", f"{what!r} = {value} is not within {lo}..{hi}")
    return value


def _str(value: Any, what: str, limit: int = 200) -> str:
    if not isinstance(value, str) or len(value) > limit:
        raise MessageRejected("malformed", f"{what!r} must be a string of <= {limit} chars")
    return value


def _name(value: Any, what: str) -> str:
    if not NAME_PATTERN.fullmatch(_str(value, what)):
        raise MessageRejected("malformed", f"{what!r} = {value!r} is not a robot name")
    return str(value)


def _bool(value: Any, what: str) -> bool:
    if not isinstance(value, bool):
        raise MessageRejected("malformed", f"{what!r} must be true or false")
    return value


def _list(value: Any, what: str, limit: int) -> list[Any]:
    if not isinstance(value, list) or len(value) > limit:
        raise MessageRejected("malformed", f"{what!r} must be a list of <= {limit} items")
    return value


def _map(value: Any, what: str, limit: int = MAX_AGENTS) -> dict[Any, Any]:
    if not isinstance(value, dict) or len(value) > limit:
        raise MessageRejected("malformed", f"{what!r} must be a map of <= {limit} entries")
    return value


def _ints(values: list[Any], what: str, lo: int, hi: int) -> tuple[int, ...]:
    """Integers within lo..hi (checked in bulk: a state carries hundreds of them)."""
    if not all(type(v) is int for v in values):
        raise MessageRejected("malformed", f"{what!r} must hold integers only")
    if values and (min(values) < lo or max(values) > hi):
        raise MessageRejected("out-of-range", f"{what!r} holds a value outside {lo}..{hi}")
    return tuple(values)


def _arena(bounds: Bounds | None) -> tuple[int, int]:
    """The largest x and y a cell may have."""
    if bounds is None:
        return MAX_COORD, MAX_COORD
    return bounds.width - 1, bounds.height - 1


def _cell(value: Any, what: str, bounds: Bounds | None) -> tuple[int, int]:
    if not isinstance(value, list) or len(value) != 2:
        raise MessageRejected("malformed", f"{what!r} must be [x, y], got {value!r}")
    hx, hy = _arena(bounds)
    return _int(value[0], f"{what} x", 0, hx), _int(value[1], f"{what} y", 0, hy)


def _cells(values: list[Any], n: int, bounds: Bounds | None) -> tuple[tuple[int, int], ...]:
    if len(values) != n:
        raise MessageRejected("malformed", f"{len(values)} cells for {n} agents")
    if not all(type(cell) is list and len(cell) == 2 for cell in values):
        raise MessageRejected("malformed", "a cell is [x, y]")
    hx, hy = _arena(bounds)
    _ints([cell[0] for cell in values], "x", 0, hx)
    _ints([cell[1] for cell in values], "y", 0, hy)
    return tuple((cell[0], cell[1]) for cell in values)


def _pair(value: Any, last: int) -> tuple[int, int]:
    if not isinstance(value, list) or len(value) != 2:
        raise MessageRejected("malformed", f"a link is [a, b], got {value!r}")
    a, b = _ints(value, "link", 0, last)
    return (a, b)


def _entry(value: Any, size: int, shape: str) -> list[Any]:
    """One entry of a list of fixed-size entries (a rejected catch, a robot's result)."""
    if not isinstance(value, list) or len(value) != size:
        raise MessageRejected("malformed", f"an entry is {shape}, got {value!r}")
    return value


def _token(value: Any) -> str:
    token = _str(value, "token", TOKEN_CHARS)
    if not token:
        raise MessageRejected("malformed", "empty token")
    return token


def _last_id(bounds: Bounds | None) -> int:
    return (bounds.agents if bounds else MAX_AGENTS) - 1


def _step(value: Any, what: str = "step", first: int = 0) -> int:
    return _int(value, what, first, MAX_STEP)


# --- one builder per kind ---------------------------------------------------------------


def _join(data: dict[str, Any], bounds: Bounds | None) -> JoinRequest:
    return JoinRequest(data["game"], _name(data["name"], "name"))


def _seat(data: dict[str, Any], bounds: Bounds | None) -> JoinReply:
    params_data = data["params"]
    if not isinstance(params_data, dict):
        raise MessageRejected("malformed", "'params' must be a map")
    try:
        params = Params.from_dict(params_data)
    except (ConfigError, TypeError, ValueError) as exc:
        raise MessageRejected("out-of-range", f"params: {exc}") from None
    names = tuple(_name(n, "name") for n in _list(data["names"], "names", MAX_AGENTS))
    if len(names) != params.agents:
        raise MessageRejected("malformed", f"{len(names)} names for {params.agents} agents")
    role = _str(data["role"], "role")
    if role not in ROLE_NAMES:
        raise MessageRejected("out-of-range", f"unknown role {role!r}")
    return JoinReply(
        data["game"],
        _name(data["name"], "name"),
        _int(data["id"], "id", 0, params.agents - 1),
        _token(data["token"]),
        _int(data["cycle"], "cycle", 1, params.max_steps + 1),
        _int(data["x"], "x", 0, params.width - 1),
        _int(data["y"], "y", 0, params.height - 1),
        role,
        params,
        names,
    )


def _refused(data: dict[str, Any], bounds: Bounds | None) -> JoinRefused:
    return JoinRefused(
        data["game"], _str(data["name"], "name"), _str(data["reason"], "reason", 1000)
    )


def _declined(data: dict[str, Any], bounds: Bounds | None) -> SeatDeclined:
    return SeatDeclined(
        data["game"], _name(data["name"], "name"), _str(data["reason"], "reason", MAX_REASON)
    )


def _state(data: dict[str, Any], bounds: Bounds | None) -> StateMsg:
    n_max = bounds.agents if bounds else MAX_AGENTS
    roles = _ints(_list(data["roles"], "roles", n_max), "roles", 0, len(ROLE_NAMES) - 1)
    n = len(roles)
    if bounds and n != bounds.agents:
        raise MessageRejected("out-of-range", f"{n} roles for a game of {bounds.agents} agents")
    positions = _cells(_list(data["positions"], "positions", n_max), n, bounds)
    last = n - 1
    chain = _ints(_list(data["chain"], "chain", n), "chain", 0, last)
    if len(set(chain)) != len(chain):
        raise MessageRejected("malformed", "an agent appears twice in the chain")
    grace = tuple(_pair(link, last) for link in _list(data["grace"], "grace", n_max))
    return StateMsg(
        data["game"],
        _step(data["step"]),
        positions,
        roles,
        chain,
        _int(data["leader"], "leader", NO_AGENT, last),
        _int(data["target"], "target", NO_AGENT, last),
        grace,
    )


def _move(data: dict[str, Any], bounds: Bounds | None) -> MoveMsg:
    hx, hy = _arena(bounds)
    return MoveMsg(
        data["game"],
        _step(data["cycle"], "cycle", 1),
        _int(data["id"], "id", 0, _last_id(bounds)),
        _token(data["token"]),
        _int(data["x"], "x", 0, hx),
        _int(data["y"], "y", 0, hy),
        _int(data["decide_us"], "decide_us", 0, 1 << 40),
    )


def _events(data: dict[str, Any], bounds: Bounds | None) -> EventsMsg:
    last = _last_id(bounds)
    catches = tuple(_pair(c, last) for c in _list(data["catches"], "catches", MAX_AGENTS))
    rejected = []
    for item in _list(data["rejected"], "rejected", MAX_AGENTS):
        by, caught, reason = _entry(item, 3, "[by, caught, reason]")
        by, caught = _pair([by, caught], last)
        rejected.append((by, caught, _str(reason, "reason")))
    missed = _ints(_list(data["missed"], "missed", MAX_AGENTS), "missed", 0, last)
    return EventsMsg(
        data["game"], _step(data["cycle"], "cycle", 1), catches, tuple(rejected), missed
    )


def _over(data: dict[str, Any], bounds: Bounds | None) -> GameOverMsg:
    result = data["result"]
    if not isinstance(result, dict):
        raise MessageRejected("malformed", "'result' must be a map")
    aborted = _bool(data["aborted"], "aborted")
    return GameOverMsg(data["game"], _step(data["cycle"], "cycle"), result, aborted)


def _start(data: dict[str, Any], bounds: Bounds | None) -> GameStart:
    names = tuple(_name(n, "name") for n in _list(data["names"], "names", MAX_AGENTS))
    arena = Bounds(
        len(names),
        _int(data["width"], "width", 1, MAX_COORD),
        _int(data["height"], "height", 1, MAX_COORD),
    )
    if len(set(names)) != len(names):
        raise MessageRejected("malformed", "a robot name appears twice")
    positions = _cells(_list(data["positions"], "positions", MAX_AGENTS), len(names), arena)
    roles = tuple(_str(r, "role") for r in _list(data["roles"], "roles", MAX_AGENTS))
    if len(roles) != len(names) or not set(roles) <= set(ROLE_NAMES):
        raise MessageRejected("out-of-range", f"roles must be one of {ROLE_NAMES} per robot")
    return GameStart(
        data["game"], _step(data["step"]), arena.width, arena.height, names, positions, roles
    )


def _goal(data: dict[str, Any], bounds: Bounds | None) -> CycleGoal:
    values = _list(data["positions"], "positions", bounds.agents if bounds else MAX_AGENTS)
    positions = _cells(values, bounds.agents if bounds else len(values), bounds)
    roles = tuple(_str(r, "role") for r in _list(data.get("roles", []), "roles", MAX_AGENTS))
    if roles and (len(roles) != len(positions) or not set(roles) <= set(ROLE_NAMES)):
        raise MessageRejected("out-of-range", f"roles must be one of {ROLE_NAMES} per robot")
    return CycleGoal(data["game"], _step(data["step"]), positions, roles)


def _report(data: dict[str, Any], bounds: Bounds | None) -> MovesReport:
    done = []
    for item in _list(data["done"], "done", MAX_AGENTS):
        name, x, y = _entry(item, 3, "[robot name, x, y]")
        done.append((_name(name, "done robot"), *_cell([x, y], "done cell", bounds)))
    failed = []
    for item in _list(data["failed"], "failed", MAX_AGENTS):
        name, reason = _entry(item, 2, "[robot name, reason]")
        if not isinstance(reason, str):
            raise MessageRejected("malformed", "a failed entry's reason must be a string")
        failed.append((_name(name, "failed robot"), reason[:MAX_REASON]))
    return MovesReport(data["game"], _step(data["cycle"], "cycle"), tuple(done), tuple(failed))


def _health(data: dict[str, Any], bounds: Bounds | None) -> HealthReport:
    robots = _map(data["robots"], "robots")
    for name, counters in robots.items():
        _name(name, "health robot")
        if not all(
            isinstance(k, str) and isinstance(v, HEALTH_VALUE)
            for k, v in _map(counters, f"health of {name}", 64).items()
        ):
            raise MessageRejected("malformed", f"health of {name} must map names to scalars")
    counts = [
        _int(data.get(k, 0), k, 0, 1 << 62) for k in ("bad_messages", "radio_resets", "port_losses")
    ]
    return HealthReport(
        data["game"],
        _step(data["cycle"], "cycle"),
        _bool(data["port_up"], "port_up"),
        robots,
        *counts,
    )


def _float(value: Any, what: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not lo <= value <= hi:
        raise MessageRejected("out-of-range", f"{what} must be a number from {lo} to {hi}")
    return float(value)


def _pose(value: Any, name: str) -> RobotPose:
    seen, x, y, heading, confidence = _entry(value, 5, "[seen, x, y, heading, confidence]")
    return RobotPose(
        _bool(seen, f"{name}'s seen"),
        _float(x, f"{name}'s x", -MAX_COORD, MAX_COORD),
        _float(y, f"{name}'s y", -MAX_COORD, MAX_COORD),
        _float(heading, f"{name}'s heading", -360.0, 360.0),
        _float(confidence, f"{name}'s confidence", 0.0, 1.0),
    )


def _poses(data: dict[str, Any], bounds: Bounds | None) -> ObservedPoses:
    robots = {
        _name(name, "observed robot"): _pose(pose, name)
        for name, pose in _map(data["robots"], "robots").items()
    }
    return ObservedPoses(
        data["game"],
        _step(data["frame"], "frame"),
        _float(data["time"], "time", 0.0, float(1 << 40)),
        robots,
    )


def _image(data: dict[str, Any], bounds: Bounds | None) -> CameraImage:
    jpeg = data["jpeg"]
    if not isinstance(jpeg, bytes) or not jpeg.startswith(b"\xff\xd8"):
        raise MessageRejected("malformed", "a camera image must be JPEG bytes")
    return CameraImage(
        data["game"],
        _step(data["frame"], "frame"),
        _float(data["time"], "time", 0.0, float(1 << 40)),
        jpeg,
    )


_BUILDERS: dict[str, Any] = {
    JoinRequest.KIND: _join,
    JoinReply.KIND: _seat,
    JoinRefused.KIND: _refused,
    SeatDeclined.KIND: _declined,
    StateMsg.KIND: _state,
    MoveMsg.KIND: _move,
    EventsMsg.KIND: _events,
    GameOverMsg.KIND: _over,
    GameStart.KIND: _start,
    CycleGoal.KIND: _goal,
    MovesReport.KIND: _report,
    HealthReport.KIND: _health,
    ObservedPoses.KIND: _poses,
    CameraImage.KIND: _image,
}


def kind_of(raw: bytes) -> tuple[str, dict[str, Any]]:
    """The kind of an unpacked message and its map (for a key that carries several kinds)."""
    data = unpack(raw)
    kind = data.get("t")
    if kind not in _BUILDERS:
        raise MessageRejected("kind", f"unknown message kind {kind!r}")
    return str(kind), data


# --- counting what was rejected ----------------------------------------------------------


class Rejections:
    """Counts rejected messages by reason and logs them (the first few of each reason)."""

    LOG_FIRST = 5
    EXPECTED = frozenset({"stale"})

    def __init__(self, who: str) -> None:
        self.who = who
        self.counts: Counter[str] = Counter()

    def note(self, error: MessageRejected, source: str) -> None:
        self.counts[error.reason] += 1
        seen = self.counts[error.reason]
        if seen <= self.LOG_FIRST or seen % 1000 == 0:
            # a stale move is expected after the state was sent again: not a warning
            level = logging.INFO if error.reason in self.EXPECTED else logging.WARNING
            log.log(level, "%s rejected a message on %s (%s, #%d)", self.who, source, error, seen)

    @property
    def total(self) -> int:
        return sum(self.counts.values())
