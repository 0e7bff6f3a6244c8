"""Each strategy's costs, computed by hand from the paper's equations."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from gamecases import state

from chaincatch.agent import strategies as S
from chaincatch.protocol.state import MOVES, GameState


def costs_of(fn: S.CostFn, s: GameState, agent: int) -> dict[tuple[int, int], float]:
    c = S.Candidates(s, np.array([agent]))
    cost = fn(c)[0]
    here = s.positions[agent]
    cells = [(int(x), int(y)) for x, y in here + MOVES[:8]]
    return {cell: float(cost[i]) for i, cell in enumerate(cells)}


def test_catcher_cost_is_distance_to_the_nearest_escapee() -> None:
    s = state([(10, 10), (14, 10), (10, 16)], "cee")  # escapee 1 is nearer (4 < 6)
    cost = costs_of(S.catcher_nearest, s, 0)
    assert cost[(11, 10)] == pytest.approx(3.0)
    assert cost[(11, 11)] == pytest.approx(math.sqrt(9 + 1))
    assert cost[(9, 9)] == pytest.approx(math.sqrt(25 + 1))
    assert S.decide(s, [0]).tolist() == [[11, 10]]


def test_naive_cost_is_maxconstant_minus_catcher_distance() -> None:
    s = state([(10, 10), (13, 10)], "ce")
    cost = costs_of(S.naive, s, 1)
    assert s.params.maxconstant == 40  # width + height
    assert cost[(14, 10)] == pytest.approx(40 - 4)
    assert cost[(12, 11)] == pytest.approx(40 - math.sqrt(5))
    # the two diagonal cells away from the catcher are farthest (sqrt 17 > 4): a seeded tie
    assert S.decide(s, [1]).tolist() in ([[14, 9]], [[14, 11]])


def test_representation_point_is_the_nearest_chain_member() -> None:
    s = state([(5, 5), (8, 5), (15, 15)], "mme", members=(0, 1), leader=1, target=2)
    assert S.representation_points(s, s.positions[[2]]).tolist() == [[8, 5]]


def test_k_circle_cost_with_and_without_a_near_neighbour() -> None:
    # K = 20/4 = 5, NSD fixed at 4; catcher at (10,10)
    s = state([(10, 10), (13, 14), (17, 17)], "cee", nsd=4.0)
    cost = costs_of(S.k_circle, s, 1)
    # cell (14,14): CD = sqrt(16+16), NND to (17,17) = sqrt(18) > 4: no crowd term
    assert cost[(14, 14)] == pytest.approx(abs(5 - math.sqrt(32)))
    # cell (14,15): CD = sqrt(16+25); NND = sqrt(9+4) < 4: adds 4 - sqrt(13)
    assert cost[(14, 15)] == pytest.approx(abs(5 - math.sqrt(41)) + 4 - math.sqrt(13))
    # cell (12,13): CD = sqrt(4+9), NND = sqrt(25+16) > 4
    assert cost[(12, 13)] == pytest.approx(abs(5 - math.sqrt(13)))


def test_rotation_on_the_band_aims_at_the_rotation_point() -> None:
    # escapee at distance exactly K = 5 east of the catcher: on the band
    s = state([(10, 10), (15, 10)], "ce", dtheta=10.0)
    cost = costs_of(S.k_circle_rotation, s, 1)
    rx = 10 + 5 * math.cos(math.radians(10))
    ry = 10 + 5 * math.sin(math.radians(10))
    assert cost[(15, 11)] == pytest.approx(math.hypot(15 - rx, 11 - ry))
    assert cost[(14, 11)] == pytest.approx(math.hypot(14 - rx, 11 - ry))
    # counter-clockwise: it moves to a cell with larger y
    assert S.decide(s, [1])[0, 1] == 11


def test_rotation_off_the_band_is_the_k_circle_cost() -> None:
    s = state([(10, 10), (12, 10)], "ce")  # CD = 2, far inside the band
    c = S.Candidates(s, np.array([1]))
    assert np.allclose(S.k_circle_rotation(c), S.k_circle(c))


def test_rotation_point_beyond_a_wall_is_clipped_into_the_arena() -> None:
    # catcher near the top wall: the rotation point of an escapee above it falls outside
    s = state([(10, 16), (10, 18)], "ce", k=2.0, k2=1.0, dtheta=90.0)
    cost = costs_of(S.k_circle_rotation, s, 1)
    # theta = 90 deg, +90 -> 180 deg: point (8, 16) is inside; then clip does nothing
    assert cost[(9, 17)] == pytest.approx(math.hypot(1, 1))
    s = state([(10, 17), (10, 15)], "ce", k=2.0, k2=1.0, dtheta=-90.0)
    # theta = -90 deg, -90 -> -180: (8, 17), inside. Now aim outside: k larger than room
    s = state([(3, 10), (3, 13)], "ce", k=3.0, k2=1.0, dtheta=90.0)
    cost = costs_of(S.k_circle_rotation, s, 1)
    # theta = 90, +90 = 180: (0, 10) is wall -> clipped to (1, 10)
    assert cost[(2, 12)] == pytest.approx(math.hypot(2 - 1, 12 - 10))


def test_sliding_slope_on_a_slope_only_the_slide_is_legal() -> None:
    # south-west slope: cells with (x-1)+(y-1) <= 8; catcher nearer the end (9, 1)
    s = state([(8, 3), (3, 3)], "ce", escapee="sliding-slope")
    c = S.Candidates(s, np.array([1]))
    cost = S.sliding_slope(c)[0]
    finite = [
        tuple(int(v) for v in s.positions[1] + MOVES[i]) for i in np.flatnonzero(np.isfinite(cost))
    ]
    assert finite == [(2, 4)]  # along the diagonal towards the end (1, 9), farther from (8, 3)
    assert S.decide(s, [1]).tolist() == [[2, 4]]


def test_sliding_slope_restriction_lifts_when_the_slide_is_blocked() -> None:
    s = state([(8, 3), (3, 3), (2, 4)], "cee")  # the slide cell is occupied
    c = S.Candidates(s, np.array([1]))
    assert np.allclose(S.sliding_slope(c), S.k_circle(c))


def test_off_the_slopes_sliding_slope_is_k_circle() -> None:
    s = state([(8, 8), (11, 11)], "ce")
    c = S.Candidates(s, np.array([1]))
    assert np.allclose(S.sliding_slope(c), S.k_circle(c))


def chain_of_three(**given: Any) -> GameState:
    # chain 0-1-2, leader 0 (an end), target escapee 3
    return state(
        [(5, 10), (9, 10), (13, 10), (5, 15)],
        "mmme",
        members=(0, 1, 2),
        leader=0,
        target=3,
        **given,
    )


def test_tagging_leader_and_tagged_members() -> None:
    s = chain_of_three()
    lead = costs_of(S.tagging, s, 0)
    assert lead[(5, 11)] == pytest.approx(abs(0 - 4))  # leader_distance 0, D_l to (5, 15)
    mid = costs_of(S.tagging, s, 1)  # tagged to member 0 at (5, 10), R_safe = 4.5
    assert mid[(8, 10)] == pytest.approx(abs(4.5 - 3))
    assert mid[(10, 11)] == pytest.approx(abs(4.5 - math.sqrt(26)))
    end = costs_of(S.tagging, s, 2)  # tagged to member 1 at (9, 10)
    assert end[(12, 10)] == pytest.approx(abs(4.5 - 3))


def test_tagging_literal_leader_aims_at_distance_d() -> None:
    s = chain_of_three(literal=True)
    assert costs_of(S.tagging, s, 0)[(5, 11)] == pytest.approx(abs(3 - 4))


def test_variance_case_one_is_symmetric_with_link_terms() -> None:
    s = chain_of_three()
    # m = 3, R = 1.5: Variance = [0, 1.5, 0]
    mid = costs_of(S.variance, s, 1)
    # cell (8, 11): D_e to (5,15) = 5; D_c to member 0 = sqrt(9+1) in (3, 6): no link term
    assert mid[(8, 11)] == pytest.approx(abs(1.5 - 5))
    # cell (10, 11): D_e = sqrt(25+16); D_c = sqrt(25+1) > ... 5.10 in (3, 6): no term
    assert mid[(10, 11)] == pytest.approx(abs(1.5 - math.sqrt(41)))
    end = costs_of(S.variance, s, 2)  # neighbour towards the leader: member 1 at (9, 10)
    # cell (12, 10): D_c = 3, not inside the open (3, 6): adds |4.5 - 3|
    assert end[(12, 10)] == pytest.approx(abs(0 - math.sqrt(49 + 25)) + 1.5)
    lead = costs_of(S.variance, s, 0)  # the leader has no link term
    assert lead[(5, 11)] == pytest.approx(4.0)


def test_variance_case_two_grows_from_the_leader() -> None:
    s = state(
        [(5, 10), (9, 10), (13, 10), (17, 10), (9, 15)],
        "mmmme",
        members=(0, 1, 2, 3),
        leader=1,
        target=4,
        catch_by="any",
    )
    view = S.ChainView(s, np.arange(4))
    assert S.variance_distance(view, s.params).tolist() == [1.5, 0.0, 1.5, 3.0]
    assert view.neighbour.tolist()[0] == 1 and view.neighbour.tolist()[2:] == [1, 2]


def test_random_strategies_pick_uniformly_among_free_neighbours() -> None:
    s = state([(10, 10), (5, 5)], "ce", escapee="random")
    picks = set()
    for step in range(200):
        moved = S.decide(state([(10, 10), (5, 5)], "ce", escapee="random", step=step), [1])
        picks.add(tuple(moved[0]))
    assert len(picks) == 8
    assert s.params.escapee == "random"


def test_catcher_moves_at_random_when_the_chain_is_random() -> None:
    picks = {
        tuple(S.decide(state([(10, 10), (14, 10)], "ce", chain="random", step=k), [0])[0])
        for k in range(100)
    }
    assert len(picks) > 3


def test_an_agent_with_no_free_neighbour_stays() -> None:
    cells = [(1, 1), (2, 1), (1, 2), (2, 2)]
    s = state(cells, "ceee")
    assert S.decide(s, [0]).tolist() == [[1, 1]]


def random_chain_picks(
    cells: list[tuple[int, int]], agent: int, **given: Any
) -> set[tuple[int, int]]:
    """Every cell `agent` of a chain 0-1-2 (escapee 3) moves to over 200 cycles."""
    picks = set()
    for step in range(200):
        s = state(
            cells, "mmme", members=(0, 1, 2), leader=0, target=3, chain="random", step=step, **given
        )
        x, y = S.decide(s, [agent])[0]
        picks.add((int(x), int(y)))
    return picks


def test_random_chain_keeps_its_links_in_the_band_d12() -> None:
    # band [3, 6] without slack; the end member 2 is 3 cells from member 1: stepping
    # towards it breaks the link, the other five moves keep it
    cells = [(6, 10), (9, 10), (12, 10), (5, 15)]
    picks = random_chain_picks(cells, 2, link_slack=0.0)
    assert picks == {(13, 9), (13, 10), (13, 11), (12, 9), (12, 11)}


def test_random_chain_walks_anywhere_when_no_move_keeps_the_band() -> None:
    # member 1 is 7 from both neighbours: no move brings both links within [3, 6]
    cells = [(2, 10), (9, 10), (16, 10), (5, 15)]
    assert len(random_chain_picks(cells, 1, link_slack=0.0)) == 8


def test_random_chain_literal_is_the_plain_walk() -> None:
    cells = [(6, 10), (9, 10), (12, 10), (5, 15)]
    assert len(random_chain_picks(cells, 2, literal=True, link_slack=0.0)) == 8
