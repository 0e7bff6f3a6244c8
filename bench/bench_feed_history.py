"""Benchmark: the coordinator keeps its monitor history every cycle (protocol/feed_history.py).

Past KEPT_STEPS cycles, each new step frame folds the oldest into the next. Folded by
copying (`merge_steps`, the baseline: every folded event copied at every cycle), a cycle
costs more the longer the game; folded in place (`FeedHistory`), a cycle costs its own
events. This feeds both the same game (`--missed` missed moves a cycle, a catch every 50
cycles) and prints, for each stretch of `--every` cycles, the microseconds a cycle took
and the ratio of `FeedHistory` to the baseline of the same run. Machines are noisy: read
the ratio, and how it moves with the cycle.

    .venv/bin/python bench/bench_feed_history.py [--cycles 20000] [--missed 20] [--every 5000]
"""

from __future__ import annotations

import argparse
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from chaincatch.protocol.feed_history import KEPT_STEPS, FeedHistory, merge_steps

Frame = dict[str, Any]


def step(k: int, missed: int) -> Frame:
    catches = [{"step": k, "by": 0, "caught": 1}] if k % 50 == 0 else []
    return {
        "type": "step", "step": k, "positions": [[k % 20, 3]] * 20, "roles": [0] * 20,
        "chain": [0], "catches": catches, "rejected": [], "missed": list(range(missed)),
    }  # fmt: skip


class CopyingHistory:
    """The baseline: the same bounded history, folded by copying."""

    def __init__(self) -> None:
        self.steps: deque[Frame] = deque()

    def add(self, frame: Frame) -> None:
        if frame.get("type") != "step":
            return
        self.steps.append(frame)
        if len(self.steps) > KEPT_STEPS:
            oldest = self.steps.popleft()
            self.steps[0] = merge_steps(oldest, self.steps[0])


def stretches(add: Callable[[Frame], None], cycles: int, missed: int, every: int) -> list[float]:
    """Microseconds a cycle took, stretch by stretch of `every` cycles."""
    took, began = [], time.perf_counter()
    for k in range(1, cycles + 1):
        add(step(k, missed))
        if k % every == 0:
            now = time.perf_counter()
            took.append((now - began) / every * 1e6)
            began = now
    return took


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cycles", type=int, default=20000)
    parser.add_argument("--missed", type=int, default=20, help="missed moves a cycle")
    parser.add_argument("--every", type=int, default=5000, help="cycles a stretch")
    args = parser.parse_args()
    history = FeedHistory()
    history.add({"type": "header", "game": "bench"})
    baseline = stretches(CopyingHistory().add, args.cycles, args.missed, args.every)
    in_place = stretches(history.add, args.cycles, args.missed, args.every)
    print(f"{args.missed} missed moves a cycle; us a cycle (in place / copying = ratio)")
    for n, (new, old) in enumerate(zip(in_place, baseline, strict=True), start=1):
        print(f"  cycles to {n * args.every:>6}: {new:8.1f} / {old:8.1f} = {new / old:.3f}")


if __name__ == "__main__":
    main()
