"""Monitor frames: the trace's lines (SPEC section 4) as the monitor receives them.

A frame is a plain dict, one of three kinds named by its "type":

- ``header``: the trace header (version 1: arena, D, r1, r2, params, agents);
- ``step``: one cycle after its moves and catches (positions, roles, chain, catches,
  rejected, missed);
- ``result``: the result object of the game.

Every frame may carry ``"game"`` (the game id; several games can share one source). A step
frame may carry optional extras that a live source adds and a trace does not have:

- ``"leader"``, ``"target"``: agent ids (-1 or absent: none), D10;
- ``"presence"``: ``{robot name: "alive" | "missing"}``;
- ``"decision_ms"``: ``{robot name: milliseconds}``, each agent's decision time;
- ``"link_health"``: ``{robot name: str | number | {key: scalar}}``, the gateway's view;
- ``"skipped"``: how many step frames the server folded into this one (set by the hub).

The checks here serve the trace reader and the server alike: a bad frame raises
`ProtocolError` with a message that says which key is wrong, never a KeyError.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.errors import ProtocolError

Frame = dict[str, Any]

TRACE_VERSION = 1
FRAME_TYPES = ("header", "step", "result")
ROLES = ("catcher", "escapee", "chain")
ROLE_SET = frozenset(ROLES)
PRESENCE = ("alive", "missing")

HEADER_KEYS = ("seed", "width", "height", "diameter", "r1", "r2", "max_steps", "params", "agents")
STEP_LISTS = ("positions", "roles", "chain", "catches", "rejected", "missed")
EVENT_LISTS = ("catches", "rejected", "missed")  # what coalescing must never lose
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
    if not isinstance(frame["params"], Mapping):
        raise ProtocolError("header 'params' must be an object")
    _check_agents(frame["agents"], frame["width"], frame["height"])


def _check_agents(agents: Any, width: int, height: int) -> None:
    if not isinstance(agents, list) or not agents:
        raise ProtocolError("header 'agents' must be a non-empty list")
    for index, agent in enumerate(agents):
        if not isinstance(agent, Mapping):
            raise ProtocolError(f"header agent {index} must be an object")
        for key in ("id", "name", "x", "y", "role"):
            if key not in agent:
                raise ProtocolError(f"header agent {index} lacks {key!r}")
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
    _check_events(frame["rejected"], n, f"step {step} rejected")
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


def _check_ids(ids: list[Any], n: int, where: str) -> None:
    for agent in ids:
        if not _is_int(agent) or not 0 <= agent < n:
            raise ProtocolError(f"{where}: {agent!r} is not an agent id (0..{n - 1})")


def _check_events(events: list[Any], n: int, where: str) -> None:
    for event in events:
        if not isinstance(event, Mapping):
            raise ProtocolError(f"{where}: an event is an object, got {event!r}")
        _check_ids([event.get("by"), event.get("caught")], n, where)


def _check_extras(frame: Mapping[str, Any], n: int, step: int) -> None:
    for key in ("leader", "target"):
        value = frame.get(key)
        if value is not None and value != -1:
            _check_ids([value], n, f"step {step} {key}")
    for key in ROBOT_MAPS:
        value = frame.get(key)
        if value is not None and not isinstance(value, Mapping):
            raise ProtocolError(f"step {step}: {key!r} must map robot names to values")
    for name, state in (frame.get("presence") or {}).items():
        if state not in PRESENCE:
            raise ProtocolError(
                f"step {step}: presence of {name!r} is {state!r}, not 'alive' or 'missing'"
            )
    for name, ms in (frame.get("decision_ms") or {}).items():
        if not _is_number(ms):
            raise ProtocolError(
                f"step {step}: decision_ms of {name!r} must be a number, got {ms!r}"
            )


def check_result(frame: Mapping[str, Any]) -> None:
    """The result object: at least whether the game finished and its Tc."""
    if not isinstance(frame.get("finished"), bool):
        finished = frame.get("finished")
        raise ProtocolError(f"result 'finished' must be true or false, got {finished!r}")
    if not _is_int(frame.get("steps")):
        raise ProtocolError(f"result 'steps' must be an integer, got {frame.get('steps')!r}")


def merge_steps(older: Mapping[str, Any], newer: Mapping[str, Any]) -> Frame:
    """One step frame standing for two: the newer state, with the older one's events kept.

    A client that cannot take every frame gets the latest positions, but the catches,
    rejected catches and missed moves of the frames it skipped are carried into the one
    it gets, in order, so its timeline stays complete.
    """
    merged = dict(newer)
    for key in EVENT_LISTS:
        merged[key] = list(older.get(key, [])) + list(newer.get(key, []))
    merged["skipped"] = int(older.get("skipped", 0)) + 1 + int(newer.get("skipped", 0))
    return merged
