"""Scenario files (TOML): an arena, parameters and hand-placed agents.

    [arena]
    width = 30
    height = 30

    [params]            # any game parameter, under its SPEC name
    diameter = 3
    escapee = "k-circle"

    [[agents]]          # one table per agent, in id order
    x = 15
    y = 15
    role = "catcher"    # or "escapee"; exactly one catcher
    name = "alpha"      # optional

Values given on the command line win over the scenario's.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from chaincatch.coordinator.engine import Placement
from chaincatch.errors import ScenarioError
from chaincatch.protocol.state import CATCHER, ESCAPEE

START_ROLES = {"catcher": CATCHER, "escapee": ESCAPEE}


def load_scenario(path: str | Path) -> tuple[dict[str, Any], Placement]:
    """The scenario's parameters (arena included) and its placement."""
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario file {path} is not valid TOML: {exc}") from None
    return parse_scenario(data, str(path))


def parse_scenario(
    data: dict[str, Any], where: str = "scenario"
) -> tuple[dict[str, Any], Placement]:
    unknown = set(data) - {"arena", "params", "agents"}
    if unknown:
        raise ScenarioError(
            f"{where}: unknown section(s) {', '.join(sorted(unknown))}; "
            "use [arena], [params] and [[agents]]"
        )
    params = dict(data.get("params", {}))
    arena = data.get("arena", {})
    for key in ("width", "height"):
        if key in arena:
            params[key] = arena[key]
    agents = data.get("agents")
    if not isinstance(agents, list) or not agents:
        raise ScenarioError(f"{where}: no [[agents]]; give each agent x, y and role")
    cells, roles, names = [], [], []
    for i, agent in enumerate(agents):
        try:
            cells.append((int(agent["x"]), int(agent["y"])))
            roles.append(START_ROLES[agent.get("role", "escapee")])
        except KeyError as exc:
            raise ScenarioError(
                f"{where}: agent {i} needs x and y, and a role of "
                f"'catcher' or 'escapee' (problem: {exc})"
            ) from None
        except (TypeError, ValueError):
            raise ScenarioError(f"{where}: agent {i} has a non-integer x or y") from None
        names.append(str(agent.get("name", f"robot-{i}")))
    if len(set(names)) != len(names):
        raise ScenarioError(f"{where}: two agents share a name; names must be unique")
    params["agents"] = len(cells)
    return params, Placement(tuple(cells), tuple(roles), tuple(names))
