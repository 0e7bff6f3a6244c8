"""Monitor frames: the trace's lines (docs/rules.md §4) as the monitor receives them.

A frame is a plain dict, one of these kinds named by its "type":

- ``header``: the trace header (version 1: arena, D, r1, r2, params, agents);
- ``step``: one cycle after its moves and catches (positions, roles, chain, catches,
  rejected, missed);
- ``result``: the result object of the game;
- ``poses`` and ``image``, live only: where the overhead camera saw each robot
  (``{"frame", "time", "robots": {name: {"seen", "x", "y", "heading", "confidence"}}}``,
  x and y in cells) and its latest frame (``{"frame", "time", "jpeg": base64 text}``),
  from the camera's `ObservedPoses` and `CameraImage` (protocol/messages.py).

Every frame may carry ``"game"`` (the game id; several games can share one source). A step
frame may carry optional extras that a live source adds and a trace does not have:

- ``"leader"``, ``"target"``: agent ids (-1 or absent: none), docs/rules.md, D10;
- ``"presence"``: ``{robot name: "alive" | "missing"}``;
- ``"decision_ms"``: ``{robot name: milliseconds}``, each agent's decision time;
- ``"link_health"``: ``{robot name: str | number | {key: scalar}}``, the gateway's view;
- ``"skipped"``: how many step frames the server folded into this one (set by the hub).
- ``"dropped"``: how many events (catches, rejected catches, missed moves) of the game
  before it a coordinator's history had no room for (protocol/feed_history.py).

- ``"explain"``: per agent, null or its decision term by term (a ``--explain`` trace);
- ``"trap"``: the first cycle of the two-state loop the game is in (set by the record).

The checks here serve the trace reader and the server alike: a bad frame raises
`ProtocolError` with a message that says which key is wrong, never a KeyError. They check
every field a view shows, each for its type and range, so that no view is handed a string
where it expects a number (the page puts strings in as text only; see static/app.js) and
no frame of a hostile publisher can take the page down. Keys a view does not know are let
through and never shown.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.errors import ProtocolError
from chaincatch.protocol.feed_history import EVENT_LISTS as EVENT_LISTS
from chaincatch.protocol.feed_history import fold_into as fold_into
from chaincatch.protocol.feed_history import merge_steps as merge_steps

Frame = dict[str, Any]

TRACE_VERSION = 1
FRAME_TYPES = ("header", "step", "result", "poses", "image")
CAMERA_TYPES = ("poses", "image")  # the camera's: only the latest of each matters
POSE_NUMBERS = ("x", "y", "heading", "confidence")
MAX_JPEG_TEXT = 4 * 1024 * 1024  # base64 characters: a camera frame, not a film
BASE64 = re.compile(r"[A-Za-z0-9+/]*={0,2}")
ROLES = ("catcher", "escapee", "chain")
ROLE_SET = frozenset(ROLES)
PRESENCE = ("alive", "missing")

HEADER_KEYS = ("seed", "width", "height", "diameter", "r1", "r2", "max_steps", "params", "agents")
STEP_LISTS = ("positions", "roles", "chain", "catches", "rejected", "missed")
ROBOT_MAPS = ("presence", "decision_ms", "link_health")


def frame_type(frame: Any) -> str:
    """The frame's kind, or ProtocolError if it is not a frame at all."""
    if not isinstance(frame, Mapping):
        raise ProtocolError(f"a frame is a JSON object, got {type(frame).__name__}")
    kind = frame.get("type")
    if kind not in FRAME_TYPES:
        expected = ", ".join(FRAME_TYPES)
        raise ProtocolError(f"unknown frame type {kind!r}; expected one of {expected}")
    return str(kind)


def game_of(frame: Mapping[str, Any]) -> str:
    game = frame.get("game", DEFAULT_GAME)
    if not isinstance(game, str) or not game:
        raise ProtocolError(f"'game' must be a non-empty string, got {game!r}")
    return game


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def check_header(frame: Mapping[str, Any]) -> None:
    """A trace header of version 1 with an arena, D, r1, r2, params and agents."""
    version = frame.get("version")
    if version != TRACE_VERSION:
        raise ProtocolError(
            f"trace version {version!r} is not supported: this monitor reads version "
            f"{TRACE_VERSION}; write the trace again with this release of chaincatch"
        )
    missing = [key for key in HEADER_KEYS if key not in frame]
    if missing:
        raise ProtocolError(f"header lacks {', '.join(missing)}")
    for key in ("width", "height", "max_steps"):
        if not _is_int(frame[key]) or frame[key] < 1:
            raise ProtocolError(f"header {key!r} must be a positive integer, got {frame[key]!r}")
    for key in ("diameter", "r1", "r2"):
        if not _is_number(frame[key]):
            raise ProtocolError(f"header {key!r} must be a number, got {frame[key]!r}")
    if not _is_int(frame["seed"]):
        raise ProtocolError(f"header 'seed' must be an integer, got {_short(frame['seed'])}")
    _check_params(frame["params"])
    if "rate" in frame and not _is_number(frame["rate"]):
        raise ProtocolError(f"header 'rate' must be a number, got {_short(frame['rate'])}")
    if "hardware" in frame and not isinstance(frame["hardware"], bool):
        raise ProtocolError("header 'hardware' must be true or false")
    if "started" in frame and not _is_number(frame["started"]):
        raise ProtocolError(f"header 'started' must be a time, got {_short(frame['started'])}")
    _check_agents(frame["agents"], frame["width"], frame["height"])


PARAM_TEXT = ("escapee", "chain", "catch_by")
PARAM_NUMBERS = ("k", "slope_leg", "link_slack")  # what the page draws with


def _check_params(params: Any) -> None:
    if not isinstance(params, Mapping):
        raise ProtocolError("header 'params' must be an object")
    for key in PARAM_TEXT:
        if key in params and not isinstance(params[key], str):
            raise ProtocolError(f"header params {key!r} must be text, got {_short(params[key])}")
    for key in PARAM_NUMBERS:
        if key in params and not _is_number(params[key]):
            raise ProtocolError(
                f"header params {key!r} must be a number, got {_short(params[key])}"
            )


def _check_agents(agents: Any, width: int, height: int) -> None:
    if not isinstance(agents, list) or not agents:
        raise ProtocolError("header 'agents' must be a non-empty list")
    for index, agent in enumerate(agents):
        if not isinstance(agent, Mapping):
            raise ProtocolError(f"header agent {index} must be an object")
        for key in ("id", "name", "x", "y", "role"):
            if key not in agent:
                raise ProtocolError(f"header agent {index} lacks {key!r}")
        if not isinstance(agent["name"], str) or not agent["name"]:
            raise ProtocolError(f"header agent {index}: 'name' must be text, got {agent['name']!r}")
        if agent["id"] != index:
            raise ProtocolError(
                f"header agent {index} has id {agent['id']!r}; ids must be 0..n-1 in order"
            )
        _check_cell(agent["x"], agent["y"], width, height, f"header agent {index}")
        _check_role(agent["role"], f"header agent {index}")


def _check_cell(x: Any, y: Any, width: int, height: int, where: str) -> None:
    if not (_is_int(x) and _is_int(y)):
        raise ProtocolError(f"{where}: a cell is two integers, got {x!r}, {y!r}")
    if not (0 <= x < width and 0 <= y < height):
        raise ProtocolError(f"{where}: cell ({x}, {y}) is outside the {width} x {height} arena")


def _check_role(role: Any, where: str) -> None:
    if role not in ROLES:
        raise ProtocolError(f"{where}: unknown role {role!r}; expected one of {', '.join(ROLES)}")


def check_step(frame: Mapping[str, Any], header: Mapping[str, Any]) -> None:
    """A step frame that fits its header: one position and role per agent, known ids."""
    step: Any = frame.get("step")
    if not _is_int(step) or step < 1:
        raise ProtocolError(f"step frame 'step' must be an integer >= 1, got {step!r}")
    for key in STEP_LISTS:
        if not isinstance(frame.get(key), list):
            raise ProtocolError(f"step {step}: {key!r} must be a list, got {frame.get(key)!r}")
    n = len(header["agents"])
    _check_positions(frame["positions"], n, header, step)
    if len(frame["roles"]) != n:
        raise ProtocolError(f"step {step}: {len(frame['roles'])} roles for {n} agents")
    if not ROLE_SET.issuperset(frame["roles"]):
        for agent, role in enumerate(frame["roles"]):
            _check_role(role, f"step {step} agent {agent}")
    _check_ids(frame["chain"], n, f"step {step} chain")
    _check_ids(frame["missed"], n, f"step {step} missed")
    _check_events(frame["catches"], n, f"step {step} catches")
    _check_events(frame["rejected"], n, f"step {step} rejected", reason=True)
    _check_extras(frame, n, step)


def _check_positions(positions: list[Any], n: int, header: Mapping[str, Any], step: int) -> None:
    if len(positions) != n:
        raise ProtocolError(f"step {step}: {len(positions)} positions for {n} agents")
    width, height = header["width"], header["height"]
    for agent, cell in enumerate(positions):
        # one fast test per agent (a 100-agent game at 50 cycles/s); the details on failure
        if (
            type(cell) is list
            and len(cell) == 2
            and type(cell[0]) is int
            and type(cell[1]) is int
            and 0 <= cell[0] < width
            and 0 <= cell[1] < height
        ):
            continue
        if not isinstance(cell, list) or len(cell) != 2:
            raise ProtocolError(f"step {step} agent {agent}: a position is [x, y], got {cell!r}")
        _check_cell(cell[0], cell[1], width, height, f"step {step} agent {agent}")


def _check_ids(ids: list[Any], n: int | None, where: str) -> None:
    """Agent ids in 0..n-1 (n None: any id >= 0, for a result read without its header)."""
    for agent in ids:
        if not _is_int(agent) or agent < 0 or (n is not None and agent >= n):
            span = f"0..{n - 1}" if n is not None else ">= 0"
            raise ProtocolError(f"{where}: {_short(agent)} is not an agent id ({span})")


def _check_events(events: Any, n: int | None, where: str, reason: bool = False) -> None:
    """Catches (or, with `reason`, rejected catches): {step, by, caught[, reason]}."""
    if not isinstance(events, list):
        raise ProtocolError(f"{where} must be a list, got {_short(events)}")
    for event in events:
        if not isinstance(event, Mapping):
            raise ProtocolError(f"{where}: an event is an object, got {_short(event)}")
        step: Any = event.get("step")
        if not _is_int(step) or step < 0:
            raise ProtocolError(f"{where}: an event's 'step' is a cycle, got {_short(step)}")
        _check_ids([event.get("by"), event.get("caught")], n, where)
        if "reason" in event and not isinstance(event["reason"], str):
            raise ProtocolError(f"{where}: 'reason' must be text, got {_short(event['reason'])}")
        if reason and "reason" not in event:
            raise ProtocolError(f"{where}: a rejected catch lacks its 'reason'")


def _short(value: Any) -> str:
    """A value for an error message, cut short (a hostile frame can be long)."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_extras(frame: Mapping[str, Any], n: int, step: int) -> None:
    for key in ("leader", "target"):
        value = frame.get(key)
        if value is not None and value != -1:
            _check_ids([value], n, f"step {step} {key}")
    for key in ("skipped", "trap", "dropped"):
        value = frame.get(key)
        if value is not None and (not _is_int(value) or value < 0):
            raise ProtocolError(f"step {step}: {key!r} must be a count, got {_short(value)}")
    for key in ROBOT_MAPS:
        value = frame.get(key)
        if value is not None and not isinstance(value, Mapping):
            raise ProtocolError(f"step {step}: {key!r} must map robot names to values")
    for name, state in (frame.get("presence") or {}).items():
        if state not in PRESENCE:
            raise ProtocolError(
                f"step {step}: presence of {_short(name)} is {_short(state)}, "
                "not 'alive' or 'missing'"
            )
    for name, ms in (frame.get("decision_ms") or {}).items():
        if not _is_number(ms):
            raise ProtocolError(
                f"step {step}: decision_ms of {_short(name)} must be a number, got {_short(ms)}"
            )
    for name, health in (frame.get("link_health") or {}).items():
        _check_health(health, f"step {step}: link_health of {_short(name)}")
    if frame.get("explain") is not None:
        _check_explain(frame["explain"], n, f"step {step} explain")


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, str | int | float | bool)


def _check_health(health: Any, where: str) -> None:
    """A gateway's word on a robot's link: a scalar, or a map of named scalars."""
    if _is_scalar(health):
        return
    if isinstance(health, Mapping) and all(
        isinstance(k, str) and _is_scalar(v) for k, v in health.items()
    ):
        return
    raise ProtocolError(f"{where} must be a value or a map of values, got {_short(health)}")


def _check_explain(explain: Any, n: int, where: str) -> None:
    """Per agent: null, or {strategy, cells, blocked, cost, terms, measures, chosen, why}."""
    if not isinstance(explain, list) or len(explain) != n:
        raise ProtocolError(f"{where} must be a list of one entry per agent")
    for agent, entry in enumerate(explain):
        if entry is not None:
            _check_decision(entry, f"{where} agent {agent}")


def _check_decision(entry: Any, where: str) -> None:
    if not isinstance(entry, Mapping):
        raise ProtocolError(f"{where}: a decision is an object, got {_short(entry)}")
    for key in ("strategy", "why"):
        if not isinstance(entry.get(key), str):
            raise ProtocolError(f"{where}: {key!r} must be text, got {_short(entry.get(key))}")
    cells = entry.get("cells")
    if not isinstance(cells, list) or not all(_is_pair(c) for c in cells):
        raise ProtocolError(f"{where}: 'cells' must be a list of [x, y]")
    if not _is_pair(entry.get("chosen")):
        raise ProtocolError(f"{where}: 'chosen' must be [x, y], got {_short(entry.get('chosen'))}")
    blocked = entry.get("blocked")
    if not isinstance(blocked, list) or len(blocked) != len(cells):
        raise ProtocolError(f"{where}: 'blocked' must have one flag per cell")
    if not all(isinstance(b, bool) for b in blocked):
        raise ProtocolError(f"{where}: 'blocked' must be true or false per cell")
    _check_costs(entry.get("cost"), len(cells), f"{where} cost")
    for key in ("terms", "measures"):
        table = entry.get(key, {})
        if not isinstance(table, Mapping):
            raise ProtocolError(f"{where}: {key!r} must map names to costs")
        for name, costs in table.items():
            if not isinstance(name, str):
                raise ProtocolError(f"{where}: {key!r} names must be text")
            _check_costs(costs, len(cells), f"{where} {key} {_short(name)}")


def _is_pair(cell: Any) -> bool:
    return isinstance(cell, list) and len(cell) == 2 and all(_is_int(v) for v in cell)


def _check_costs(costs: Any, count: int, where: str) -> None:
    """One cost per candidate cell: a number, or null (infinite)."""
    if not isinstance(costs, list) or len(costs) != count:
        raise ProtocolError(f"{where}: one cost per candidate cell")
    if not all(c is None or _is_number(c) for c in costs):
        raise ProtocolError(f"{where}: a cost is a number or null")


RESULT_TEXT = ("escapee", "chain", "catch_by")
RESULT_COUNTS = ("steps", "missed_moves")


def check_result(frame: Mapping[str, Any], header: Mapping[str, Any] | None = None) -> None:
    """The result object (docs/rules.md §4), field by field; agent ids against `header`."""
    if not isinstance(frame.get("finished"), bool):
        finished = frame.get("finished")
        raise ProtocolError(f"result 'finished' must be true or false, got {_short(finished)}")
    for key in RESULT_COUNTS:
        value = frame.get(key, 0)
        if not _is_int(value) or value < 0:
            raise ProtocolError(f"result {key!r} must be an integer >= 0, got {_short(value)}")
    n = len(header["agents"]) if header is not None else None
    for key, value in frame.items():
        _check_result_field(key, value, n)


def _check_result_field(key: str, value: Any, n: int | None) -> None:
    """One field of the result beyond 'finished' and the counts, if it is one we show."""
    if key == "catches":
        _check_events(value, n, "result 'catches'")
    elif key == "rejected_catches":
        _check_events(value, n, "result 'rejected_catches'", reason=True)
    elif key == "chain_order":
        if not isinstance(value, list):
            raise ProtocolError(f"result 'chain_order' must be a list, got {_short(value)}")
        _check_ids(value, n, "result 'chain_order'")
    elif key in RESULT_TEXT and not isinstance(value, str):
        raise ProtocolError(f"result {key!r} must be text, got {_short(value)}")
    elif key in ("agents", "seed", "cycles") and not _is_int(value):
        raise ProtocolError(f"result {key!r} must be an integer, got {_short(value)}")
    elif key == "stopped" and not isinstance(value, bool):
        raise ProtocolError(f"result 'stopped' must be true or false, got {_short(value)}")
    elif key == "params" and not isinstance(value, Mapping):
        raise ProtocolError("result 'params' must be an object")


def check_camera(frame: Mapping[str, Any]) -> None:
    """A camera frame (``poses`` or ``image``): its frame number, time and content."""
    kind = frame.get("type")
    number: Any = frame.get("frame")
    if not _is_int(number) or number < 0:
        raise ProtocolError(f"{kind} 'frame' must be a frame number, got {_short(number)}")
    if not _is_number(frame.get("time")):
        raise ProtocolError(f"{kind} 'time' must be seconds, got {_short(frame.get('time'))}")
    if kind == "image":
        jpeg = frame.get("jpeg")
        if not isinstance(jpeg, str) or len(jpeg) > MAX_JPEG_TEXT or not BASE64.fullmatch(jpeg):
            raise ProtocolError("image 'jpeg' must be a JPEG in base64 text")
        if not jpeg.startswith("/9j/"):  # FF D8 FF: the JPEG signature
            raise ProtocolError("image 'jpeg' is not a JPEG")
        return
    robots = frame.get("robots")
    if not isinstance(robots, Mapping):
        raise ProtocolError("poses 'robots' must map robot names to poses")
    for name, pose in robots.items():
        if not isinstance(name, str) or not isinstance(pose, Mapping):
            raise ProtocolError(f"poses of {_short(name)}: a pose is an object")
        if not isinstance(pose.get("seen"), bool):
            raise ProtocolError(f"poses of {_short(name)}: 'seen' must be true or false")
        for key in POSE_NUMBERS:
            if not _is_number(pose.get(key)):
                raise ProtocolError(f"poses of {_short(name)}: {key!r} must be a number")
