"""The public API for writing a Chain Catch strategy: import this module, and nothing else.

A strategy is a function of the `Candidates` of a group of agents that share a role
(escapees, or chain members). `c.ids` are the agents (k of them), `c.here` their cells
(k, 2), `c.cx`, `c.cy` the candidate cells (k, M: the 8 neighbours, 9 with staying
allowed, in the order of `MOVES`), `c.blocked` the walls and occupied cells (never taken,
whatever they cost), and `c.state` the game's snapshot (`positions`, `roles`, `chain`,
`leader`, `target`, `params`, `step`, `escapees`). The same function decides for all the
agents at once (the simulator) and for one agent (its own process): it must give every
agent the same answer either way, so let a row depend only on its own agent and the state.

It returns one of

- a (k, M) array of costs (the agent moves to its cheapest free candidate);
- `Terms({"name": (k, M) array, ...})`: the cost split into named terms (their sum is the
  cost; `--explain` shows each term by its name);
- `Chosen(cells)`: one cell per agent, (k, 2), a free candidate or its own cell (stay).

Costs may be `inf` (never that cell), never NaN. Equal costs (within 1e-9) are broken by
the game's seeded tie rule, so a strategy with no randomness of its own is deterministic;
a strategy must not draw random numbers of its own. A chain strategy decides for the
chain's members; the lone catcher before the first catch chases the nearest escapee.

Name it `path/to/file.py:function`, `module:function`, or install it under the
entry-point group `chaincatch.strategies`; check it with `chaincatch check-strategy NAME`.
An example, an escapee that keeps away from the chain and from its fellows::

    import numpy as np
    from chaincatch.agent import api

    def shy(c: api.Candidates) -> api.Terms:
        away = -api.catcher_distance(c)  # farther from the chain is cheaper
        crowd = 3.0 - np.minimum(api.nearest_neighbour_distance(c, 3.0), 3.0)
        return api.Terms({"away": away, "crowd": crowd})

    # chaincatch simulate --escapee shy.py:shy --chain tagging
"""

from __future__ import annotations

from chaincatch.agent.plugins import Chosen, Terms
from chaincatch.agent.strategies import (
    Candidates,
    ChainView,
    catcher_distance,
    catcher_nearest,
    k_circle,
    k_circle_rotation,
    naive,
    nearest_neighbour_distance,
    random_chain,
    random_move,
    representation_points,
    sliding_slope,
    tagging,
    variance,
)
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, MOVES, NO_AGENT, GameState

__all__ = [
    "CATCHER",
    "CHAIN",
    "ESCAPEE",
    "MOVES",
    "NO_AGENT",
    "Candidates",
    "ChainView",
    "Chosen",
    "GameState",
    "Params",
    "Terms",
    "catcher_distance",
    "catcher_nearest",
    "k_circle",
    "k_circle_rotation",
    "naive",
    "nearest_neighbour_distance",
    "random_chain",
    "random_move",
    "representation_points",
    "sliding_slope",
    "tagging",
    "variance",
]
