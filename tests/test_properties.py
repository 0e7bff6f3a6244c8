"""Hypothesis property tests over random games: the game's invariants hold every cycle."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from chaincatch.coordinator.engine import cycles, simulate, start_game
from chaincatch.coordinator.rules import judge_chain
from chaincatch.coordinator.trace import step_line
from chaincatch.protocol.params import (
    CATCH_BY,
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    Params,
    make_params,
)
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, is_wall

games = st.builds(
    lambda agents, size, d, esc, chain, by, seed, literal, stay: make_params(
        agents=agents,
        width=size,
        height=size,
        diameter=d,
        escapee=esc,
        chain=chain,
        catch_by=by,
        seed=seed,
        literal=literal,
        allow_stay=stay,
        max_steps=80,
    ),
    agents=st.integers(2, 25),
    size=st.integers(12, 40),
    d=st.integers(1, 4),
    esc=st.sampled_from(ESCAPEE_STRATEGIES),
    chain=st.sampled_from(CHAIN_STRATEGIES),
    by=st.sampled_from(CATCH_BY),
    seed=st.integers(0, 2**32 - 1),
    literal=st.booleans(),
    stay=st.booleans(),
)


@given(games)
def test_invariants_hold_every_cycle(p: Params) -> None:
    state = start_game(p)
    for cycle in cycles(state):
        new = cycle.state
        pos = new.positions
        assert len({tuple(c) for c in pos.tolist()}) == new.n, "no two agents in one cell"
        assert not is_wall(p, pos[:, 0], pos[:, 1]).any(), "no agent in a wall"
        assert (np.abs(pos - state.positions).max(axis=1) <= 1).all(), "one cell per move"
        if cycle.catches:
            fault, _ = judge_chain(p, pos, state.chain, state.grace)
            assert fault is None, "a catch is accepted only while the chain is valid"
        for r in cycle.rejected:
            assert judge_chain(p, pos, state.chain, state.grace)[0] == r.reason
        assert len(set(new.chain)) == len(new.chain), "each member once"
        members = set(new.chain)
        for i, role in enumerate(new.roles.tolist()):
            assert (role == CHAIN) == (i in members)
        assert (new.roles == CATCHER).sum() == (0 if new.chain else 1)
        assert (new.roles == ESCAPEE).sum() + len(new.chain) + (new.roles == CATCHER).sum() == new.n
        caught = [k.caught for k in cycle.catches]
        assert caught == sorted(caught), "catches in order of the caught ids"
        state = new


@given(games)
def test_same_seed_same_game(p: Params) -> None:
    def trace_of() -> list[dict[str, Any]]:
        lines: list[dict[str, Any]] = []
        result = simulate(p, on_cycle=lambda c: lines.append(step_line(c)))
        return [*lines, result]

    assert trace_of() == trace_of()


@given(games)
def test_result_reports_tc_as_the_last_catch_or_the_cap(p: Params) -> None:
    result = simulate(p)
    if result["finished"]:
        assert result["steps"] == result["catches"][-1]["step"]
        assert len(result["chain_order"]) == p.agents
    else:
        assert result["steps"] == p.max_steps
    assert result["params"]["r1"] == p.diameter and result["params"]["r2"] == 2 * p.diameter
