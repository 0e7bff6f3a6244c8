"""The spatial helpers give exactly the answers of brute force, whichever path they take."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from chaincatch.agent import strategies as S
from chaincatch.coordinator.engine import decide_all, start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.protocol.geometry import _pairs_by_buckets, mix, nearest, sqdist
from chaincatch.protocol.params import make_params

points = st.integers(1, 400).flatmap(
    lambda n: st.lists(st.tuples(st.integers(0, 90), st.integers(0, 90)), min_size=n, max_size=n)
)


@given(points, points, st.floats(0.5, 15))
def test_bucket_pairs_equal_all_pairs(
    a: list[tuple[int, int]], b: list[tuple[int, int]], radius: float
) -> None:
    pa, pb = np.array(a), np.array(b)
    i, j = np.nonzero(sqdist(pa[:, None, :], pb[None, :, :]) <= radius * radius)
    bi, bj = _pairs_by_buckets(pa, pb, radius)
    assert np.array_equal(bi, i) and np.array_equal(bj, j)


def test_nearest_breaks_ties_to_the_lowest_id() -> None:
    refs = np.array([(10, 10), (0, 0), (4, 4)])
    ids = np.array([7, 3, 5])
    got, d2 = nearest(np.array([(2, 2)]), refs, ids)  # (0,0) and (4,4) both at squared 8
    assert got.tolist() == [3] and d2.tolist() == [8]


@given(st.integers(20, 700), st.integers(0, 2**31), st.sampled_from(["k-circle", "random"]))
def test_every_nnd_path_gives_the_all_pairs_answer(agents: int, seed: int, escapee: str) -> None:
    size = int(np.clip(np.sqrt(agents) * 4, 20, 80))
    p = make_params(agents=agents, width=size, height=size, seed=seed, escapee=escapee)
    state = start_game(p)
    for _ in range(5):
        state = apply_cycle(state, decide_all(state)).state
    c = S.Candidates(state, state.escapees)
    answers = []
    saved = S.GRID_SEARCH_ABOVE, S.DENSE_CROWD
    try:
        # all pairs; grid search per escapee (sparse); grid search per cell (dense)
        for above, dense in ((10**15, 0.06), (0, 10.0), (0, 0.0)):
            S.GRID_SEARCH_ABOVE, S.DENSE_CROWD = above, dense
            answers.append(S.nearest_neighbour_distance(c, p.nsd))
    finally:
        S.GRID_SEARCH_ABOVE, S.DENSE_CROWD = saved
    assert np.array_equal(answers[0], answers[1])
    assert np.array_equal(answers[0], answers[2])


def test_draws_depend_on_every_input_and_nothing_else() -> None:
    ids = np.array([0, 1, 2])
    base = mix(5, 9, ids, 1, 4)
    assert np.array_equal(base, mix(5, 9, ids, 1, 4))
    assert np.array_equal(base[1:2], mix(5, 9, ids[1:2], 1, 4))  # alone = with the others
    for other in (mix(6, 9, ids, 1, 4), mix(5, 10, ids, 1, 4), mix(5, 9, ids, 2, 4)):
        assert not np.array_equal(base, other)
    assert len(set(base.ravel().tolist())) == base.size
