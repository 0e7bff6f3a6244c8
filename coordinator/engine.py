"""The game loop in one process: start a game, run its cycles, make its result.

`simulate` is `chaincatch simulate`; the Zenoh coordinator runs the same `start_game`,
`apply_cycle` and `result_object`, only with the moves coming from agent processes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from chaincatch.agent import plugins
from chaincatch.agent.strategies import decide
from chaincatch.compiled import core_name
from chaincatch.coordinator.rules import Catch, Cycle, RejectedCatch, apply_cycle, choose_leader
from chaincatch.errors import ScenarioError
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import CATCHER, ESCAPEE, GameState, default_names
from chaincatch.protocol.trap import TrapWatch

START_SALT = 0x57A7


@dataclass(frozen=True)
class Placement:
    """Hand-placed start cells and roles (from a scenario file), with optional names."""

    cells: tuple[tuple[int, int], ...]
    roles: tuple[int, ...]
    names: tuple[str, ...] = ()


def random_start(p: Params) -> Placement:
    """Distinct random free cells from the game seed; agent 0 is the catcher."""
    rng = np.random.default_rng([p.seed, START_SALT])
    inner_w, inner_h = p.width - 2, p.height - 2
    flat = rng.choice(inner_w * inner_h, size=p.agents, replace=False)
    cells = tuple((int(f // inner_h) + 1, int(f % inner_h) + 1) for f in flat)
    roles = (CATCHER,) + (ESCAPEE,) * (p.agents - 1)
    return Placement(cells, roles)


def start_game(p: Params, placement: Placement | None = None) -> GameState:
    """The state at step 0: every agent placed, the catcher's target chosen."""
    placement = placement or random_start(p)
    check_placement(p, placement)
    positions = np.asarray(placement.cells, dtype=np.int64)
    roles = np.asarray(placement.roles, dtype=np.int8)
    catcher = int(np.flatnonzero(roles == CATCHER)[0])
    leader, target = choose_leader(p, positions, roles, (), catcher)
    names = placement.names or default_names(p.agents)
    return GameState(p, 0, positions, roles, (), leader, target, frozenset(), names)


def check_placement(p: Params, placement: Placement) -> None:
    if len(placement.cells) != p.agents or len(placement.roles) != p.agents:
        raise ScenarioError(
            f"the scenario places {len(placement.cells)} agents but the game has {p.agents}"
        )
    if sum(r == CATCHER for r in placement.roles) != 1:
        raise ScenarioError(
            'a game starts with exactly one catcher; give one agent role = "catcher"'
        )
    seen: dict[tuple[int, int], int] = {}
    for i, (x, y) in enumerate(placement.cells):
        if not (0 < x < p.width - 1 and 0 < y < p.height - 1):
            raise ScenarioError(
                f"agent {i} at ({x}, {y}) is in a wall or outside the "
                f"{p.width} x {p.height} arena; cells 1..{p.width - 2} x 1..{p.height - 2} are free"
            )
        if (x, y) in seen:
            raise ScenarioError(
                f"agents {seen[(x, y)]} and {i} are both at ({x}, {y}); move one of them"
            )
        seen[(x, y)] = i


def decide_all(state: GameState) -> np.ndarray:
    """Every agent's chosen cell, as the agent processes would choose them."""
    return decide(state, np.arange(state.n))


def cycles(state: GameState) -> Iterator[Cycle]:
    """Play `state` to the end, one cycle at a time."""
    while not state.over:
        cycle = apply_cycle(state, decide_all(state))
        yield cycle
        state = cycle.state


@dataclass
class Record:
    """What a game did so far, to build its result object."""

    catches: list[Catch] = field(default_factory=list)
    rejected: list[RejectedCatch] = field(default_factory=list)
    missed_moves: int = 0
    trap: TrapWatch = field(default_factory=TrapWatch)

    def add(self, cycle: Cycle) -> None:
        self.catches.extend(cycle.catches)
        self.rejected.extend(cycle.rejected)
        self.missed_moves += len(cycle.missed)
        self.trap.see(cycle.state)


def result_object(final: GameState, record: Record) -> dict[str, Any]:
    """The result object (docs/rules.md §4), and which core played ("core": a key of ours, as
    "stopped" and "cycles" are: "numba" for the compiled kernels, "numpy" for the reference)."""
    p = final.params
    finished = final.escapees.size == 0
    return {
        "finished": bool(finished),
        "steps": record.catches[-1].step if finished and record.catches else p.max_steps,
        "agents": final.n,
        "escapee": p.escapee,
        "chain": p.chain,
        "catch_by": p.catch_by,
        "seed": p.seed,
        "catches": [c.to_dict() for c in record.catches],
        "rejected_catches": [r.to_dict() for r in record.rejected],
        "chain_order": list(final.chain),
        "missed_moves": record.missed_moves,
        "params": p.to_dict(),
        "core": core_name(final.n),
    }


def simulate(
    p: Params,
    placement: Placement | None = None,
    on_cycle: Callable[[Cycle], None] | None = None,
    on_start: Callable[[GameState], None] | None = None,
) -> dict[str, Any]:
    """One whole game in this process; returns the result object."""
    return play_game(p, placement, on_cycle, on_start)[0]


def play_game(
    p: Params,
    placement: Placement | None = None,
    on_cycle: Callable[[Cycle], None] | None = None,
    on_start: Callable[[GameState], None] | None = None,
) -> tuple[dict[str, Any], Record]:
    """One whole game in this process: the result object and the record (trap included)."""
    plugins.require(p.escapee, p.chain)
    state = start_game(p, placement)
    if on_start:
        on_start(state)
    record = Record()
    for cycle in cycles(state):
        record.add(cycle)
        if on_cycle:
            on_cycle(cycle)
        state = cycle.state
    return result_object(state, record), record
