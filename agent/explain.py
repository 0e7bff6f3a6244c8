"""Moves that explain themselves (`--explain`): every candidate's cost in its named terms.

`explain(state)` decides as `decide` does, from the same snapshot and with the same tie
rule, and says for every agent: its strategy, its candidate cells, whether each is
blocked, each cell's cost split into the strategy's named terms (the built-ins' terms are
those of `strategies.COST_TERMS`; a plugin names its own with `Terms`), the cell it chose
and why:

- `cheapest`: one free cell cost less than every other;
- `tie drawn`: several free cells tied (within 1e-9), and the seeded draw picked it;
- `blocked`: every candidate was blocked, so the agent stays.

Beside the terms, `measures` gives the distances the paper's equations start from, per
candidate (not summed): `CD` (to the representation point) for the escapees, `NND` (to the
nearest fellow, null when farther than NSD) for the K circle family, `D to target` for
the chain's members. A cost, term or measure that is infinite is written as null. The trace's step line of cycle k
carries the explanation of the moves of cycle k (decided from the state of cycle k - 1)
under the key `explain`: a list indexed by agent id, like `positions`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from chaincatch.agent.strategies import (
    CHAIN_COSTS,
    COST_TERMS,
    ESCAPEE_COSTS,
    TIE_EPS,
    Candidates,
    CostTerms,
    catcher_distance,
    catcher_nearest,
    choose,
    cost_function,
    naive,
    nearest_neighbour_distance,
    random_chain,
    random_move,
    total,
)
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, GameState

# the one term of the single-term built-ins
SINGLE_TERM: dict[Callable[[Candidates], np.ndarray], str] = {
    catcher_nearest: "distance to target",
    random_move: "random",
    random_chain: "links out of band",
    naive: "MAXCONSTANT - CD",
}
DIGITS = 6  # costs in the trace are rounded to this many decimals


def strategy_name(role: int, escapee: str, chain: str) -> str:
    if role == ESCAPEE:
        return escapee
    if role == CHAIN:
        return chain
    return "random" if chain == "random" else "nearest"


def cost_terms(role: int, escapee: str, chain: str, c: Candidates) -> CostTerms:
    """The named terms of the cost an agent of `role` uses (their sum is that cost)."""
    name = strategy_name(role, escapee, chain)
    if role != CATCHER and name not in ESCAPEE_COSTS and name not in CHAIN_COSTS:
        from chaincatch.agent import plugins

        return plugins.load(name).terms(c)
    fn = cost_function(role, escapee, chain)
    split = COST_TERMS.get(fn)
    return split(c) if split else {SINGLE_TERM.get(fn, "cost"): fn(c)}


def explain(
    state: GameState, escapee: str | None = None, chain: str | None = None
) -> list[dict[str, Any]]:
    """Every agent's explained decision from `state`, indexed by agent id."""
    esc = escapee or state.params.escapee
    ch = chain or state.params.chain
    ids = np.arange(state.n)
    cands = Candidates(state, ids)
    out: list[dict[str, Any]] = [{} for _ in range(state.n)]
    for role in (CATCHER, ESCAPEE, CHAIN):
        rows = np.flatnonzero(state.roles == role)
        if rows.size == 0:
            continue
        sub = cands.subset(rows)
        name = strategy_name(role, esc, ch)
        terms = cost_terms(role, esc, ch, sub)
        cost = total(terms)
        chosen = choose(sub, cost)
        seen = measures(role, name, sub)
        for k, agent in enumerate(rows.tolist()):
            out[agent] = agent_explanation(name, sub, k, terms, cost[k], chosen[k])
            out[agent]["measures"] = {m: _numbers(v[k]) for m, v in seen.items()}
    return out


K_CIRCLE_FAMILY = ("k-circle", "k-circle-rotation", "sliding-slope")


def measures(role: int, name: str, c: Candidates) -> CostTerms:
    """The distances a built-in strategy's terms are made of, per candidate cell."""
    s = c.state
    if role == ESCAPEE and name in ESCAPEE_COSTS and name != "random":
        found = {"CD": catcher_distance(c)}
        if name in K_CIRCLE_FAMILY:
            found["NND"] = nearest_neighbour_distance(c, s.params.nsd)
        return found
    if role == CHAIN and name in ("tagging", "variance") and s.target >= 0 and s.chain:
        return {"D to target": c.dist(np.broadcast_to(s.positions[s.target], c.here.shape))}
    return {}


def agent_explanation(
    strategy: str, c: Candidates, k: int, terms: CostTerms, cost: np.ndarray, chosen: np.ndarray
) -> dict[str, Any]:
    free = np.where(c.blocked[k], np.inf, cost)
    best = free.min()
    if np.isinf(best):
        why = "blocked"
    elif int((free <= best + TIE_EPS).sum()) > 1:
        why = "tie drawn"
    else:
        why = "cheapest"
    return {
        "strategy": strategy,
        "cells": np.stack([c.cx[k], c.cy[k]], axis=1).tolist(),
        "blocked": c.blocked[k].tolist(),
        "cost": _numbers(cost),
        "terms": {name: _numbers(term[k]) for name, term in terms.items()},
        "chosen": [int(chosen[0]), int(chosen[1])],
        "why": why,
    }


def _numbers(values: np.ndarray) -> list[float | None]:
    return [None if not np.isfinite(v) else round(float(v), DIGITS) for v in values]
