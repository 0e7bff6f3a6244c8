"""The compiled core (agent/kernels.py, the `fast` extra) against the numpy reference.

Every strategy combination, and random games (Hypothesis), played with both: the same
moves every cycle, and so the same trace and result.
"""

from __future__ import annotations

import itertools
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from test_properties import games

from chaincatch.agent import strategies as S
from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.coordinator.trace import step_line
from chaincatch.protocol.params import (
    CATCH_BY,
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    Params,
    make_params,
)
from chaincatch.protocol.state import GameState

pytest.importorskip("numba")

Decide = Callable[[GameState, np.ndarray], np.ndarray]


def play(p: Params, decide: Decide) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """The moves and the trace's step lines of a whole game decided by `decide`."""
    state = start_game(p)
    moves, lines = [], []
    while not state.over:
        chosen = decide(state, np.arange(state.n))
        cycle = apply_cycle(state, chosen)
        moves.append(chosen)
        lines.append(step_line(cycle))
        state = cycle.state
    return moves, lines


def assert_same_game(p: Params) -> None:
    ref_moves, ref_lines = play(p, S.decide_reference)
    moves, lines = play(p, S.decide)
    assert len(moves) == len(ref_moves)
    for step, (a, b) in enumerate(zip(moves, ref_moves, strict=True)):
        assert np.array_equal(a, b), f"cycle {step + 1}: {p.escapee}/{p.chain}/{p.catch_by}"
    assert lines == ref_lines


def test_the_compiled_path_is_taken() -> None:
    assert S._kernels() is not None


@pytest.mark.parametrize(
    ("escapee", "chain", "catch_by"),
    list(itertools.product(ESCAPEE_STRATEGIES, CHAIN_STRATEGIES, CATCH_BY)),
)
def test_every_combination_plays_the_reference_game(
    escapee: str, chain: str, catch_by: str
) -> None:
    for agents, seed in ((8, 1), (40, 2)):
        p = make_params(
            agents=agents,
            escapee=escapee,
            chain=chain,
            catch_by=catch_by,
            seed=seed,
            max_steps=300,
        )
        assert_same_game(p)


def test_a_large_crowd_plays_the_reference_game() -> None:
    """1000 agents: the reference's grid searches (sparse and dense) against the buckets."""
    for size in (75, 237):
        p = make_params(agents=1000, width=size, height=size, seed=5, max_steps=15)
        assert_same_game(p)


def test_a_lone_agent_keeps_the_reference() -> None:
    """An agent process decides for its robot alone: numpy only, never numba's start-up."""
    p = make_params(agents=10, seed=1)
    state = start_game(p)
    for i in range(state.n):
        assert np.array_equal(S.decide(state, [i]), S.decide_reference(state, [i]))
        assert np.array_equal(S.decide(state, [i]), S.decide(state, np.arange(state.n))[i : i + 1])


@settings(max_examples=60, deadline=None)
@given(games)
def test_random_games_play_the_reference_game(p: Params) -> None:
    assert_same_game(p)


def test_a_plugin_cost_is_computed_by_the_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    """A cost function the kernels do not know is evaluated in numpy; choose stays compiled."""

    def away_from_centre(c: S.Candidates) -> np.ndarray:
        return -c.dist(np.full(c.here.shape, 37))

    monkeypatch.setitem(S.ESCAPEE_COSTS, "k-circle", away_from_centre)
    assert_same_game(make_params(agents=20, seed=4, max_steps=50))


def test_an_agent_process_never_imports_numba() -> None:
    """Its start-up and memory stay the numpy reference's (SPEC: one process per robot)."""
    code = (
        "import sys\n"
        "import chaincatch.agent.node\n"
        "from chaincatch.agent.strategies import decide\n"
        "from chaincatch.coordinator.engine import start_game\n"
        "from chaincatch.protocol.params import make_params\n"
        "decide(start_game(make_params(agents=10, seed=1)), [3])\n"
        "assert 'numba' not in sys.modules, 'numba was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
