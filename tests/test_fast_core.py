"""The compiled core (agent/ and coordinator/kernels.py, the `fast` extra) against the
numpy reference.

Every strategy combination, and random games (Hypothesis), played with both the
strategies' and the rules' kernels and with the reference: the same moves every cycle,
the same trace.
"""

from __future__ import annotations

import itertools
import os
import subprocess
import sys
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from gamecases import same_state
from hypothesis import given, settings
from hypothesis import strategies as st
from test_properties import games

from chaincatch import compiled
from chaincatch.agent import strategies as S
from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.rules import Cycle, apply_cycle, apply_cycle_reference
from chaincatch.coordinator.trace import step_line
from chaincatch.protocol.params import (
    CATCH_BY,
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    Params,
    make_params,
)
from chaincatch.protocol.state import CATCHER, ESCAPEE, GameState

pytest.importorskip("numba")


@pytest.fixture(autouse=True)
def kernels_at_every_size(monkeypatch: pytest.MonkeyPatch) -> None:
    """The games here are small: without this, the numpy reference would play both sides."""
    monkeypatch.setenv(compiled.CORE_ENV, "numba")


Decide = Callable[[GameState, np.ndarray], np.ndarray]
Apply = Callable[[GameState, np.ndarray], Cycle]


def play(p: Params, decide: Decide, apply: Apply) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """The moves and the trace's step lines of a whole game played by `decide` and `apply`."""
    state = start_game(p)
    moves, lines = [], []
    while not state.over:
        chosen = decide(state, np.arange(state.n))
        cycle = apply(state, chosen)
        moves.append(chosen)
        lines.append(step_line(cycle))
        state = cycle.state
    return moves, lines


def assert_same_game(p: Params) -> None:
    assert compiled.compiled_for(p.agents), "the kernels would not play this game"
    ref_moves, ref_lines = play(p, S.decide_reference, apply_cycle_reference)
    moves, lines = play(p, S.decide, apply_cycle)
    assert len(moves) == len(ref_moves)
    for step, (a, b) in enumerate(zip(moves, ref_moves, strict=True)):
        assert np.array_equal(a, b), f"cycle {step + 1}: {p.escapee}/{p.chain}/{p.catch_by}"
    assert lines == ref_lines


def test_the_compiled_path_is_taken() -> None:
    assert compiled.kernels("chaincatch.agent.kernels") is not None
    assert compiled.kernels("chaincatch.coordinator.kernels") is not None


def test_illegal_and_conflicting_moves_are_judged_as_the_reference_judges_them() -> None:
    """Targets the strategies never choose: walls, far cells, occupied cells, one cell for
    many movers."""
    p = make_params(agents=30, width=12, height=12, seed=7)
    state = start_game(p)
    rng = np.random.default_rng(3)
    for _ in range(200):
        targets = state.positions + rng.integers(-2, 3, size=(state.n, 2))
        targets[rng.random(state.n) < 0.2] = rng.integers(-1, 13, size=2)
        a, b = apply_cycle(state, targets), apply_cycle_reference(state, targets)
        assert same_state(a.state, b.state) and step_line(a) == step_line(b)
        assert a.refused == b.refused
        state = a.state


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


@pytest.mark.process
def test_an_agent_process_never_imports_numba() -> None:
    """Its start-up and memory stay the numpy reference's (an agent is one process per
    robot)."""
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


@pytest.mark.process
@pytest.mark.parametrize("agents", [4, compiled.PAYS_OFF_AGENTS])
def test_the_coordinator_loads_the_rules_kernel_while_the_robots_join(agents: int) -> None:
    """Not in the first cycle (coordinator/node.py `warm_up`): a coordinator that no robot
    ever joined has loaded it if its game plays on the kernels (not a small one, as
    `simulate` would not), and its game is untouched."""
    code = (
        "import queue, sys\n"
        "from chaincatch.coordinator.engine import start_game\n"
        "from chaincatch.coordinator.node import CoordinatorSettings, run_coordinator\n"
        "from chaincatch.errors import GameError\n"
        "from chaincatch.protocol.params import make_params\n"
        "from chaincatch.protocol.transport import MemoryBus\n"
        "agents, loads = int(sys.argv[1]), sys.argv[2] == 'True'\n"
        "start = start_game(make_params(agents=agents, seed=1))\n"
        "assert 'chaincatch.coordinator.kernels' not in sys.modules\n"
        "try:\n"
        "    run_coordinator(MemoryBus().transport(), queue.SimpleQueue(), start,\n"
        "                    CoordinatorSettings('w', join_timeout=0.2, linger=0))\n"
        "except GameError:\n"
        "    pass\n"
        "else:\n"
        "    raise AssertionError('the robots were never there')\n"
        "assert ('chaincatch.coordinator.kernels' in sys.modules) == loads, 'loaded?'\n"
        "again = start_game(make_params(agents=agents, seed=1))\n"
        "assert start.step == 0 and (start.positions == again.positions).all()\n"
    )
    env = {k: v for k, v in os.environ.items() if k != compiled.CORE_ENV}
    loads = agents >= compiled.PAYS_OFF_AGENTS
    subprocess.run(
        [sys.executable, "-c", code, str(agents), str(loads)], check=True, timeout=120, env=env
    )


@settings(max_examples=150, deadline=None)
@given(
    width=st.integers(5, 60),
    height=st.integers(5, 60),
    nsd=st.floats(0.1, 40.0),
    escapee=st.sampled_from(["k-circle", "sliding-slope"]),
    data=st.data(),
)
def test_crowding_of_any_radius_on_any_arena_is_the_reference_crowding(
    width: int, height: int, nsd: float, escapee: str, data: st.DataObject
) -> None:
    """The fellows' buckets (a column's three buckets read as one run, the fellows in reach
    gathered without branches) find each candidate's nearest fellow as numpy's all-pairs
    search does: non-square arenas, radii from below one cell to beyond the arena."""
    free = [(x, y) for x in range(1, width - 1) for y in range(1, height - 1)]
    agents = data.draw(st.integers(2, min(len(free), 60)))
    cells = data.draw(st.permutations(free))[:agents]
    p = make_params(agents=agents, width=width, height=height, nsd=nsd, escapee=escapee, seed=3)
    roles = np.full(agents, ESCAPEE, dtype=np.int8)
    roles[data.draw(st.integers(0, agents - 1))] = CATCHER
    state = GameState(p, 1, np.array(cells, dtype=np.int64), roles)
    ids = np.arange(agents)
    assert np.array_equal(S.decide(state, ids), S.decide_reference(state, ids))
