"""Benchmark: what a pause costs the next call, for the steps of `play`'s cycle.

In `play` no process runs its cycle's code back to back: an agent waits for the state, the
coordinator for the moves, and meanwhile the other processes (or nothing) run on its core.
This times each step of a cycle, as its thread's CPU time, called back to back ("hot", the
baseline) and called after a pause of P ms (`time.sleep`), in the same run, and prints the
ratio. The steps: the coordinator's (decode a move, apply the rules, encode the state) and
an agent's (unpack the state, decide, encode the move); and, as the control, a busy loop of
50 us, what bench_play's floor spends for a decision.

    .venv/bin/python bench/bench_wake.py [--agents 10] [--pauses 0.1 1 3 10] [--calls 300]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable

import numpy as np
from bench_play import spend  # bench/ is on the path: this script's own folder

from chaincatch.agent.strategies import decide
from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.protocol.messages import Bounds, MoveMsg, StateMsg, decode, encode, kind_of
from chaincatch.protocol.params import make_params

WARM_CYCLES = 40  # a game some way in: a chain, catches behind it
SPIN_US = 50


def spin(us: int = SPIN_US) -> None:
    """What bench_play's floor spends for a decision: its very busy loop."""
    spend(us)


def cycle_steps(agents: int) -> dict[str, Callable[[], object]]:
    """Each step of one cycle of a game of `agents`, as a call that repeats it."""
    params = make_params(agents=agents, seed=1)
    state = start_game(params)
    for _ in range(WARM_CYCLES):
        state = apply_cycle(state, decide(state, np.arange(state.n))).state
    targets = decide(state, np.arange(state.n))
    bounds = Bounds.of(params)
    token = "0123456789abcdef"
    move = encode(MoveMsg("g", state.step + 1, 1, token, 3, 4, 250))
    raw_state = encode(StateMsg.of("g", state))
    return {
        "coordinator: decode a move": lambda: decode(MoveMsg, move, "g", bounds),
        "coordinator: apply_cycle": lambda: apply_cycle(state, targets),
        "coordinator: encode the state": lambda: encode(StateMsg.of("g", state)),
        "agent: unpack the state": lambda: kind_of(raw_state),
        "agent: decide": lambda: decide(state, [1]),
        "agent: encode the move": lambda: encode(MoveMsg("g", 2, 1, token, 3, 4, 250)),
        f"control: busy loop of {SPIN_US} us": spin,
    }


def cpu_us(step: Callable[[], object], pause_s: float, calls: int) -> float:
    """The median thread CPU time of `step`, each call after a pause (0: back to back)."""
    step()
    times = []
    for _ in range(calls):
        if pause_s > 0:
            time.sleep(pause_s)
        started = time.thread_time_ns()
        step()
        times.append(time.thread_time_ns() - started)
    return float(np.median(times)) / 1000.0


def main(agents: int, pauses: list[float], calls: int) -> int:
    steps = cycle_steps(agents)
    width = max(map(len, steps))
    heads = "".join(f" {f'{p:g} ms':>9}" for p in pauses)
    print(f"{'step (' + str(agents) + ' agents)':<{width}} {'hot us':>8}{heads}")
    for name, step in steps.items():
        hot = cpu_us(step, 0.0, calls)
        ratios = "".join(f" {cpu_us(step, p / 1000.0, calls) / hot:8.1f}x" for p in pauses)
        print(f"{name:<{width}} {hot:8.1f}{ratios}", flush=True)
    print(
        "hot: median thread CPU time of a call made back to back; then, for each pause, the "
        "median of a call made after sleeping that long, as a ratio to hot (same run)"
    )
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=10)
    parser.add_argument("--pauses", type=float, nargs="+", default=[0.1, 1.0, 3.0, 10.0])
    parser.add_argument("--calls", type=int, default=300)
    args = parser.parse_args()
    sys.exit(main(args.agents, args.pauses, args.calls))
