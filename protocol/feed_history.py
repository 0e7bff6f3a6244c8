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

The answer is one msgpack map: ``{"v": VERSION, "game": id, "frames": [header, step...,
result?]}``, each frame as on the feed without its ``"v"``.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import msgpack

from chaincatch.protocol.messages import VERSION

Frame = dict[str, Any]

EVENT_LISTS = ("catches", "rejected", "missed")  # what folding must never lose
LIVE_MAPS = ("presence", "decision_ms", "link_health")  # the latest frame's only
KEPT_STEPS = 1000
# bytes: an answer stays under this, half the largest payload a link takes (zconfig's
# MAX_PAYLOAD), whatever the robots and the cycles
HISTORY_BUDGET = 2 << 20


def merge_steps(older: Mapping[str, Any], newer: Mapping[str, Any]) -> Frame:
    """One step frame standing for two: the newer state, with the older one's events kept.

    A client that cannot take every frame gets the latest positions, but the catches,
    rejected catches and missed moves of the frames it skipped are carried into the one
    it gets, in order, so its timeline stays complete.
    """
    merged = dict(newer)
    for key in EVENT_LISTS:
        merged[key] = list(older.get(key, [])) + list(newer.get(key, []))
    merged["skipped"] = int(older.get("skipped", 0)) + 1 + int(newer.get("skipped", 0))
    return merged


class FeedHistory:
    """The frames of one game as published so far (a new header starts a new game)."""

    def __init__(self, kept: int = KEPT_STEPS) -> None:
        self.kept = max(kept, 1)
        self.header: Frame | None = None
        self.steps: deque[Frame] = deque()
        self.latest: Frame | None = None
        self.result: Frame | None = None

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
                oldest = self.steps.popleft()
                self.steps[0] = merge_steps(oldest, self.steps[0])
        elif kind == "result":
            self.result = plain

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
        it fits (or holds one step frame), and keeps no more frames from then on."""
        while True:
            body = {"v": VERSION, "game": game, "frames": self.frames()}
            packed: bytes = msgpack.packb(body, use_bin_type=True)
            if len(packed) <= budget or not self._fold():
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
