"""The monitor history folds in place (protocol/feed_history.py): the frames it gives are
those of folding with `merge_steps` frame by frame, the frames it was given are left as they
were, and the events it keeps folded are bounded, the oldest dropped and counted."""

from __future__ import annotations

import copy
from collections import deque
from typing import Any

from bench_cases import load_bench
from hypothesis import given, settings
from hypothesis import strategies as st

from chaincatch.protocol.feed_history import EVENT_LISTS, FeedHistory, merge_steps

HEADER = {"type": "header", "game": "g", "v": 1}


def step(k: int, missed: int, catches: int, rejected: int) -> dict[str, Any]:
    catch = {"step": k, "by": 0, "caught": 1}
    return {
        "type": "step", "step": k, "positions": [[k, 0]], "chain": [],
        "catches": [catch] * catches,
        "rejected": [{**catch, "reason": "broken-link"}] * rejected,
        "missed": [k % 5] * missed,
    }  # fmt: skip


def folded_by_merging(steps: list[dict[str, Any]], kept: int) -> list[dict[str, Any]]:
    """The step frames a history of `kept` frames holds, folded with `merge_steps` (the
    reference: a copy of every list at every fold)."""
    frames: deque[dict[str, Any]] = deque()
    for frame in steps:
        frames.append(frame)
        if len(frames) > kept:
            oldest = frames.popleft()
            frames[0] = merge_steps(oldest, frames[0])
    return list(frames)


counts = st.integers(min_value=0, max_value=4)
games = st.lists(st.tuples(counts, counts, counts), min_size=1, max_size=40)


@settings(max_examples=150, deadline=None)
@given(games, st.integers(min_value=1, max_value=5))
def test_folding_in_place_gives_the_frames_of_merging_and_leaves_the_fed_ones(
    game: list[tuple[int, int, int]], kept: int
) -> None:
    steps = [step(k, *events) for k, events in enumerate(game, start=1)]
    fed = copy.deepcopy(steps)
    history = FeedHistory(kept)
    history.add(HEADER)
    for frame in fed:
        history.add(frame)
    assert history.frames()[1:] == folded_by_merging(steps, kept)
    assert fed == steps  # the coordinator's frames, not the history's lists


def test_the_folded_events_are_bounded_the_oldest_missed_moves_going_first() -> None:
    history = FeedHistory(kept=2, events_kept=100)
    history.add(HEADER)
    total = 0
    for k in range(1, 301):
        frame = step(k, missed=7, catches=int(k % 50 == 0), rejected=0)
        total += 7 + int(k % 50 == 0)
        history.add(frame)
        oldest = history.steps[0]
        assert sum(len(oldest[key]) for key in EVENT_LISTS) <= 100
    frames = history.frames()[1:]
    kept_events = sum(len(f[key]) for f in frames for key in EVENT_LISTS)
    assert kept_events + frames[0]["dropped"] == total  # every event kept or counted
    assert sum(len(f["catches"]) for f in frames) == 6  # kept while missed moves are left


def test_the_benchmarks_baseline_keeps_the_same_history() -> None:
    """bench/bench_feed_history.py's ratio compares like with like: its copying baseline
    holds the very step frames the history holds."""
    bench = load_bench("bench_feed_history")
    copying, history = bench.CopyingHistory(), FeedHistory()
    history.add(HEADER)
    for k in range(1, bench.KEPT_STEPS + 300):
        frame = bench.step(k, missed=3)
        copying.add(frame)
        history.add(frame)
    assert list(copying.steps) == list(history.steps)
