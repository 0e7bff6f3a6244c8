"""Benchmark of the core a single game chooses (chaincatch/compiled.py, PAYS_OFF_AGENTS).

A whole `chaincatch simulate --agents N` in a fresh process, as a user runs it, three ways
in turn, `--rounds` times: the core chosen by the game's size (CHAINCATCH_CORE unset), the
numpy reference (CHAINCATCH_CORE=numpy) and the compiled kernels (CHAINCATCH_CORE=numba,
the baseline: what every game played on before the choice). Prints the median wall time
of each and its ratio to the baseline of the same run; the choice is right where "chosen"
is the smaller of the other two. Machines are noisy: read the ratios.

    python bench/bench_core_choice.py [--agents 30 100 400 700] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

CORE_ENV = "CHAINCATCH_CORE"  # chaincatch/compiled.py's, not imported: a fresh process
WAYS = {"chosen": None, "numpy": "numpy", "numba": "numba"}


def wall_s(agents: int, core: str | None) -> float:
    env = {k: v for k, v in os.environ.items() if k != CORE_ENV}
    if core is not None:
        env[CORE_ENV] = core
    argv = [sys.executable, "-m", "chaincatch", "simulate", "--agents", str(agents), "--quiet"]
    began = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - began


def main(agent_counts: list[int], rounds: int) -> None:
    print("whole `simulate` in a fresh process, median wall s (x the numba baseline)")
    print(f"{'agents':>7}  " + "  ".join(f"{way:>16}" for way in WAYS))
    for agents in agent_counts:
        times: dict[str, list[float]] = {way: [] for way in WAYS}
        for _ in range(rounds):  # in turn: a drift of the machine's speed hits all alike
            for way, core in WAYS.items():
                times[way].append(wall_s(agents, core))
        base = statistics.median(times["numba"])
        cells = [f"{statistics.median(t):7.2f} ({statistics.median(t) / base:4.2f}x)" for t in
                 times.values()]  # fmt: skip
        print(f"{agents:>7}  " + "  ".join(f"{c:>16}" for c in cells), flush=True)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agents", type=int, nargs="+", default=[30, 100, 400, 700])
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    main(args.agents, args.rounds)
