"""The paper's cost-model strategies: a cost per candidate cell, the agent takes the cheapest.

Every strategy is a pure function of a `GameState` snapshot and the ids it is asked
about, vectorised with numpy: the simulator asks for every agent at once, an agent
process for its own robot alone, and both get the same move (the tie rule draws from a
hash of seed, cycle and agent id, never from a shared generator).

`decide(state, ids)` returns the cell each agent moves to; for several agents at once it
goes through the compiled kernels when they are installed (agent/kernel_adapter.py). Costs
follow the paper's equations (numbers in the docstrings); docs/rules.md §2 and its
decisions D7 to D12 fill its gaps.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cached_property

import numpy as np

from chaincatch import compiled
from chaincatch.protocol.geometry import (
    SQRT2,
    fellows_near_on_grid,
    mix,
    nearest,
    nearest_other_on_grid,
    sqdist,
)
from chaincatch.protocol.params import CHAIN_STRATEGIES, ESCAPEE_STRATEGIES, Params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, MOVES, NO_AGENT, GameState

TIE_SALT = 0x71E5  # the hash stream of cost ties and random moves
TIE_EPS = 1e-9  # costs closer than this are a tie
NO_DRAW = np.iinfo(np.uint64).max
FAR = np.iinfo(np.int64).max  # a squared distance beyond any arena
GRID_SEARCH_ABOVE = 20_000  # NND: above this many agent-escapee pairs, search the grid
DENSE_CROWD = 0.06  # NND: escapees per free cell above which each cell searches alone


class Candidates:
    """The cells a group of agents may move to: (k, M) cell coordinates `cx`, `cy` and a
    (k, M) `blocked` mask (M = 8 neighbours, 9 with staying allowed)."""

    def __init__(self, state: GameState, ids: np.ndarray) -> None:
        self.state = state
        self.ids = ids
        n_moves = 9 if state.params.allow_stay else 8
        self.here = state.positions[ids]
        self.cx = self.here[:, 0:1] + MOVES[None, :n_moves, 0]
        self.cy = self.here[:, 1:2] + MOVES[None, :n_moves, 1]
        # rules.md, D3: walls and occupied cells have infinite cost; agents are never in a wall, so
        # every candidate lies inside the grid.
        self.blocked = state.blocked_grid[self.cx, self.cy]
        if n_moves == 9:
            self.blocked[:, 8] = False  # staying in one's own cell is never blocked

    def subset(self, rows: np.ndarray) -> Candidates:
        sub = object.__new__(Candidates)
        sub.state, sub.ids, sub.here = self.state, self.ids[rows], self.here[rows]
        sub.cx, sub.cy, sub.blocked = self.cx[rows], self.cy[rows], self.blocked[rows]
        return sub

    @cached_property
    def rep(self) -> np.ndarray:
        """Each agent's representation point (eq 3), computed once per decision."""
        return representation_points(self.state, self.here)

    @property
    def shape(self) -> tuple[int, int]:
        shape: tuple[int, int] = self.cx.shape
        return shape

    def dist(self, points: np.ndarray) -> np.ndarray:
        """(k, M) distances from each candidate cell to one point per agent ((k, 2))."""
        dx = self.cx - points[:, 0:1]
        dy = self.cy - points[:, 1:2]
        distances: np.ndarray = np.sqrt(dx * dx + dy * dy)
        return distances


CostFn = Callable[[Candidates], np.ndarray]
CostTerms = dict[str, np.ndarray]  # a cost split into named terms (--explain); their sum is it


def total(terms: CostTerms) -> np.ndarray:
    """The cost a set of terms makes: their sum, in their order."""
    parts = iter(terms.values())
    cost = next(parts)
    for part in parts:
        cost = cost + part
    return cost


# --- the catcher (eq 1-2) -------------------------------------------------------------


def catcher_nearest(c: Candidates) -> np.ndarray:
    """Eq 1: distance to the escapee nearest to the catcher (eq 2; ties: lowest id)."""
    s = c.state
    esc = s.escapees
    if esc.size == 0:
        return np.zeros(c.shape)
    target, _ = nearest(c.here, s.positions[esc], esc, ids_sorted=True)
    return c.dist(s.positions[target])


def random_move(c: Candidates) -> np.ndarray:
    """Uniform among the unblocked neighbours: all costs equal, the seeded tie rule picks."""
    return np.zeros(c.shape)


# --- the escapees (eq 3-11) -------------------------------------------------------------


def representation_points(s: GameState, here: np.ndarray) -> np.ndarray:
    """Eq 3: the chain member nearest to each escapee (the catcher before the first catch)."""
    pursuers = s.pursuers_by_id
    rep, _ = nearest(here, s.positions[pursuers], pursuers, ids_sorted=True)
    points: np.ndarray = s.positions[rep]
    return points


def catcher_distance(c: Candidates) -> np.ndarray:
    """Eq 5: CD, the distance of each candidate cell to the agent's representation point."""
    return c.dist(c.rep)


def naive(c: Candidates) -> np.ndarray:
    """Eq 4: MAXCONSTANT - CD."""
    cost: np.ndarray = c.state.params.maxconstant - catcher_distance(c)
    return cost


def nearest_neighbour_distance(c: Candidates, limit: float) -> np.ndarray:
    """Eq 8: NND, the distance of each candidate cell to the nearest fellow escapee.

    Only distances below `limit` matter to eq 7, so farther ones are reported as inf.
    Small games compare all pairs; large ones search the grid around each cell. Both are
    exact in squared integers, so they give the same costs.
    """
    s = c.state
    esc = s.escapees
    if c.shape[0] * esc.size <= GRID_SEARCH_ABOVE:
        best = _pairs_nnd2(c, esc, limit)
    else:
        best = _grid_nnd2(c, limit)
    return np.where(best < limit * limit, np.sqrt(best.astype(np.float64)), np.inf)


def _pairs_nnd2(c: Candidates, esc: np.ndarray, limit: float) -> np.ndarray:
    """Squared NND through every pair of escapees less than `limit` + 1.5 apart."""
    fellows = c.state.positions[esc]
    dx = c.here[:, 0:1] - fellows[None, :, 0]
    dy = c.here[:, 1:2] - fellows[None, :, 1]
    near = dx * dx + dy * dy <= (limit + 1.5) ** 2
    near &= esc[None, :] != c.ids[:, None]
    i, j = np.nonzero(near)  # row-major: sorted by i
    return _nnd2_from_pairs(c, i, esc[j], rows_sorted=True)


def _grid_nnd2(c: Candidates, limit: float) -> np.ndarray:
    """Squared NND through the fellows that the grid search finds near each escapee."""
    s = c.state
    pad = int(np.ceil(limit)) + 3
    grid = np.full((s.params.width + 2 * pad, s.params.height + 2 * pad), NO_AGENT, np.int64)
    esc = s.escapees
    grid[s.positions[esc, 0] + pad, s.positions[esc, 1] + pad] = esc
    if esc.size > DENSE_CROWD * (s.params.width - 2) * (s.params.height - 2):
        # a dense crowd: each candidate cell finds its nearest fellow in a step or two
        k, m = c.shape
        found = nearest_other_on_grid(
            grid,
            c.cx.ravel() + pad,
            c.cy.ravel() + pad,
            np.repeat(c.ids, m),
            int(np.floor(limit * limit)),
        )
        return np.where(found < 0, FAR, found).reshape(k, m)
    rows, fellow_ids = fellows_near_on_grid(
        grid, c.here[:, 0] + pad, c.here[:, 1] + pad, c.ids, limit + SQRT2
    )
    return _nnd2_from_pairs(c, rows, fellow_ids)


def _nnd2_from_pairs(
    c: Candidates, rows: np.ndarray, fellow_ids: np.ndarray, rows_sorted: bool = False
) -> np.ndarray:
    """The minimum squared distance from each candidate cell over its agent's fellows."""
    best = np.full(c.shape, FAR)
    if rows.size == 0:
        return best
    if not rows_sorted:
        order = np.argsort(rows, kind="stable")
        rows, fellow_ids = rows[order], fellow_ids[order]
    where = c.state.positions[fellow_ids]
    dx = c.cx[rows] - where[:, 0:1]
    dy = c.cy[rows] - where[:, 1:2]
    starts = np.flatnonzero(np.concatenate(([True], rows[1:] != rows[:-1])))
    best[rows[starts]] = np.minimum.reduceat(dx * dx + dy * dy, starts, axis=0)
    return best


def k_circle(c: Candidates) -> np.ndarray:
    """Eq 7: |K - CD|, plus NSD - NND where NND < NSD."""
    return total(k_circle_terms(c))


def k_circle_terms(c: Candidates) -> CostTerms:
    p = c.state.params
    nnd = nearest_neighbour_distance(c, p.nsd)
    crowd = np.where(nnd < p.nsd, p.nsd - nnd, 0.0)
    return {"|K - CD|": np.abs(p.k - catcher_distance(c)), "NSD - NND": crowd}


def k_circle_rotation(c: Candidates) -> np.ndarray:
    """Eq 9-11: on the K band (tested at the current cell), go to the rotation point.

    The rotation point is on the K circle at angle theta + dtheta (rules.md, D8: counter-clockwise),
    clipped into the arena when it falls beyond a wall; off the band, eq 7.
    """
    return total(k_circle_rotation_terms(c))


def k_circle_rotation_terms(c: Candidates) -> CostTerms:
    """On the band, the distance to the rotation point; off it, the K circle's terms."""
    p = c.state.params
    rep = c.rep
    offset = (c.here - rep).astype(np.float64)
    cd_here = np.hypot(offset[:, 0], offset[:, 1])
    on_band = (p.k - p.k2 <= cd_here) & (cd_here < p.k + p.k2)
    terms = k_circle_terms(c)
    if not on_band.any():
        return terms
    theta = np.arctan2(offset[:, 1], offset[:, 0]) + np.radians(p.dtheta)
    rx = np.clip(rep[:, 0] + p.k * np.cos(theta), 1, p.width - 2)
    ry = np.clip(rep[:, 1] + p.k * np.sin(theta), 1, p.height - 2)
    rot = np.sqrt((c.cx - rx[:, None]) ** 2 + (c.cy - ry[:, None]) ** 2)
    band = on_band[:, None]
    off = {name: np.where(band, 0.0, term) for name, term in terms.items()}
    return {**off, "to rotation point": np.where(band, rot, 0.0)}


def slope_corners(p: Params) -> list[tuple[int, int, int, int]]:
    """rules.md, D9: the four slopes as (corner x, corner y, sx, sy), the inner corner cell and
    the directions of its two legs along the walls."""
    w, h = p.width - 2, p.height - 2
    return [(1, 1, 1, 1), (w, 1, -1, 1), (1, h, 1, -1), (w, h, -1, -1)]


def slope_moves(c: Candidates) -> tuple[np.ndarray, np.ndarray]:
    """For each agent: whether it stands on a slope, and the one move it may make there.

    A slope is the triangle of cells within `slope_leg` cells of an inner corner
    (u + v <= leg - 1, u and v the steps along its legs). On it the escapee moves along
    the diagonal towards the slope end farther from its representation point.
    """
    p = c.state.params
    rep = c.rep
    on = np.zeros(c.ids.shape[0], dtype=bool)
    step = np.zeros((c.ids.shape[0], 2), dtype=np.int64)
    leg = p.slope_leg - 1
    for cx, cy, sx, sy in slope_corners(p):
        u = (c.here[:, 0] - cx) * sx
        v = (c.here[:, 1] - cy) * sy
        here = (u >= 0) & (v >= 0) & (u + v <= leg) & ~on
        if not here.any():
            continue
        end_a = np.array([cx + sx * leg, cy])  # the end on the leg along x
        end_b = np.array([cx, cy + sy * leg])  # the end on the leg along y
        to_a = sqdist(rep, end_a[None, :]) >= sqdist(rep, end_b[None, :])  # a is farther (tie: a)
        dirn = np.where(to_a[:, None], np.array([sx, -sy]), np.array([-sx, sy]))
        on |= here
        step = np.where(here[:, None], dirn, step)
    return on, step


def sliding_slope(c: Candidates) -> np.ndarray:
    """K circle (eq 7) plus the virtual slopes of rules.md, D9: on a slope, only the slide is legal,
    unless the slide's cell is blocked, which lifts the restriction for this cycle."""
    return total(sliding_slope_terms(c))


def sliding_slope_terms(c: Candidates) -> CostTerms:
    """The K circle's terms, and `slope`: inf for the cells a slope bars this cycle."""
    terms = k_circle_terms(c)
    on, step = slope_moves(c)
    if not on.any():
        return terms
    slide = c.here + step
    is_slide = (c.cx == slide[:, 0:1]) & (c.cy == slide[:, 1:2])
    free_slide = (is_slide & ~c.blocked).any(axis=1)
    restricted = on & free_slide
    return {**terms, "slope": np.where(restricted[:, None] & ~is_slide, np.inf, 0.0)}


# --- the chain (eq 12-18) -------------------------------------------------------------


class ChainView:
    """Each asked member's place in the chain: index, neighbour towards the leader."""

    def __init__(self, s: GameState, ids: np.ndarray) -> None:
        chain = np.asarray(s.chain, dtype=np.int64)
        index_of = np.full(s.n, -1, dtype=np.int64)
        index_of[chain] = np.arange(chain.size)
        self.m = chain.size
        self.index = index_of[ids]
        self.lead_index = int(index_of[s.leader]) if s.leader != NO_AGENT else -1
        towards = np.where(self.index < self.lead_index, self.index + 1, self.index - 1)
        self.is_leader = self.index == self.lead_index
        self.neighbour = chain[np.clip(towards, 0, self.m - 1)]


def _chain_ready(c: Candidates) -> bool:
    s = c.state
    return s.leader != NO_AGENT and s.target != NO_AGENT and len(s.chain) >= 2


def _chain_distances(c: Candidates) -> tuple[ChainView, np.ndarray, np.ndarray]:
    """The members' view of the chain, and each candidate cell's distance to the target and
    to the member's neighbour towards the leader (what both chain methods measure)."""
    s = c.state
    view = ChainView(s, c.ids)
    to_target = c.dist(np.broadcast_to(s.positions[s.target], c.here.shape))
    return view, to_target, c.dist(s.positions[view.neighbour])


def tagging(c: Candidates) -> np.ndarray:
    """Eq 12-14: the leader keeps `leader_distance` from its target; every other member
    keeps R_safe = 1.5 D from its neighbour towards the leader (the member it is tagged to)."""
    return total(tagging_terms(c))


def tagging_terms(c: Candidates) -> CostTerms:
    if not _chain_ready(c):
        return {"random": random_move(c)}
    p = c.state.params
    view, to_target, to_tag = _chain_distances(c)
    lead = view.is_leader[:, None]
    return {
        "|leader_distance - D_l|": np.where(lead, np.abs(p.leader_distance - to_target), 0.0),
        "|R_safe - D_tag|": np.where(lead, 0.0, np.abs(p.r_safe - to_tag)),
    }


def variance_distance(view: ChainView, p: Params) -> np.ndarray:
    """rules.md, D11: Variance[i] for members i = 1..m (eq 15 made symmetric; eq 18 for
    catch by any)."""
    radius = p.diameter / 2.0
    i = view.index + 1
    if p.catch_by == "ends":
        steps = np.minimum(i - 1, view.m - i)
    else:
        steps = np.abs(view.lead_index - view.index)
    distances: np.ndarray = p.leader_distance + radius * steps
    return distances


def variance(c: Candidates) -> np.ndarray:
    """Eq 16-17: |Variance[i] - D_e| to the target, plus |R_c - D_c| when the cell is
    outside (r1, r2) from the neighbour towards the leader (the leader has no link term)."""
    return total(variance_terms(c))


def variance_terms(c: Candidates) -> CostTerms:
    if not _chain_ready(c):
        return {"random": random_move(c)}
    p = c.state.params
    view, to_target, d_c = _chain_distances(c)
    r_c = (p.r1 + p.r2) / 2.0
    outside = ~((p.r1 < d_c) & (d_c < p.r2)) & ~view.is_leader[:, None]
    return {
        "|Variance[i] - D_e|": np.abs(variance_distance(view, p)[:, None] - to_target),
        "|R_c - D_c|": np.where(outside, np.abs(r_c - d_c), 0.0),
    }


def random_chain(c: Candidates) -> np.ndarray:
    """rules.md, D12: uniform among the moves that keep the member's links in the band, and
    among all legal moves when none does (cost 0 for a cell whose every link stays in the
    band, 1 for the others; the seeded tie rule draws among the cheapest). `--literal`: the
    plain walk.

    A link is judged from the neighbour's cell at the snapshot, as every cost is (rules.md, D4).
    """
    s = c.state
    if s.params.literal or len(s.chain) < 2:
        return random_move(c)
    chain = np.asarray(s.chain, dtype=np.int64)
    index_of = np.full(s.n, -1, dtype=np.int64)
    index_of[chain] = np.arange(chain.size)
    index = index_of[c.ids]
    lo, hi = s.params.link_band()
    breaks = np.zeros(c.shape, dtype=bool)
    for side in (-1, 1):  # the link to the member before and to the one after
        beside = index + side
        has = (beside >= 0) & (beside < chain.size)
        where = s.positions[chain[np.clip(beside, 0, chain.size - 1)]]
        dx = c.cx - where[:, 0:1]
        dy = c.cy - where[:, 1:2]
        d2 = dx * dx + dy * dy
        breaks |= has[:, None] & ((d2 < lo) | (d2 > hi))
    return breaks.astype(np.float64)


ESCAPEE_COSTS: dict[str, CostFn] = {
    "random": random_move,
    "naive": naive,
    "k-circle": k_circle,
    "k-circle-rotation": k_circle_rotation,
    "sliding-slope": sliding_slope,
}
CHAIN_COSTS: dict[str, CostFn] = {"random": random_chain, "tagging": tagging, "variance": variance}
assert tuple(ESCAPEE_COSTS) == ESCAPEE_STRATEGIES and tuple(CHAIN_COSTS) == CHAIN_STRATEGIES


# The cost functions whose cost is a sum of several named terms (the others have one).
COST_TERMS: dict[CostFn, Callable[[Candidates], CostTerms]] = {
    k_circle: k_circle_terms,
    k_circle_rotation: k_circle_rotation_terms,
    sliding_slope: sliding_slope_terms,
    tagging: tagging_terms,
    variance: variance_terms,
}


def cost_function(role: int, escapee: str, chain: str) -> CostFn:
    """The cost an agent of `role` uses; the catcher moves at random with a random chain
    and chases the nearest escapee with any other (a plugin's too)."""
    if role == ESCAPEE:
        return ESCAPEE_COSTS.get(escapee) or plugin_costs(escapee)
    if role == CHAIN:
        return CHAIN_COSTS.get(chain) or plugin_costs(chain)
    return random_move if chain == "random" else catcher_nearest


def plugin_costs(name: str) -> CostFn:
    """A plugin's checked costs (agent/plugins.py; imported here, as it builds on this module)."""
    from chaincatch.agent import plugins

    return plugins.load(name).costs


# --- the choice ----------------------------------------------------------------------


def choose(c: Candidates, cost: np.ndarray) -> np.ndarray:
    """The cheapest unblocked cell per agent; ties by the seeded hash; stay when all blocked."""
    s = c.state
    cost = np.where(c.blocked, np.inf, cost)
    best = cost.min(axis=1, keepdims=True)
    tied = cost <= best + TIE_EPS
    draw = mix(s.params.seed, s.step + 1, c.ids, TIE_SALT, cost.shape[1])
    pick = np.argmin(np.where(tied, draw, NO_DRAW), axis=1)
    stuck = np.isinf(best[:, 0])  # every cell blocked: stay
    rows = np.arange(cost.shape[0])
    cells: np.ndarray = np.empty_like(c.here)
    cells[:, 0] = c.cx[rows, pick]
    cells[:, 1] = c.cy[rows, pick]
    cells[stuck] = c.here[stuck]
    return cells


def decide(
    state: GameState,
    ids: np.ndarray | list[int],
    escapee: str | None = None,
    chain: str | None = None,
) -> np.ndarray:
    """The cell each of `ids` moves to this cycle, shape (len(ids), 2).

    `escapee` and `chain` override the game's strategies (a robot may choose its own).
    Several agents at once go through the compiled kernels where they pay off
    (`compiled.kernels`: numba installed, a game large enough or a process playing many);
    one agent alone, or a small game, through the numpy reference. Both give the same cells.
    """
    ids = np.asarray(ids, dtype=np.int64)
    fast = compiled.kernels("chaincatch.agent.kernels", state.n) if ids.size > 1 else None
    if fast is None:
        return decide_reference(state, ids, escapee, chain)
    from chaincatch.agent import kernel_adapter  # it imports this module: import it late

    return kernel_adapter.decide_compiled(fast, state, ids, escapee, chain)


def decide_reference(
    state: GameState,
    ids: np.ndarray | list[int],
    escapee: str | None = None,
    chain: str | None = None,
) -> np.ndarray:
    """`decide` by the numpy cost functions above: the reference the kernels must match."""
    ids = np.asarray(ids, dtype=np.int64)
    cands = Candidates(state, ids)
    cost = np.zeros(cands.shape)
    roles = state.roles[ids]
    for role, cost_fn in role_costs(state, escapee, chain):
        rows = np.flatnonzero(roles == role)
        if rows.size:
            cost[rows] = cost_fn(cands.subset(rows))
    return choose(cands, cost)


def role_costs(
    state: GameState, escapee: str | None, chain: str | None
) -> list[tuple[int, CostFn]]:
    """The cost function each role plays: (role, cost function) for catcher, escapee, chain."""
    esc_name = escapee or state.params.escapee
    chain_name = chain or state.params.chain
    return [(role, cost_function(role, esc_name, chain_name)) for role in (CATCHER, ESCAPEE, CHAIN)]
