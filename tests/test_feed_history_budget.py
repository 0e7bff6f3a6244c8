"""The monitor history's budget holds whatever a game's events (protocol/feed_history.py):
folded to one step frame, a history of too many events drops its oldest, says how many in
"dropped", and the monitor (its frame checks and its game record) takes that count."""

from __future__ import annotations

from typing import Any

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from synthetic import synthetic_header

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.errors import ProtocolError
from chaincatch.monitor.frames import check_step, merge_steps
from chaincatch.monitor.record import start_record
from chaincatch.protocol.feed_history import EVENT_LISTS, FeedHistory, decode_history

AGENTS = 8
HEADER = synthetic_header(AGENTS, 20, 20, seed=1, escapee="naive")
CELLS = [[a["x"], a["y"]] for a in HEADER["agents"]]
ROLES = [a["role"] for a in HEADER["agents"]]


def step(k: int, missed: int, catches: int, rejected: int) -> dict[str, Any]:
    """Cycle k: `missed` missed moves, `catches` catches and `rejected` rejected ones (ids
    and cycles the monitor's checks take; the game itself need not make sense)."""
    catch = {"step": k, "by": 0, "caught": 1}
    return {
        "type": "step", "step": k, "positions": CELLS, "roles": ROLES, "chain": [],
        "catches": [catch] * catches,
        "rejected": [{**catch, "reason": "broken-link"}] * rejected,
        "missed": [(k + i) % AGENTS for i in range(missed)],
        "presence": {a["name"]: "alive" for a in HEADER["agents"]},
        "decision_ms": {a["name"]: 1.5 for a in HEADER["agents"]},
    }  # fmt: skip


def played(steps: list[dict[str, Any]], kept: int = 1000) -> FeedHistory:
    history = FeedHistory(kept)
    history.add({**HEADER, "v": 1})
    for frame in steps:
        history.add({**frame, "v": 1})
    return history


def events(frames: list[dict[str, Any]], key: str) -> list[Any]:
    return [e for f in frames if f["type"] == "step" for e in f[key]]


def test_thousands_of_missed_moves_a_cycle_still_fit_and_say_what_went() -> None:
    """Folded down to one step frame, 200 cycles of 400 missed moves each (with a catch
    every 20 cycles) are more than the budget: the oldest missed moves go, counted; no
    catch goes while missed moves are left to drop."""
    steps = [step(k, missed=400, catches=k % 20 == 0, rejected=0) for k in range(1, 201)]
    history = played(steps)
    budget = 16 << 10
    packed = history.encode(DEFAULT_GAME, budget)
    assert len(packed) <= budget  # folding alone leaves 80 000 missed moves: about 80 kB
    frames = decode_history(packed)
    assert frames is not None and frames[0]["type"] == "header"
    (folded,) = frames[1:]
    assert folded["step"] == 200 and folded["dropped"] > 0
    missed = [m for s in steps for m in s["missed"]]
    kept = events(frames, "missed")
    assert kept == missed[len(missed) - len(kept) :]  # the latest kept, in order
    assert len(kept) + folded["dropped"] == len(missed)
    assert events(frames, "catches") == [c for s in steps for c in s["catches"]]


@settings(max_examples=25, deadline=None)
@given(
    cycles=st.integers(1, 60),
    missed=st.integers(0, 60),
    catches=st.integers(0, 6),
    rejected=st.integers(0, 6),
    kept=st.integers(1, 8),
    budget=st.integers(2 << 10, 24 << 10),
)
def test_the_answer_fits_its_budget_and_counts_every_event_it_lost(
    cycles: int, missed: int, catches: int, rejected: int, kept: int, budget: int
) -> None:
    steps = [step(k, missed, catches, rejected) for k in range(1, cycles + 1)]
    packed = played(steps, kept).encode(DEFAULT_GAME, budget)
    assert len(packed) <= budget
    frames = decode_history(packed)
    assert frames is not None
    dropped = sum(f.get("dropped", 0) for f in frames)
    for key in EVENT_LISTS:  # each list keeps its latest events, in order
        whole, kept_events = [e for s in steps for e in s[key]], events(frames, key)
        assert kept_events == whole[len(whole) - len(kept_events) :]
    lost = sum(len([e for s in steps for e in s[k]]) - len(events(frames, k)) for k in EVENT_LISTS)
    assert lost == dropped  # nothing is lost that the answer does not count
    record = start_record(frames[0])
    for frame in frames[1:]:
        check_step(frame, frames[0])
        record.apply(frame)
    assert record.dropped == dropped
    if dropped:  # a viewer that joins the monitor later is told too
        assert record.catch_up()[1]["dropped"] == dropped


def test_a_history_that_fits_is_answered_as_before_with_no_count() -> None:
    steps = [step(k, missed=2, catches=1, rejected=1) for k in range(1, 11)]
    frames = decode_history(played(steps).encode(DEFAULT_GAME))
    assert frames is not None and len(frames) == 11
    assert all("dropped" not in f for f in frames)
    assert len(msgpack.packb(frames, use_bin_type=True)) < 16 << 10


def test_the_count_is_a_count_and_adds_up_when_frames_are_merged() -> None:
    older, newer = {**step(1, 1, 0, 0), "dropped": 5}, step(2, 1, 0, 0)
    assert merge_steps(older, newer)["dropped"] == 5
    assert merge_steps(older, {**newer, "dropped": 2})["dropped"] == 7
    assert "dropped" not in merge_steps(step(1, 1, 0, 0), newer)
    for bad in (-1, "many", 1.5, True):
        with pytest.raises(ProtocolError, match="'dropped' must be a count"):
            check_step({**newer, "dropped": bad}, HEADER)


def test_the_latest_frames_fresh_extras_go_before_any_event() -> None:
    """Per-robot maps the next frame brings again are the first to go: an answer that fits
    without them loses no event, and the next frame has its maps again."""
    steps = [step(k, missed=1, catches=0, rejected=0) for k in range(1, 4)]
    big = {f"robot-{i}": "alive" for i in range(AGENTS)} | {f"x{i}": "alive" for i in range(2000)}
    steps[-1] = {**steps[-1], "presence": big}
    history = played(steps)
    lean = len(played([{**s, "presence": {}} for s in steps]).encode(DEFAULT_GAME))
    frames = decode_history(history.encode(DEFAULT_GAME, lean + 200))
    assert frames is not None and all("dropped" not in f for f in frames)
    assert "presence" not in frames[-1]
    assert events(frames, "missed") == [m for s in steps for m in s["missed"]]
    history.add({**step(4, 1, 0, 0), "v": 1})
    assert "presence" in history.frames()[-1]
