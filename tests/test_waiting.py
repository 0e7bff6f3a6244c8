"""`Waiting`: a line due every `every` s with the seconds to say, and over at the timeout."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from chaincatch.waiting import Waiting, no_coordinator


def test_a_line_is_due_once_each_period_with_the_whole_periods_waited() -> None:
    waiting = Waiting(began=100.0, every=15.0, timeout=60.0)
    said = [(t, waiting.due(100.0 + t)) for t in (0, 5, 14.9, 15, 16, 29, 31, 47, 47.5)]
    assert said == [(0, None), (5, None), (14.9, None), (15, 15.0), (16, None), (29, None),
                    (31, 30.0), (47, 45.0), (47.5, None)]  # fmt: skip
    assert not waiting.over(159.9) and waiting.over(160.0)


def test_a_wait_without_timeout_is_never_over_and_a_zero_timeout_is_over_at_once() -> None:
    assert not Waiting(0.0, 1.0).over(1e12)
    assert Waiting(5.0, 1.0, timeout=0.0).over(5.0)


@given(st.lists(st.floats(0, 1000, allow_nan=False), max_size=40), st.floats(0.5, 50))
def test_lines_are_said_in_order_and_never_twice_for_one_period(
    times: list[float], every: float
) -> None:
    waiting = Waiting(0.0, every, math.inf)
    said = [(t, s) for t in sorted(times) if (s := waiting.due(t)) is not None]
    seconds = [s for _, s in said]
    assert seconds == sorted(set(seconds))  # in order, each period at most once
    assert all(t - every < s <= t for t, s in said)  # the whole periods waited by then
    assert all(math.isclose(s / every, round(s / every)) for s in seconds)


def test_no_coordinator_says_what_to_check() -> None:
    assert str(no_coordinator("lab", 2.5)) == (
        "no coordinator of game 'lab' answered within 2.5 s; start it, check --game and "
        "--connect"
    )
