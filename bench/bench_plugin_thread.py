"""Benchmark: a strategy plugin's calls off the main thread, as a Dask worker plays a game.

On a Dask worker a game is played on a task thread, where no signal can reach a plugin
that overruns its `--decision-timeout`, so each plugin call runs on a helper thread
(agent/guard.py). This times, in one run, the same game (`simulate`, its escapee a plugin
file, the paper's naive escapee written against chaincatch.agent.api) played:

- on the main thread: the baseline (the time limit is a SIGALRM timer, no helper thread);
- on a thread of its own, the time limit on: what a Dask worker does;

and, for the cost of a call alone, N guarded calls of a plugin that returns at once, on
the main thread (baseline) and on a thread. Each is the median wall time of `--rounds`
rounds, with its ratio to the baseline of the same run. Machines are noisy: read the ratio.

    .venv/bin/python bench/bench_plugin_thread.py [--agents 20] [--steps 300] [--calls 2000]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from chaincatch.agent import guard
from chaincatch.coordinator.engine import simulate
from chaincatch.protocol.params import make_params

PLUGIN = """
import numpy as np
from chaincatch.agent import api

def naive(c):
    return api.naive(c)
"""


def on_a_thread(work: Callable[[], Any]) -> Any:
    out: list[Any] = []
    player = threading.Thread(target=lambda: out.append(work()))
    player.start()
    player.join()
    return out[0]


def timed(work: Callable[[], Any], rounds: int) -> float:
    times = []
    for _ in range(rounds):
        began = time.perf_counter()
        work()
        times.append(time.perf_counter() - began)
    return statistics.median(times)


def calls(count: int) -> None:
    for _ in range(count):
        guard.guarded("bench:now", "deciding", lambda: 0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--agents", type=int, default=20)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    guard.set_decision_timeout(guard.DEFAULT_DECISION_TIMEOUT)  # as an experiment plays
    with tempfile.TemporaryDirectory() as tmp:
        plugin = Path(tmp) / "naive_plugin.py"
        plugin.write_text(PLUGIN)
        params = make_params(
            agents=args.agents, seed=1, max_steps=args.steps, escapee=f"{plugin}:naive"
        )
        simulate(params)  # the plugin loaded, numpy warm
        rows = [
            ("game on the main thread (baseline)", timed(lambda: simulate(params), args.rounds)),
            ("game on a thread (a Dask worker)",
             timed(lambda: on_a_thread(lambda: simulate(params)), args.rounds)),
            (f"{args.calls} calls on the main thread (baseline)",
             timed(lambda: calls(args.calls), args.rounds)),
            (f"{args.calls} calls on a thread",
             timed(lambda: on_a_thread(lambda: calls(args.calls)), args.rounds)),
        ]  # fmt: skip
    for i, (what, seconds) in enumerate(rows):
        base = rows[i - i % 2][1]
        print(f"{what:45} {seconds * 1000:9.1f} ms   x{seconds / base:5.2f}")


if __name__ == "__main__":
    main()
