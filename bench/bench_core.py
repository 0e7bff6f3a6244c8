"""Benchmark of the game core: one cycle (every agent decides, the rules applied).

Prints the median and p90 cycle time for 10, 100 and 1000 agents, agent-steps per second,
and each as a ratio to a baseline measured in the same run: numpy's all-pairs distances
for 100 agents x 9 candidate cells each (issue 2 quotes about 0.3 ms for it on the 2-core
reference machine, and sets its targets there: 0.5 ms for a 100-agent cycle, 10 ms for a
1000-agent one, i.e. about 1.7x and 33x the baseline). Machines are noisy: read the
ratios, and never assert a time in a test.

    python bench/bench_core.py [--cycles 200] [--escapee k-circle] [--chain tagging]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from chaincatch.coordinator.engine import decide_all, start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.protocol.params import make_params

REFERENCE_BASELINE_MS = 0.3
TARGETS_MS = {100: 0.5, 1000: 10.0}  # where the baseline takes REFERENCE_BASELINE_MS
# (agents, arena side): 1000 agents on the default arena, and on 237 x 237, the density of
# 100 agents on 75 x 75
RUNS = [(10, 75), (100, 75), (1000, 75), (1000, 237)]


def baseline_ms(repeats: int = 300) -> float:
    """Median time of numpy all-pairs distances, 100 agents x 9 candidate cells each."""
    rng = np.random.default_rng(0)
    cx, cy = (rng.integers(1, 74, size=900).astype(np.float64) for _ in range(2))
    ax, ay = (rng.integers(1, 74, size=100).astype(np.float64) for _ in range(2))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        dx = cx[:, None] - ax[None, :]
        dy = cy[:, None] - ay[None, :]
        np.sqrt((dx * dx + dy * dy).min(axis=1))
        times.append(time.perf_counter() - t)
    return float(np.median(times)) * 1e3


def cycle_times_ms(agents: int, size: int, cycles: int, escapee: str, chain: str) -> np.ndarray:
    p = make_params(
        agents=agents,
        width=size,
        height=size,
        escapee=escapee,
        chain=chain,
        seed=1,
        max_steps=10**9,
    )
    state = start_game(p)
    for _ in range(30):  # leave the start: a chain forms, the escapees spread
        state = apply_cycle(state, decide_all(state)).state
    times = []
    for _ in range(cycles):
        t = time.perf_counter()
        state = apply_cycle(state, decide_all(state)).state
        times.append(time.perf_counter() - t)
    return np.asarray(times) * 1e3


def main(cycles: int, escapee: str, chain: str) -> None:
    base = baseline_ms()
    print(
        f"baseline: numpy all-pairs distances, 100 agents x 9 cells: {base:.3f} ms "
        f"(reference machine: {REFERENCE_BASELINE_MS} ms)"
    )
    print(f"{escapee} escapees, {chain} chain; {cycles} cycles each")
    print(
        f"{'agents':>7} {'arena':>8} {'median ms':>10} {'p90 ms':>8} {'x baseline':>11} "
        f"{'agent-steps/s':>14} {'target, x baseline':>19}"
    )
    for agents, size in RUNS:
        n = cycles if agents < 1000 else max(cycles // 4, 20)
        t = cycle_times_ms(agents, size, n, escapee, chain)
        med = float(np.median(t))
        target = TARGETS_MS.get(agents)
        goal = f"<= {target / REFERENCE_BASELINE_MS:.1f}" if target else "-"
        print(
            f"{agents:>7} {size:>4}x{size:<3} {med:>10.3f} {np.percentile(t, 90):>8.3f} "
            f"{med / base:>11.2f} {agents / med * 1e3:>14,.0f} {goal:>19}"
        )


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--escapee", default="k-circle")
    ap.add_argument("--chain", default="tagging")
    a = ap.parse_args()
    main(a.cycles, a.escapee, a.chain)
