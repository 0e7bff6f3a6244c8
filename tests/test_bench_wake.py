"""bench_wake: a call's CPU time leaves its pause out, and every step of a cycle runs."""

from __future__ import annotations

import time

from bench_cases import load_bench


def test_a_call_after_a_pause_is_timed_without_the_pause() -> None:
    bench = load_bench("bench_wake")
    took = bench.cpu_us(lambda: bench.spin(2000), 0.02, 3)  # 2 ms of CPU after 20 ms asleep
    assert 2000 <= took < 10_000, took
    started = time.monotonic()
    assert bench.cpu_us(lambda: None, 0.02, 3) < 1000  # a sleep is not CPU
    assert time.monotonic() - started >= 0.06  # ... but it was slept


def test_every_step_of_a_cycle_runs_and_gives_what_it_stands_for() -> None:
    steps = load_bench("bench_wake").cycle_steps(4)
    assert len(steps) == 7
    results = {name: step() for name, step in steps.items()}
    assert results["agent: unpack the state"][0] == "state"  # (kind, map)
    assert len(results["coordinator: apply_cycle"].state.positions) == 4
