"""Hand-made game states for the rule and strategy tests."""

from __future__ import annotations

from typing import Any

import numpy as np

from chaincatch.protocol.params import Params, make_params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, NO_AGENT, GameState

ROLE = {"c": CATCHER, "e": ESCAPEE, "m": CHAIN}


def params(**given: Any) -> Params:
    given.setdefault("width", 20)
    given.setdefault("height", 20)
    given.setdefault("agents", 2)
    return make_params(**given)


def state(
    cells: list[tuple[int, int]],
    roles: str,
    members: tuple[int, ...] = (),
    leader: int = NO_AGENT,
    target: int = NO_AGENT,
    grace: frozenset[tuple[int, int]] = frozenset(),
    step: int = 0,
    **given: Any,
) -> GameState:
    """A state with agents at `cells`; roles as a string of c (catcher), e, m (chain)."""
    p = params(agents=len(cells), **given)
    return GameState(
        p, step, np.array(cells), np.array([ROLE[r] for r in roles]), members, leader, target, grace
    )


def stay(s: GameState) -> np.ndarray:
    """Every agent stays where it is (a legal choice the rules must accept)."""
    return s.positions.copy()


def same_state(a: GameState, b: GameState) -> bool:
    """The same cycle, cells, roles, chain, leader, target and grace (the params aside)."""
    return (
        a.step == b.step
        and np.array_equal(a.positions, b.positions)
        and np.array_equal(a.roles, b.roles)
        and a.chain == b.chain
        and a.leader == b.leader
        and a.target == b.target
        and a.grace == b.grace
    )
