"""One conformance test run over every strategy (STYLE habit 13).

For every escapee strategy, chain strategy and catch-by case: each agent's choice is a
legal move (one cell, never a wall, never a cell occupied at the snapshot), the same
snapshot gives the same choice, and deciding for all agents at once gives what each
agent decides alone (as it does in its own process).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from chaincatch.agent.strategies import decide
from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.protocol.params import CATCH_BY, CHAIN_STRATEGIES, ESCAPEE_STRATEGIES, make_params
from chaincatch.protocol.state import GameState, is_wall

COMBINATIONS = list(itertools.product(ESCAPEE_STRATEGIES, CHAIN_STRATEGIES, CATCH_BY))


def assert_legal(state: GameState, chosen: np.ndarray) -> None:
    step = np.abs(chosen - state.positions).max(axis=1)
    assert (step <= 1).all(), "a move is at most one cell"
    moved = step == 1
    assert not is_wall(state.params, chosen[:, 0], chosen[:, 1]).any(), "never into a wall"
    assert not state.blocked_grid[chosen[moved, 0], chosen[moved, 1]].any(), "never occupied"
    if not state.params.allow_stay:
        free = ~state.blocked_grid[
            state.positions[:, None, 0] + np.array([1, 1, 0, -1, -1, -1, 0, 1]),
            state.positions[:, None, 1] + np.array([0, 1, 1, 1, 0, -1, -1, -1]),
        ]
        assert moved[free.any(axis=1)].all(), "an agent with a free neighbour moves"


@pytest.mark.parametrize(("escapee", "chain", "catch_by"), COMBINATIONS)
def test_every_strategy_conforms(escapee: str, chain: str, catch_by: str) -> None:
    p = make_params(
        agents=14, width=24, height=24, escapee=escapee, chain=chain, catch_by=catch_by, seed=7
    )
    state = start_game(p)
    ids = np.arange(state.n)
    for _ in range(120):
        chosen = decide(state, ids)
        assert_legal(state, chosen)
        assert np.array_equal(chosen, decide(state, ids)), "deterministic"
        alone = np.concatenate([decide(state, [int(i)]) for i in ids])
        assert np.array_equal(chosen, alone), "all at once equals one at a time"
        state = apply_cycle(state, chosen).state
        if state.over:
            break


def test_a_robot_may_override_the_strategy_for_itself() -> None:
    p = make_params(agents=8, width=24, height=24, escapee="naive", seed=3)
    state = start_game(p)
    escapee = int(state.escapees[0])
    own = decide(state, [escapee], escapee="k-circle")
    assert np.array_equal(
        own,
        decide(
            GameState(
                make_params(agents=8, width=24, height=24, escapee="k-circle", seed=3),
                state.step,
                state.positions,
                state.roles,
            ),
            [escapee],
        ),
    )
