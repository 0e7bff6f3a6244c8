"""bench_play's floor: echo clients that spend one decision's CPU before they answer.

Real echo processes over real Zenoh on 127.0.0.1, as the benchmark runs them. The floor
is only a floor if every echo really spends its CPU: a round of two echoes that each
spend 30 ms of CPU on two cores cannot take less than 30 ms (wall time is never less than
a thread's CPU time), while the plain round takes a few milliseconds.
"""

from __future__ import annotations

import time
from types import ModuleType

import numpy as np
import pytest
from bench_cases import load_bench

pytestmark = pytest.mark.integration


def bench_play() -> ModuleType:
    return load_bench("bench_play")


def test_spend_uses_that_much_of_the_threads_cpu() -> None:
    bench = bench_play()
    started = time.thread_time()
    bench.spend(20_000)
    assert time.thread_time() - started >= 0.02
    started = time.thread_time()
    bench.spend(0)
    assert time.thread_time() - started < 0.02


def test_the_floor_round_waits_for_every_echo_to_spend_its_cpu() -> None:
    bench = bench_play()
    payload = bench.state_payload(2)
    floor = bench.raw_round(2, 5, payload, spend_us=30_000)
    assert floor.size == 5
    assert float(np.min(floor)) >= 0.03
    plain = bench.raw_round(2, 5, payload)
    assert float(np.median(plain)) < float(np.median(floor))
