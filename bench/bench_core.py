"""Benchmark of the game core: one cycle (every agent decides, the rules applied), whole games.

Prints, each beside a baseline measured in the same run (machines are noisy: read the
ratios, and never assert a time in a test):

1. one cycle of 10, 100, 1000 and 10 000 agents (the last two also on arenas of the
   density of 100 agents on 75 x 75), median ms with the compiled core (the `fast` extra)
   and with the numpy reference, as ratios to numpy's all-pairs distances for 100 agents
   x 9 candidate cells (the first engine's baseline: about 0.3 ms on the reference machine);
2. whole `simulate` games of 100 agents (k-circle / tagging by default): agent-steps per
   CPU second, compiled and reference, beside MAgent2's C++ grid engine with random
   actions (bench/magent2_steps.py, run in a venv of its own, build/magent2, made on
   demand with `magent2` from PyPI). CPU time, not wall time: the machine is shared, and
   other work inflates wall time but not the CPU time a process is given. The two engines
   alternate, `--rounds` times, and each keeps its best round.

    python bench/bench_core.py [--cycles 200] [--games 3] [--rounds 3] [--no-magent2]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from chaincatch import compiled
from chaincatch.agent.strategies import decide, decide_reference
from chaincatch.coordinator.engine import simulate, start_game
from chaincatch.coordinator.rules import Cycle, apply_cycle, apply_cycle_reference
from chaincatch.protocol.params import make_params
from chaincatch.protocol.state import GameState

REFERENCE_BASELINE_MS = 0.3
# the targets: hold 1000 / 10 000 agents (at the density of 100 on 75 x 75) to these
HOLD_MS = {(1000, 237): 5.0, (10_000, 750): 50.0}
MAGENT2_TARGET = 1.5  # the target: simulate at 100 agents >= 1.5 x MAgent2's agent-steps/s
RUNS = [(10, 75), (100, 75), (1000, 75), (1000, 237), (10_000, 750)]
ROOT = Path(__file__).resolve().parent.parent
MAGENT2_VENV = ROOT / "build" / "magent2"

Decide = Callable[[GameState, np.ndarray], np.ndarray]
Apply = Callable[[GameState, np.ndarray], Cycle]
CORES: dict[str, tuple[Decide, Apply]] = {
    "compiled": (decide, apply_cycle),
    "reference": (decide_reference, apply_cycle_reference),
}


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


def cycle_times_ms(
    agents: int, size: int, cycles: int, escapee: str, chain: str, core: str
) -> np.ndarray:
    decide_fn, apply_fn = CORES[core]
    p = make_params(
        agents=agents, width=size, height=size, escapee=escapee, chain=chain, seed=1,
        max_steps=10**9,
    )  # fmt: skip
    state = start_game(p)
    for _ in range(30):  # leave the start: a chain forms, the escapees spread
        state = apply_cycle(state, decide(state, np.arange(state.n))).state
    times = []
    for _ in range(cycles):
        t = time.perf_counter()
        state = apply_fn(state, decide_fn(state, np.arange(state.n))).state
        times.append(time.perf_counter() - t)
    return np.asarray(times) * 1e3


def game_rate(games: int, escapee: str, chain: str, core: str) -> float:
    """Agent-steps per CPU second of whole 100-agent games (seeds 1..games)."""
    decide_fn, apply_fn = CORES[core]
    steps, cpu = 0, time.process_time()
    for seed in range(1, games + 1):
        p = make_params(agents=100, escapee=escapee, chain=chain, seed=seed)
        state = start_game(p)
        while not state.over:
            state = apply_fn(state, decide_fn(state, np.arange(state.n))).state
            steps += state.n
    return steps / (time.process_time() - cpu)


def simulate_rate(games: int, escapee: str, chain: str) -> float:
    """The same games through `simulate` itself (records, trap watch, result object)."""
    steps, cpu = 0, time.process_time()
    for seed in range(1, games + 1):
        result = simulate(make_params(agents=100, escapee=escapee, chain=chain, seed=seed))
        steps += 100 * int(result["steps"])
    return steps / (time.process_time() - cpu)


def magent2_python() -> Path:
    """build/magent2/bin/python, with magent2 installed there on first use."""
    python = MAGENT2_VENV / "bin" / "python"
    if not python.exists():
        print(f"making {MAGENT2_VENV} (magent2 from PyPI) ...", flush=True)
        subprocess.run([sys.executable, "-m", "venv", str(MAGENT2_VENV)], check=True)
        pip = [str(python), "-m", "pip", "install", "--quiet"]
        subprocess.run([*pip, "magent2"], check=True)
    return python


def magent2_rate(python: Path, steps: int) -> float:
    script = ROOT / "bench" / "magent2_steps.py"
    out = subprocess.run(
        [str(python), str(script), "--steps", str(steps)], check=True, capture_output=True,
        text=True,
    )  # fmt: skip
    return float(json.loads(out.stdout)["agent_steps_per_cpu_second"])


def print_cycles(base: float, cycles: int, escapee: str, chain: str) -> None:
    print(
        f"{'agents':>7} {'arena':>8} {'compiled ms':>12} {'x baseline':>11} "
        f"{'reference ms':>13} {'x baseline':>11} {'speed-up':>9} {'hold, x baseline':>17}"
    )
    for agents, size in RUNS:
        n = cycles if agents < 1000 else max(cycles // (4 if agents < 10_000 else 20), 10)
        fast = float(np.median(cycle_times_ms(agents, size, n, escapee, chain, "compiled")))
        ref_n = n if agents < 10_000 else 5
        ref = float(np.median(cycle_times_ms(agents, size, ref_n, escapee, chain, "reference")))
        hold = HOLD_MS.get((agents, size))
        goal = f"<= {hold / REFERENCE_BASELINE_MS:.1f}" if hold else "-"
        print(
            f"{agents:>7} {size:>4}x{size:<3} {fast:>12.3f} {fast / base:>11.2f} {ref:>13.3f} "
            f"{ref / base:>11.2f} {ref / fast:>8.1f}x {goal:>17}"
        )


def print_games(games: int, rounds: int, escapee: str, chain: str, magent: bool) -> None:
    python = magent2_python() if magent else None
    best: dict[str, float] = {}
    for _ in range(rounds):
        rates = {
            "compiled core": game_rate(games, escapee, chain, "compiled"),
            "simulate (compiled)": simulate_rate(games, escapee, chain),
            "numpy reference": game_rate(games, escapee, chain, "reference"),
        }
        if python is not None:
            rates["MAgent2, random actions"] = magent2_rate(python, 3000)
        for name, rate in rates.items():
            best[name] = max(best.get(name, 0.0), rate)
    yardstick = best.get("MAgent2, random actions")
    print(f"\nwhole games, 100 agents, {escapee} / {chain}, seeds 1..{games}; best of {rounds}")
    print(f"{'':>26} {'agent-steps/CPU s':>18} {'x MAgent2':>10} {'x reference':>12}")
    for name, rate in best.items():
        ratio = f"{rate / yardstick:>10.2f}" if yardstick else f"{'-':>10}"
        print(f"{name:>26} {rate:>18,.0f} {ratio} {rate / best['numpy reference']:>12.2f}")
    if yardstick:
        print(f"target: simulate >= {MAGENT2_TARGET} x MAgent2 (MAgent2: adversarial pursuit, "
              "45 x 45, 75 agents, step + rewards + observations)")  # fmt: skip


def main(cycles: int, games: int, rounds: int, escapee: str, chain: str, magent: bool) -> None:
    compiled.always()  # "compiled": the kernels at every size
    base = baseline_ms()
    print(
        f"baseline: numpy all-pairs distances, 100 agents x 9 cells: {base:.3f} ms "
        f"(reference machine: {REFERENCE_BASELINE_MS} ms)"
    )
    print(f"{escapee} escapees, {chain} chain; one cycle, median of {cycles} (fewer above 1000)")
    print_cycles(base, cycles, escapee, chain)
    print_games(games, rounds, escapee, chain, magent)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=200)
    ap.add_argument("--games", type=int, default=3, help="whole 100-agent games per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--escapee", default="k-circle")
    ap.add_argument("--chain", default="tagging")
    ap.add_argument("--no-magent2", action="store_true", help="skip MAgent2 (no venv made)")
    a = ap.parse_args()
    main(a.cycles, a.games, a.rounds, a.escapee, a.chain, not a.no_magent2)
