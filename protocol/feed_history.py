"""The monitor feed's history: the game so far, for a monitor that joins late.

The coordinator keeps its game's monitor frames as it publishes them (the header, every
step frame, the result: docs/protocol.md, "The monitor feed") and answers them on
``chaincatch/<game>/monitor/history`` (`keys.monitor_history`). A monitor started at cycle
500 then shows the whole game so far: its timeline, every catch, every missed move.

Bounded, whatever the game's length and size: the latest `KEPT_STEPS` step frames are
kept (fewer when their answer would pass HISTORY_BUDGET bytes), and older ones are folded
into the oldest kept one (`merge_steps`: the later positions, the
events of both in order, ``skipped`` counting the cycles folded in). A kept step frame is
lean (without the per-robot maps that only the latest one needs: presence, decision
times, link health); the latest is kept whole.

Folding is in place: the folded frame's event lists are the history's own and grow by the
next frame's events only, so a cycle costs the same at cycle 20 000 as at cycle 2 000; and
they hold at most EVENTS_KEPT events (more than any answer within the budget can carry),
the oldest dropped and counted in ``dropped`` as below, so the memory of a game of hours
stays bounded between two requests.

Folded down to one step frame, a long game can still hold more events than the budget
(thousands of missed moves a cycle, for hours): then the oldest events go, missed moves
first, then rejected catches, then catches (`drop_oldest`), and the step frame says how many
in ``dropped`` (a count, summed when frames are merged), which the monitor shows. Before
any event goes, the latest frame's per-cycle extras do (the per-robot maps, the
explanations, the camera's poses: the next frame of the feed brings them again). What is
left is the header, one step frame's positions, roles and chain, and the result: the size
of the game, not of its length.

The answer is one msgpack map: ``{"v": VERSION, "game": id, "frames": [header, step...,
result?]}``, each frame as on the feed without its ``"v"``.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from typing import Any

import msgpack

from chaincatch.protocol.messages import VERSION

Frame = dict[str, Any]

EVENT_LISTS = ("catches", "rejected", "missed")  # what folding must never lose
DROP_ORDER = ("missed", "rejected", "catches")  # what a history past its budget drops first
LIVE_MAPS = ("presence", "decision_ms", "link_health")  # the latest frame's only
# a cycle's own extras, which the next frame of the feed brings again: the first to go
FRESH_EXTRAS = (*LIVE_MAPS, "explain", "observed")
KEPT_STEPS = 1000
# bytes: an answer stays under this, half the largest payload a link takes (zconfig's
# MAX_PAYLOAD), whatever the robots and the cycles
HISTORY_BUDGET = 2 << 20
# events kept folded: an event packs into one byte at least, so no answer within the budget
# holds more (the memory of a game of hours stays bounded between two monitors' requests)
EVENTS_KEPT = HISTORY_BUDGET


def merge_steps(older: Mapping[str, Any], newer: Mapping[str, Any]) -> Frame:
    """One step frame standing for two: the newer state, with the older one's events kept.

    A client that cannot take every frame gets the latest positions, but the catches,
    rejected catches and missed moves of the frames it skipped are carried into the one
    it gets, in order, so its timeline stays complete.
    """
    return _merged(older, newer, {key: list(older.get(key, [])) for key in EVENT_LISTS})


def fold_into(folded: Frame, newer: Mapping[str, Any]) -> Frame:
    """`merge_steps(folded, newer)` for a `folded` frame that `merge_steps` or `fold_into`
    made (its event lists are the caller's own): they grow in place by `newer`'s events,
    so a long run of folds costs the events folded, not the events so far at every fold."""
    return _merged(folded, newer, {key: folded[key] for key in EVENT_LISTS})


def _merged(older: Mapping[str, Any], newer: Mapping[str, Any], events: Frame) -> Frame:
    """`newer` with `events` (the older frame's lists, or copies of them) extended by its
    own events, and the counts of both."""
    merged = dict(newer)
    for key, kept in events.items():
        kept.extend(newer.get(key, []))
        merged[key] = kept
    merged["skipped"] = int(older.get("skipped", 0)) + 1 + int(newer.get("skipped", 0))
    if "dropped" in older or "dropped" in newer:
        merged["dropped"] = int(older.get("dropped", 0)) + int(newer.get("dropped", 0))
    return merged


def drop_first(step: Frame, count: int) -> None:
    """The `count` oldest events of `step` (its own lists) dropped, of the lists of
    DROP_ORDER in turn, and counted in "dropped"."""
    left = count
    for key in DROP_ORDER:
        take = min(left, len(step[key]))
        del step[key][:take]
        left -= take
    step["dropped"] = int(step.get("dropped", 0)) + count - left


def drop_oldest(step: Mapping[str, Any], over: int) -> Frame | None:
    """`step` with about `over` bytes of its oldest events dropped, of the first list of
    DROP_ORDER that has any, and counted in "dropped"; None when it holds no event."""
    for key in DROP_ORDER:
        events = list(step.get(key, []))
        if events:
            each = len(msgpack.packb(events, use_bin_type=True)) / len(events)
            count = min(len(events), max(1, math.ceil(over / each)))
            dropped = int(step.get("dropped", 0)) + count
            return {**step, key: events[count:], "dropped": dropped}
    return None


class FeedHistory:
    """The frames of one game as published so far (a new header starts a new game)."""

    def __init__(self, kept: int = KEPT_STEPS, events_kept: int = EVENTS_KEPT) -> None:
        self.kept = max(kept, 1)
        self.events_kept = events_kept
        self.header: Frame | None = None
        self.steps: deque[Frame] = deque()
        self.latest: Frame | None = None
        self.result: Frame | None = None
        self._folded: Frame | None = None  # the oldest step frame, made here: its own lists

    def add(self, frame: Mapping[str, Any]) -> None:
        """Keep a frame of the feed (header, step or result)."""
        plain = {k: v for k, v in frame.items() if k != "v"}
        kind = plain.get("type")
        if kind == "header":
            self.header, self.latest, self.result = plain, None, None
            self.steps.clear()
        elif kind == "step":
            self.latest = plain
            self.steps.append({k: v for k, v in plain.items() if k not in LIVE_MAPS})
            if len(self.steps) > self.kept:
                self._fold_oldest()
        elif kind == "result":
            self.result = plain

    def _fold_oldest(self) -> None:
        """The oldest step frame folded into the next (as `merge_steps`), at the cost of the
        next one's events only: the folded frame's lists are this history's own (made by
        the first fold) and grow in place, so a long game's cycle does not copy them all."""
        oldest = self.steps.popleft()
        newer = self.steps[0]
        merged = fold_into(oldest, newer) if oldest is self._folded else merge_steps(oldest, newer)
        events = sum(len(merged[key]) for key in EVENT_LISTS)
        if events > self.events_kept:  # more than an answer holds: down to 3/4, now and then
            drop_first(merged, events - self.events_kept * 3 // 4)
        self.steps[0] = self._folded = merged

    def frames(self) -> list[Frame]:
        """The header, the step frames so far (the latest whole), the result if any."""
        if self.header is None:
            return []
        steps = list(self.steps)
        if steps and self.latest is not None:
            steps[-1] = {**self.latest, **steps[-1], **_maps(self.latest)}
        return [self.header, *steps, *([self.result] if self.result is not None else [])]

    def encode(self, game: str, budget: int = HISTORY_BUDGET) -> bytes:
        """The answer of the history queryable, within `budget` bytes: a history larger
        than that (a long game of many robots) is folded, two step frames into one, until
        it fits, and keeps no more frames from then on; one step frame still too large
        loses the latest's fresh extras, then its oldest events (counted in "dropped")."""
        while True:
            body = {"v": VERSION, "game": game, "frames": self.frames()}
            packed: bytes = msgpack.packb(body, use_bin_type=True)
            over = len(packed) - budget
            if over <= 0 or not (self._fold() or self._freshen() or self._drop(over)):
                return packed

    def _fold(self) -> bool:
        """Every two step frames merged into one (`merge_steps`); False if one is left."""
        steps = list(self.steps)
        if len(steps) <= 1:
            return False
        folded = [merge_steps(a, b) for a, b in zip(steps[::2], steps[1::2], strict=False)]
        if len(steps) % 2:
            folded.append(steps[-1])
        self.steps = deque(folded)
        self.kept = len(folded)
        return True

    def _drop(self, over: int) -> bool:
        """About `over` bytes of the one step frame's oldest events dropped; False if it
        has none left."""
        if not self.steps:
            return False
        lighter = drop_oldest(self.steps[0], over)
        if lighter is None:
            return False
        self.steps[0] = lighter
        return True

    def _freshen(self) -> bool:
        """The latest frame without its fresh extras; False if it has none."""
        latest = self.latest
        if latest is None or not any(k in latest for k in FRESH_EXTRAS):
            return False
        self.latest = {k: v for k, v in latest.items() if k not in FRESH_EXTRAS}
        if self.steps:
            step = self.steps[-1]
            self.steps[-1] = {k: v for k, v in step.items() if k not in FRESH_EXTRAS}
        return True


def _maps(frame: Frame) -> Frame:
    return {k: frame[k] for k in LIVE_MAPS if k in frame}


def decode_history(payload: bytes) -> list[Frame] | None:
    """The frames of a history answer, or None if it is not one of this version."""
    try:
        body = msgpack.unpackb(payload, raw=False)
    except (ValueError, msgpack.UnpackException):
        return None
    if not isinstance(body, dict) or body.get("v") != VERSION:
        return None
    frames = body.get("frames")
    if not isinstance(frames, list) or not all(isinstance(f, dict) for f in frames):
        return None
    return frames
