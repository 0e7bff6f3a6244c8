"""What the XBee gateway says and hears on Zenoh: its keys and its three messages. No I/O.

Every key lives under the game's namespace (protocol/keys.py), in `gateway/`:

    chaincatch/<game>/gateway/goal      coordinator (hardware barrier) -> gateway: CycleGoal
    chaincatch/<game>/gateway/done      gateway -> coordinator, monitor: MovesReport per cycle
    chaincatch/<game>/gateway/health    gateway -> monitor: HealthReport (each robot's link)
    chaincatch/<game>/gateway/alive     liveliness token of the gateway

A message is a msgpack map with the game protocol's envelope ``{"v": 1, "t": kind,
"game": id}`` (protocol/messages.py) and its own fields, one `encode` and one decode per
kind; a decode validates every field and raises `MessageRejected` with the counter's reason.
docs/robots.md describes each message for the monitor's and the robots' side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeAlias

import msgpack

from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    MAX_AGENTS,
    MAX_COORD,
    VERSION,
    MessageRejected,
    check_envelope,
    unpack,
)

MAX_REASON = 200  # characters of a failure's reason
HEALTH_VALUE = (int, float, str, bool)


def goal_key(game: str) -> str:
    return f"{keys.prefix(game)}/gateway/goal"


def done_key(game: str) -> str:
    return f"{keys.prefix(game)}/gateway/done"


def health_key(game: str) -> str:
    return f"{keys.prefix(game)}/gateway/health"


def alive_key(game: str) -> str:
    return f"{keys.prefix(game)}/gateway/alive"


@dataclass(frozen=True)
class CycleGoal:
    """Where every robot must stand after cycle `step` (ids index `positions`).

    The hardware barrier publishes it after the cycle's moves are applied, before the
    next state goes out, again every half second until the gateway reports the cycle.
    """

    KIND = "goal"
    game: str
    step: int
    positions: tuple[tuple[int, int], ...]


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


GatewayMessage: TypeAlias = CycleGoal | MovesReport | HealthReport


def encode(msg: GatewayMessage) -> bytes:
    body: dict[str, Any] = {"v": VERSION, "t": msg.KIND, "game": msg.game}
    if isinstance(msg, CycleGoal):
        body.update(step=msg.step, positions=[list(p) for p in msg.positions])
    elif isinstance(msg, MovesReport):
        body.update(
            cycle=msg.cycle, done=[list(d) for d in msg.done], failed=[list(f) for f in msg.failed]
        )
    else:
        body.update(
            cycle=msg.cycle,
            port_up=msg.port_up,
            robots=msg.robots,
            bad_messages=msg.bad_messages,
            radio_resets=msg.radio_resets,
            port_losses=msg.port_losses,
        )
    packed: bytes = msgpack.packb(body, use_bin_type=True)
    return packed


# --- decode ----------------------------------------------------------------------------------


def _field(data: dict[str, Any], key: str) -> Any:
    if key not in data:
        raise MessageRejected("malformed", f"{data.get('t')} lacks {key!r}")
    return data[key]


def _int(value: Any, what: str, lo: int, hi: int) -> int:
    if type(value) is not int:
        raise MessageRejected("malformed", f"{what} must be an integer, got {value!r}")
    if not lo <= value <= hi:
        raise MessageRejected("out-of-range", f"{what} = {value} is not within {lo}..{hi}")
    return value


def _list(value: Any, what: str, limit: int = MAX_AGENTS) -> list[Any]:
    if not isinstance(value, list) or len(value) > limit:
        raise MessageRejected("malformed", f"{what} must be a list of <= {limit} items")
    return value


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not keys.NAME_PATTERN.fullmatch(value):
        raise MessageRejected("malformed", f"{what} {value!r} is not a robot name")
    return value


def _cell(value: Any, what: str) -> tuple[int, int]:
    if not isinstance(value, list) or len(value) != 2:
        raise MessageRejected("malformed", f"{what} must be [x, y]")
    return _int(value[0], what, 0, MAX_COORD), _int(value[1], what, 0, MAX_COORD)


def decode_goal(raw: bytes, game: str) -> CycleGoal:
    data = unpack(raw)
    check_envelope(data, CycleGoal.KIND, game)
    step = _int(_field(data, "step"), "step", 0, 1 << 31)
    cells = tuple(_cell(p, "position") for p in _list(_field(data, "positions"), "positions"))
    return CycleGoal(game, step, cells)


def decode_report(raw: bytes, game: str) -> MovesReport:
    data = unpack(raw)
    check_envelope(data, MovesReport.KIND, game)
    cycle = _int(_field(data, "cycle"), "cycle", 0, 1 << 31)
    done = []
    for item in _list(_field(data, "done"), "done"):
        if not isinstance(item, list) or len(item) != 3:
            raise MessageRejected("malformed", "a done entry is [name, x, y]")
        done.append((_name(item[0], "done robot"), *_cell(item[1:], "done cell")))
    failed = []
    for item in _list(_field(data, "failed"), "failed"):
        if not isinstance(item, list) or len(item) != 2 or not isinstance(item[1], str):
            raise MessageRejected("malformed", "a failed entry is [name, reason]")
        failed.append((_name(item[0], "failed robot"), item[1][:MAX_REASON]))
    return MovesReport(game, cycle, tuple(done), tuple(failed))


def decode_health(raw: bytes, game: str) -> HealthReport:
    data = unpack(raw)
    check_envelope(data, HealthReport.KIND, game)
    robots = _field(data, "robots")
    if not isinstance(robots, dict) or len(robots) > MAX_AGENTS:
        raise MessageRejected("malformed", "robots must be a map of robot name to counters")
    for name, counters in robots.items():
        _name(name, "health robot")
        if not isinstance(counters, dict) or not all(
            isinstance(k, str) and isinstance(v, HEALTH_VALUE) for k, v in counters.items()
        ):
            raise MessageRejected("malformed", f"health of {name} must map names to scalars")
    port_up = _field(data, "port_up")
    if not isinstance(port_up, bool):
        raise MessageRejected("malformed", "port_up must be true or false")
    counts = [
        _int(data.get(k, 0), k, 0, 1 << 62) for k in ("bad_messages", "radio_resets", "port_losses")
    ]
    return HealthReport(
        game, _int(_field(data, "cycle"), "cycle", 0, 1 << 31), port_up, robots, *counts
    )
