"""`chaincatch.env.parallel_env`: PettingZoo's own API and seed tests, and the game of simulate."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

pytest.importorskip("pettingzoo", reason="the rl extra: pip install chaincatch[rl]")

from pettingzoo.test import parallel_api_test, parallel_seed_test

from chaincatch.agent.strategies import decide
from chaincatch.coordinator.engine import simulate
from chaincatch.env import parallel_env
from chaincatch.env.parallel import ChainCatchEnv
from chaincatch.protocol.params import make_params
from chaincatch.protocol.state import MOVES

SMALL: dict[str, Any] = {"agents": 6, "width": 20, "height": 20, "max_steps": 120}


def test_parallel_api_test_passes() -> None:
    parallel_api_test(parallel_env(**SMALL), num_cycles=200)


def test_parallel_api_test_passes_with_every_robot_controlled() -> None:
    parallel_api_test(parallel_env("all", **SMALL), num_cycles=200)


def test_parallel_seed_test_passes() -> None:
    parallel_seed_test(lambda: parallel_env(**SMALL), num_cycles=200)


def builtin_actions(env: ChainCatchEnv) -> dict[str, int]:
    """The action of each of the env's agents that the game's own strategies would take."""
    s = env.state
    ids = [env.names.index(a) for a in env.agents]
    cells = decide(s, ids)
    actions = {}
    for agent, i, cell in zip(env.agents, ids, cells, strict=True):
        step = cell - s.positions[i]
        actions[agent] = int(np.flatnonzero((step == MOVES).all(axis=1))[0])
    return actions


@pytest.mark.parametrize(
    ("controlled", "game"),
    [
        ("all", {"seed": 3}),
        ("escapees", {"seed": 4, "escapee": "sliding-slope", "chain": "variance"}),
        (["robot-0", "robot-2"], {"seed": 5, "catch_by": "any"}),
    ],
)
def test_driven_by_the_builtins_moves_it_is_the_game_of_simulate(
    controlled: str | list[str], game: dict[str, Any]
) -> None:
    env = parallel_env(controlled, **SMALL, **game)
    env.reset(seed=game["seed"])
    while env.agents:
        env.step(builtin_actions(env))
    if not env.state.over:  # every learner agent is done (all caught): the rest play on
        while not env.state.over:
            env.step({})
    assert env.result() == simulate(make_params(**SMALL, **game))


def test_observations_rewards_and_their_reasons() -> None:
    env = parallel_env(**SMALL, seed=3)
    obs, infos = env.reset(seed=3)
    first = env.agents[0]
    assert obs[first].shape == (6, 3)
    i = env.names.index(first)
    assert obs[first][0].tolist() == [*env.state.positions[i].tolist(), 1]
    total: dict[str, float] = {}
    caught_reason = False
    while env.agents:
        _, rewards, terms, _, infos = env.step(builtin_actions(env))
        for agent, r in rewards.items():
            assert r == pytest.approx(sum(infos[agent]["reasons"].values()))
            total[agent] = total.get(agent, 0.0) + r
            caught_reason |= terms[agent] and "caught" in infos[agent]["reasons"]
    assert caught_reason
    assert set(total) == set(env.possible_agents)


def test_a_blocked_move_is_refused_and_said() -> None:
    env = parallel_env(["robot-1"], agents=2, width=4, height=4, seed=0)
    env.reset(seed=0)
    i = 1
    x, y = env.state.positions[i]
    blocked = env.state.blocked_grid
    into = next(k for k, (dx, dy) in enumerate(MOVES[:8]) if blocked[x + dx, y + dy])
    _, _, _, _, infos = env.step({"robot-1": into})
    assert infos["robot-1"]["refused"]
    assert env.state.positions[i].tolist() == [x, y]
