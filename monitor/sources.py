"""Frame sources: where the monitor's frames come from (the seam for the live Zenoh feed).

A frame source is anything with a ``frames()`` iterator of frame dicts (frames.py): a
header, then step frames, then a result, per game, games possibly interleaved and told
apart by their ``"game"`` key. ``close()``, when present, ends a blocking ``frames()`` from
another thread. The replay source reads a trace (replay.py); `MemorySource` is the
in-memory twin that tests and demos push frames into; the live source
(``zenoh_live.LiveSource``) yields the same dicts from the coordinators' monitor feed.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol, runtime_checkable

from chaincatch.monitor.frames import Frame


@runtime_checkable
class FrameSource(Protocol):
    """What the monitor reads: frames, until the source ends or is closed."""

    def frames(self) -> Iterator[Frame]: ...


class MemorySource:
    """Frames pushed by the caller, read once by `frames()`; `end()` or `close()` stops it."""

    def __init__(self, frames: Iterable[Frame] = ()) -> None:
        self._queue: queue.SimpleQueue[Frame | None] = queue.SimpleQueue()  # None: the end
        for frame in frames:
            self.push(frame)

    def push(self, frame: Frame) -> None:
        self._queue.put(frame)

    def end(self) -> None:
        self._queue.put(None)

    close = end

    def frames(self) -> Iterator[Frame]:
        while True:
            item = self._queue.get()
            if item is None:
                return
            yield item


def paced(
    frames: Iterable[Frame],
    cycles_per_second: float,
    sleep: Callable[[float], None] = time.sleep,
    clock: Callable[[], float] = time.monotonic,
) -> Iterator[Frame]:
    """The frames, each step frame held back to `cycles_per_second` (a replay's speed)."""
    period = 1.0 / cycles_per_second if cycles_per_second > 0 else 0.0
    due = clock()
    for frame in frames:
        if frame.get("type") == "step" and period:
            due += period
            delay = due - clock()
            if delay > 0:
                sleep(delay)
            else:
                due = clock()  # late: do not rush to catch up
        yield frame
