"""The compiled twin of the strategies' cost functions and of `choose` (the `fast` extra).

`decide` uses it when numba is installed and several agents decide at once (the simulator,
the experiment); an agent process deciding for its own robot alone, and any install
without numba, keeps the numpy reference of strategies.py, and never imports this module.
Every cost is computed with the same IEEE operations in the same order as the reference,
and distances that decide are squared integers, so both give the same moves bit for bit
(tests/test_fast_core.py plays every strategy combination and random games both ways).

One call of `decide_cells` is one cycle's decisions for a group of agents: the cost of
each candidate cell by the row's cost code (the ones below), then the cheapest unblocked
cell with the seeded tie rule. Trigonometry (k-circle-rotation's rotation point) stays in
numpy, computed by the caller exactly as the reference does, because libm and numpy's
vector sin/cos may differ in the last bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba
import numpy as np

F = TypeVar("F", bound=Callable[..., Any])
njit = cast(Callable[[F], F], numba.njit(cache=True, nogil=True))

# cost codes: which cost a row of the group uses (GIVEN: computed by the reference)
GIVEN, ZERO, CATCHER_NEAREST, NAIVE, K_CIRCLE, K_CIRCLE_ROTATION, SLIDING_SLOPE = range(-1, 6)
TAGGING, VARIANCE = 6, 7

_K3 = np.uint64(0x8EBC6AF09C88C6E3)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MUL1 = np.uint64(0xBF58476D1CE4E5B9)
_MUL2 = np.uint64(0x94D049BB133111EB)
_FAR = np.iinfo(int).max
_NO_DRAW = np.uint64(np.iinfo(np.uint64).max)


@njit
def _draw(head: np.uint64, agent: int, column: int) -> np.uint64:
    """geometry.mix for one (agent, candidate): splitmix64's finaliser of the mixed word."""
    z = (np.uint64(agent) * _K3 + head) ^ (np.uint64(column + 1) * _GOLDEN)
    z = (z ^ (z >> np.uint64(30))) * _MUL1
    z = (z ^ (z >> np.uint64(27))) * _MUL2
    return z ^ (z >> np.uint64(31))


@njit
def _nearest(positions: np.ndarray, x: int, y: int, refs: np.ndarray) -> tuple[int, int]:
    """The ref nearest to (x, y) and its squared distance; refs ascending, ties: lowest id."""
    best, best_d2 = refs[0], _FAR
    for r in refs:
        dx = x - positions[r, 0]
        dy = y - positions[r, 1]
        d2 = dx * dx + dy * dy
        if d2 < best_d2:
            best, best_d2 = r, d2
    return best, best_d2


@njit
def _fellow_buckets(
    positions: np.ndarray, escapees: np.ndarray, size: int, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, int]:
    """The escapees sorted by square bucket of `size` cells: (start of each bucket, ids)."""
    cols = width // size + 1
    rows = height // size + 1
    counts = np.zeros(cols * rows + 1, dtype=np.int64)
    for e in escapees:
        counts[(positions[e, 0] // size) * rows + positions[e, 1] // size + 1] += 1
    starts = np.cumsum(counts)
    fill = starts.copy()
    ids = np.empty(escapees.size, dtype=np.int64)
    for e in escapees:
        b = (positions[e, 0] // size) * rows + positions[e, 1] // size
        ids[fill[b]] = e
        fill[b] += 1
    return starts, ids, rows


@njit
def _nnd2(
    positions: np.ndarray,
    me: int,
    cx: np.ndarray,
    cy: np.ndarray,
    starts: np.ndarray,
    bucket_ids: np.ndarray,
    rows: int,
    size: int,
    reach2: float,
    best: np.ndarray,
) -> None:
    """Squared distance from each candidate cell to the nearest fellow escapee within
    `reach` of the agent's cell (sqrt(reach2) <= bucket size: the 3 x 3 buckets hold them)."""
    hx, hy = positions[me, 0], positions[me, 1]
    best[:] = _FAR
    bx, by = hx // size, hy // size
    for ux in range(max(bx - 1, 0), bx + 2):
        for uy in range(max(by - 1, 0), min(by + 2, rows)):
            b = ux * rows + uy
            if b + 1 >= starts.size:
                continue
            for f in bucket_ids[starts[b] : starts[b + 1]]:
                if f == me:
                    continue
                fx, fy = positions[f, 0], positions[f, 1]
                dx, dy = hx - fx, hy - fy
                if float(dx * dx + dy * dy) > reach2:
                    continue
                for j in range(cx.size):
                    ex, ey = cx[j] - fx, cy[j] - fy
                    d2 = ex * ex + ey * ey
                    if d2 < best[j]:
                        best[j] = d2


@njit
def _dist(x: int, y: int, px: int, py: int) -> float:
    dx, dy = x - px, y - py
    return math.sqrt(float(dx * dx + dy * dy))


@njit
def _slope_step(
    hx: int,
    hy: int,
    rep_x: int,
    rep_y: int,
    width: int,
    height: int,
    slope_leg: int,
) -> tuple[bool, int, int]:
    """strategies.slope_moves for one agent: on a slope, and its slide (D9)."""
    w, h, leg = width - 2, height - 2, slope_leg - 1
    for corner in range(4):
        cx0 = 1 if corner % 2 == 0 else w
        cy0 = 1 if corner < 2 else h
        sx = 1 if corner % 2 == 0 else -1
        sy = 1 if corner < 2 else -1
        u, v = (hx - cx0) * sx, (hy - cy0) * sy
        if u >= 0 and v >= 0 and u + v <= leg:
            ax, ay = rep_x - (cx0 + sx * leg), rep_y - cy0
            bx, by = rep_x - cx0, rep_y - (cy0 + sy * leg)
            if ax * ax + ay * ay >= bx * bx + by * by:
                return True, sx, -sy
            return True, -sx, sy
    return False, 0, 0


@njit
def decide_cells(
    positions: np.ndarray,
    blocked: np.ndarray,
    ids: np.ndarray,
    codes: np.ndarray,
    moves: np.ndarray,
    given: np.ndarray,
    escapees: np.ndarray,
    pursuers: np.ndarray,
    chain: np.ndarray,
    leader: int,
    target: int,
    fparams: np.ndarray,
    iparams: np.ndarray,
    rotation: np.ndarray,
    on_band: np.ndarray,
    head: np.uint64,
) -> np.ndarray:
    """The cell each of `ids` moves to: `codes` says each row's cost, `given` holds the
    reference's costs of GIVEN rows, `rotation` the rotation points of rows `on_band`.

    fparams: k, k2, nsd, maxconstant, leader_distance, r_safe, r1, r2, radius, tie eps;
    iparams: width, height, slope_leg, catch by any (0/1).
    """
    k_, nsd, maxconstant, leader_distance = fparams[0], fparams[2], fparams[3], fparams[4]
    r_safe, r1, r2, radius, tie_eps = fparams[5], fparams[6], fparams[7], fparams[8], fparams[9]
    width, height, slope_leg, by_any = iparams[0], iparams[1], iparams[2], iparams[3]
    n_moves = moves.shape[0]
    cells = np.empty((ids.size, 2), dtype=np.int64)
    cost = np.empty(n_moves)
    cx = np.empty(n_moves, dtype=np.int64)
    cy = np.empty(n_moves, dtype=np.int64)
    best2 = np.empty(n_moves, dtype=np.int64)
    size = math.ceil(nsd + 1.5)
    starts, bucket_ids, rows = _fellow_buckets(positions, escapees, size, width, height)
    reach2 = (nsd + 1.5) ** 2
    index_of = np.full(positions.shape[0], -1, dtype=np.int64)
    for i in range(chain.size):
        index_of[chain[i]] = i
    m = chain.size
    lead_index = index_of[leader] if leader >= 0 else -1
    ready = leader >= 0 and target >= 0 and m >= 2
    r_c = (r1 + r2) / 2.0
    for row in range(ids.size):
        me = ids[row]
        hx, hy = positions[me, 0], positions[me, 1]
        for j in range(n_moves):
            cx[j] = hx + moves[j, 0]
            cy[j] = hy + moves[j, 1]
        code = codes[row]
        if code == GIVEN:
            cost[:] = given[row]
        elif code == CATCHER_NEAREST and escapees.size > 0:
            t, _ = _nearest(positions, hx, hy, escapees)
            for j in range(n_moves):
                cost[j] = _dist(cx[j], cy[j], positions[t, 0], positions[t, 1])
        elif code >= NAIVE and code <= SLIDING_SLOPE:
            rep, _ = _nearest(positions, hx, hy, pursuers)
            rx, ry = positions[rep, 0], positions[rep, 1]
            if code == NAIVE:
                for j in range(n_moves):
                    cost[j] = maxconstant - _dist(cx[j], cy[j], rx, ry)
            elif code == K_CIRCLE_ROTATION and on_band[row]:
                for j in range(n_moves):
                    ex, ey = cx[j] - rotation[row, 0], cy[j] - rotation[row, 1]
                    cost[j] = math.sqrt(ex * ex + ey * ey)
            else:
                _nnd2(positions, me, cx, cy, starts, bucket_ids, rows, size, reach2, best2)
                for j in range(n_moves):
                    crowd = 0.0
                    if float(best2[j]) < nsd * nsd:
                        nnd = math.sqrt(float(best2[j]))
                        if nnd < nsd:
                            crowd = nsd - nnd
                    cost[j] = abs(k_ - _dist(cx[j], cy[j], rx, ry)) + crowd
                if code == SLIDING_SLOPE:
                    on, sx, sy = _slope_step(hx, hy, rx, ry, width, height, slope_leg)
                    if on:
                        free_slide = False
                        for j in range(n_moves):
                            is_slide = cx[j] == hx + sx and cy[j] == hy + sy
                            if is_slide and not (blocked[cx[j], cy[j]] and j < 8):
                                free_slide = True
                        if free_slide:
                            for j in range(n_moves):
                                if not (cx[j] == hx + sx and cy[j] == hy + sy):
                                    cost[j] = np.inf
        elif code in (TAGGING, VARIANCE) and ready:
            index = index_of[me]
            towards = index + 1 if index < lead_index else index - 1
            nb = chain[min(max(towards, 0), m - 1)]
            tx, ty = positions[target, 0], positions[target, 1]
            nx, ny = positions[nb, 0], positions[nb, 1]
            is_leader = index == lead_index
            if code == TAGGING:
                for j in range(n_moves):
                    if is_leader:
                        cost[j] = abs(leader_distance - _dist(cx[j], cy[j], tx, ty))
                    else:
                        cost[j] = abs(r_safe - _dist(cx[j], cy[j], nx, ny))
            else:
                i = index + 1
                steps = abs(lead_index - index) if by_any else min(i - 1, m - i)
                spread = leader_distance + radius * steps
                for j in range(n_moves):
                    c = abs(spread - _dist(cx[j], cy[j], tx, ty))
                    d_c = _dist(cx[j], cy[j], nx, ny)
                    if not (r1 < d_c and d_c < r2) and not is_leader:
                        c = c + abs(r_c - d_c)
                    else:
                        c = c + 0.0
                    cost[j] = c
        else:
            cost[:] = 0.0
        _choose_one(cost, blocked, cx, cy, hx, hy, me, head, tie_eps, cells[row])
    return cells


@njit
def _choose_one(
    cost: np.ndarray,
    blocked: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    hx: int,
    hy: int,
    me: int,
    head: np.uint64,
    tie_eps: float,
    out: np.ndarray,
) -> None:
    """strategies.choose for one agent: the cheapest unblocked cell, ties by the seeded
    draw, staying when every cell is blocked (the stay candidate, index 8, never is)."""
    best = np.inf
    for j in range(cost.size):
        if j < 8 and blocked[cx[j], cy[j]]:
            cost[j] = np.inf
        if cost[j] < best or math.isnan(cost[j]):
            best = cost[j]
            if math.isnan(best):
                break  # as numpy's min: nothing ties with NaN, the first cell is taken
    if math.isinf(best):
        out[0], out[1] = hx, hy
        return
    pick, pick_draw = 0, _NO_DRAW
    for j in range(cost.size):
        draw = _draw(head, me, j) if cost[j] <= best + tie_eps else _NO_DRAW
        if draw < pick_draw:
            pick, pick_draw = j, draw
    out[0], out[1] = cx[pick], cy[pick]
