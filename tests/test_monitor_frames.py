"""The monitor's pure core: frame checks, step coalescing, the game record and the hub."""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import msgpack
import pytest
from hypothesis import given
from hypothesis import strategies as st
from synthetic import looping_game, synthetic_game

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.errors import ProtocolError
from chaincatch.monitor.frames import (
    EVENT_LISTS,
    Frame,
    check_header,
    check_result,
    check_step,
    frame_type,
    merge_steps,
)
from chaincatch.monitor.hub import Hub
from chaincatch.monitor.record import RESYNC, start_record
from chaincatch.protocol.feed_history import FeedHistory, decode_history

GAME = list(synthetic_game(agents=6, width=20, height=20, steps=40, catch_every=8, extras=True))
HEADER, STEPS, RESULT = GAME[0], GAME[1:-1], GAME[-1]


def test_synthetic_frames_pass_every_check() -> None:
    record = start_record(HEADER)
    for frame in GAME[1:]:
        record.apply(frame)
    assert record.over and record.step == STEPS[-1]["step"]
    assert len(record.catches) == len(RESULT["catches"])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda f: f.update(version=2), "trace version 2 is not supported"),
        (lambda f: f.pop("agents"), "header lacks agents"),
        (lambda f: f.update(width=0), "'width' must be a positive integer"),
        (lambda f: f["agents"][1].update(id=7), "ids must be 0..n-1"),
        (lambda f: f["agents"][0].update(x=99), "outside the 20 x 20 arena"),
        (lambda f: f["agents"][0].update(role="boss"), "unknown role 'boss'"),
        (lambda f: f["agents"][0].update(name=7), "'name' must be text"),
        (lambda f: f["params"].update(escapee=["<img>"]), "'escapee' must be text"),
        (lambda f: f["params"].update(k="far"), "'k' must be a number"),
        (lambda f: f.update(rate="fast"), "'rate' must be a number"),
    ],
)
def test_a_bad_header_is_named(change: Callable[[Frame], object], message: str) -> None:
    header = copy.deepcopy(HEADER)
    change(header)
    with pytest.raises(ProtocolError, match=message):
        check_header(header)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda f: f.update(step=0), "'step' must be an integer >= 1"),
        (lambda f: f["positions"].pop(), "5 positions for 6 agents"),
        (lambda f: f["positions"].__setitem__(0, [1]), r"a position is \[x, y\]"),
        (lambda f: f.update(roles=f["roles"][:-1]), "5 roles for 6 agents"),
        (lambda f: f.update(chain=[0, 9]), "9 is not an agent id"),
        (lambda f: f.update(catches=[{"step": 1, "by": 0}]), "None is not an agent id"),
        (lambda f: f.update(missed="none"), "'missed' must be a list"),
        (lambda f: f.update(leader=12), "step 1 leader: 12 is not an agent id"),
        (lambda f: f.update(presence={"robot-0": "asleep"}), "not 'alive' or 'missing'"),
        (lambda f: f.update(decision_ms={"robot-0": "fast"}), "must be a number"),
        (lambda f: f.update(link_health=[1]), "'link_health' must map robot names"),
        (lambda f: f.update(link_health={"fb1": [1]}), "a value or a map of values"),
        (lambda f: f["rejected"].append({"step": 1, "by": 0, "caught": 1}), "lacks its 'reason'"),
        (lambda f: f.update(rejected=[{"step": 1, "by": 0, "caught": 1, "reason": 3}]), "text"),
        (lambda f: f.update(skipped="many"), "'skipped' must be a count"),
        (lambda f: f.update(explain=[{"strategy": 1}] * 6), "'strategy' must be text"),
        (lambda f: f.update(explain=[None]), "one entry per agent"),
    ],
)
def test_a_bad_step_is_named(change: Callable[[Frame], object], message: str) -> None:
    step = copy.deepcopy(STEPS[0])
    change(step)
    with pytest.raises(ProtocolError, match=message):
        check_step(step, HEADER)


@pytest.mark.parametrize("frame", [None, [], {"type": "cycle"}, {"no": "type"}])
def test_not_a_frame(frame: Any) -> None:
    with pytest.raises(ProtocolError):
        frame_type(frame)


def test_the_record_refuses_frames_out_of_order() -> None:
    record = start_record(HEADER)
    record.apply(STEPS[1])
    with pytest.raises(ProtocolError, match="step 2 after step 2"):
        record.apply(STEPS[1])
    with pytest.raises(ProtocolError, match="before the header"):
        start_record(STEPS[0])


def test_a_forged_result_does_not_end_the_game() -> None:
    """On a router without access rules anyone may publish a result: the steps that go on
    after it show it was not the game's end, and the record follows them."""
    hub = Hub()
    for frame in GAME[:6]:
        hub.publish(frame)
    forged = {"type": "result", "finished": True, "steps": 5, "catches": [], "game": DEFAULT_GAME}
    hub.publish(forged)
    assert hub.games[DEFAULT_GAME].over
    with hub.subscribe() as viewer:
        for frame in GAME[6:]:
            assert hub.publish_or_count(frame), hub.last_error
        messages = viewer.take(timeout=0)
    record = hub.games[DEFAULT_GAME]
    assert record.step == STEPS[-1]["step"] and record.result == {**RESULT, "game": DEFAULT_GAME}
    assert messages is not None and messages[-1].kind == "result"
    assert len(record.catches) == len(RESULT["catches"])


def test_a_forged_step_far_ahead_does_not_freeze_the_record() -> None:
    hub = Hub()
    for frame in GAME[:6]:
        hub.publish(frame)
    hub.publish({**STEPS[5], "step": 10**9})
    taken = [hub.publish_or_count(frame) for frame in STEPS[5:]]
    assert taken[: RESYNC - 1] == [False] * (RESYNC - 1) and all(taken[RESYNC - 1 :])
    record = hub.games[DEFAULT_GAME]
    assert record.step == STEPS[-1]["step"]
    real = {(e["step"], e["caught"]) for f in STEPS for e in f["catches"]}
    assert real <= {(e["step"], e["caught"]) for e in record.catches}  # none of the game's lost


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda r: r.update(missed_moves="<img src=x onerror=alert(1)>"), "'missed_moves' must"),
        (lambda r: r.update(steps=-1), "'steps' must be an integer >= 0"),
        (lambda r: r.update(catches="all"), "'catches' must be a list"),
        (lambda r: r.update(catches=[{"step": 1, "by": 0, "caught": 99}]), "99 is not an agent"),
        (lambda r: r.update(catches=[{"step": "<b>", "by": 0, "caught": 1}]), "'step' is a cycle"),
        (lambda r: r.update(rejected_catches=[{"step": 1, "by": 0, "caught": 1}]), "'reason'"),
        (lambda r: r.update(chain_order=["<i>"]), "is not an agent id"),
        (lambda r: r.update(escapee=["x"]), "'escapee' must be text"),
        (lambda r: r.update(params="x"), "'params' must be an object"),
    ],
)
def test_a_bad_result_is_named_field_by_field(
    change: Callable[[Frame], object], message: str
) -> None:
    result = copy.deepcopy(RESULT)
    change(result)
    with pytest.raises(ProtocolError, match=message):
        check_result(result, HEADER)


def _events(
    frames: list[Frame],
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[str]]:
    return (
        [e for f in frames for e in f["catches"]],
        [e for f in frames for e in f["rejected"]],
        [a for f in frames for a in f["missed"]],
    )


@given(st.lists(st.integers(0, len(STEPS) - 1), min_size=1, max_size=30))
def test_merging_steps_keeps_every_event_in_order(picks: list[int]) -> None:
    frames = [STEPS[i] for i in sorted(set(picks))]
    merged = frames[0]
    for frame in frames[1:]:
        merged = merge_steps(merged, frame)
    assert merged["positions"] == frames[-1]["positions"]
    assert merged.get("skipped", 0) == len(frames) - 1
    assert _events([merged]) == _events(frames)


def test_a_slow_viewer_gets_the_latest_cycle_and_every_catch() -> None:
    hub = Hub()
    with hub.subscribe() as viewer:
        for frame in GAME:
            hub.publish(frame)
        messages = viewer.take(timeout=0)
    assert messages is not None
    assert [m.kind for m in messages] == ["games", "header", "step", "result"]
    step = messages[2].frame
    assert step["step"] == STEPS[-1]["step"] and step["skipped"] == len(STEPS) - 1
    assert _events([step]) == _events(STEPS)
    assert viewer.counters.coalesced >= len(STEPS) - 1



def test_slow_viewers_fold_in_place_their_own_frames_and_no_published_one() -> None:
    """Two viewers that stall (one takes halfway): each gets every event once, in order,
    and the published frames, shared by both, are as they were."""
    published = copy.deepcopy(GAME)
    hub = Hub()
    with hub.subscribe() as first, hub.subscribe() as second:
        got: list[Any] = []
        for k, frame in enumerate(published):
            hub.publish(frame)
            if k == len(published) // 2:
                got += first.take(timeout=0) or []
        got += first.take(timeout=0) or []
        late = second.take(timeout=0) or []
    assert _events([m.frame for m in got if m.kind == "step"]) == _events(STEPS)
    assert _events([m.frame for m in late if m.kind == "step"]) == _events(STEPS)
    assert published == GAME

def test_a_viewer_who_joins_late_catches_up() -> None:
    hub = Hub()
    for frame in GAME[:20]:
        hub.publish(frame)
    with hub.subscribe() as viewer:
        messages = viewer.take(timeout=0) or []
    kinds = [m.kind for m in messages]
    assert kinds == ["games", "header", "step"]
    catches, rejected, missed = _events([messages[2].frame])
    assert (catches, rejected) == _events(GAME[1:20])[:2]
    assert sorted(missed) == sorted(_events(GAME[1:20])[2])  # missed moves: counts per agent


def test_games_are_kept_apart_and_chosen_by_id() -> None:
    hub = Hub()
    other = [{**f, "game": "b"} for f in synthetic_game(agents=4, width=12, height=12, steps=5)]
    with hub.subscribe("b") as viewer_b, hub.subscribe() as viewer_first:
        for one, two in zip(GAME, other, strict=False):
            hub.publish(one)
            hub.publish(two)
        got_b = viewer_b.take(timeout=0) or []
        got_first = viewer_first.take(timeout=0) or []
    assert {m.game for m in got_b if m.kind != "games"} == {"b"}
    assert {m.game for m in got_first if m.kind != "games"} == {DEFAULT_GAME}
    assert [g["game"] for g in hub.game_list()] == [DEFAULT_GAME, "b"]


def test_a_bad_frame_is_counted_and_changes_nothing() -> None:
    hub = Hub()
    hub.publish(HEADER)
    assert not hub.publish_or_count({"type": "step", "step": 1})
    assert not hub.publish_or_count("not a frame")
    assert hub.rejected_frames == 2 and "JSON object" in hub.last_error
    assert hub.publish_or_count(STEPS[0])
    assert hub.games[DEFAULT_GAME].step == 1


def test_closing_the_hub_wakes_its_viewers() -> None:
    hub = Hub()
    viewer = hub.subscribe()
    assert viewer.take(timeout=0)  # the (empty) game list
    hub.close()
    assert viewer.take(timeout=5) is None


def test_a_trapped_game_is_marked_from_the_cycle_it_is_seen() -> None:
    from chaincatch.protocol.trap import TRAP_WINDOW

    hub = Hub()
    with hub.subscribe() as viewer:
        marks = []
        for frame in looping_game():
            hub.publish(frame)
            messages = viewer.take(timeout=0) or []
            marks += [(m.frame["step"], m.frame.get("trap")) for m in messages if m.kind == "step"]
    first_marked = next(step for step, trap in marks if trap is not None)
    assert first_marked == TRAP_WINDOW + 2 and dict(marks)[first_marked] == 1
    assert hub.game_list()[0]["trap"] == 1


@given(st.integers(1, 12))
def test_the_feed_history_is_bounded_and_loses_no_event(kept: int) -> None:
    history = FeedHistory(kept)
    for frame in GAME:
        history.add({**frame, "v": 1})
    frames = decode_history(history.encode(DEFAULT_GAME))
    assert frames is not None and frames[0] == HEADER and frames[-1] == RESULT
    steps = frames[1:-1]
    assert len(steps) == min(kept, len(STEPS))
    latest = {k: v for k, v in steps[-1].items() if k not in ("skipped", *EVENT_LISTS)}
    assert latest == {k: v for k, v in STEPS[-1].items() if k not in EVENT_LISTS}  # maps and all
    assert _events(steps) == _events(STEPS)
    record = start_record(frames[0])
    for frame in frames[1:]:
        record.apply(frame)
    assert record.catches == RESULT["catches"]


def test_a_history_too_large_for_a_link_is_folded_until_it_fits_and_loses_no_event() -> None:
    """1000 cycles of 400 robots pass the budget (a link drops an answer over MAX_PAYLOAD,
    and a late monitor would get nothing): folded, it fits, every event kept."""
    from chaincatch.protocol.feed_history import HISTORY_BUDGET
    from chaincatch.protocol.zconfig import MAX_PAYLOAD

    assert HISTORY_BUDGET < MAX_PAYLOAD
    history = FeedHistory()
    history.add({**HEADER, "v": 1})
    robots = [[x % 70 + 1, x // 70 + 1] for x in range(400)]
    steps = [
        {"type": "step", "step": k, "positions": robots, "roles": ["escapee"] * 400,
         "chain": [], "catches": [[k, 0, 1]] if k % 100 == 0 else [], "rejected": [],
         "missed": [[k, k % 400]]}
        for k in range(1, 1001)
    ]  # fmt: skip
    for frame in steps:
        history.add(frame)
    whole = len(msgpack.packb({"frames": history.frames()}, use_bin_type=True))
    budget = 1 << 20
    assert whole > budget  # as it stood, the answer would not fit
    frames = decode_history(history.encode(DEFAULT_GAME, budget))
    assert frames is not None and len(msgpack.packb(frames, use_bin_type=True)) <= budget
    kept = frames[1:]
    assert 1 < len(kept) < len(steps) and kept[-1]["step"] == 1000
    assert sum(1 + f.get("skipped", 0) for f in kept) == len(steps)  # every cycle counted
    assert _events(kept) == _events(steps)  # no catch, rejection or missed move lost
    history.add({**steps[-1], "step": 1001})
    assert len(decode_history(history.encode(DEFAULT_GAME, budget)) or []) == len(frames)


def test_a_history_answer_that_is_not_one_is_refused() -> None:
    assert decode_history(b"\xc1") is None
    assert decode_history(msgpack.packb({"v": 99, "frames": []})) is None
    assert decode_history(msgpack.packb({"v": 1, "frames": [1]})) is None
    assert decode_history(FeedHistory().encode("g")) == []


def camera(kind: str, number: int) -> Frame:
    content: dict[str, Any] = {"jpeg": "/9j/AAAA"} if kind == "image" else {"robots": {}}
    return {"type": kind, "game": DEFAULT_GAME, "frame": number, "time": 0.1 * number, **content}


def test_only_the_latest_camera_frames_wait_and_a_late_viewer_gets_them() -> None:
    hub = Hub()
    hub.publish(HEADER)
    with hub.subscribe() as viewer:
        for number in range(5):
            hub.publish(camera("poses", number))
            hub.publish(STEPS[number])
            hub.publish(camera("image", number))
        messages = viewer.take(timeout=0)
    assert messages is not None
    assert [m.kind for m in messages] == ["games", "header", "poses", "step", "image"]
    assert messages[2].frame["frame"] == 4 and messages[3].frame["skipped"] == 4
    with hub.subscribe() as late:
        kinds = [m.kind for m in late.take(timeout=0) or []]
    assert kinds == ["games", "header", "step", "poses", "image"]
    with pytest.raises(ProtocolError, match="not a JPEG"):
        hub.publish({**camera("image", 9), "jpeg": "PHN2Zz4="})
