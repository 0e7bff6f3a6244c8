"""Plugin calls off the main thread (a Dask worker's task thread) under a time limit run on
one helper thread for all of that thread's calls, not a thread started per call
(agent/guard.py `_on_helper_thread`); an overrun leaves its helper, and the next call has
a new one; a helper ends with the thread it served."""

from __future__ import annotations

import gc
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from chaincatch.agent import guard


@pytest.fixture(autouse=True)
def limited() -> Iterator[None]:
    guard.set_decision_timeout(5.0)
    try:
        yield
    finally:
        guard.set_decision_timeout(None)


def on_a_thread(work: Callable[[], Any]) -> Any:
    """`work()` on a thread of its own (as a Dask worker runs a game), its value."""
    out: list[Any] = []
    player = threading.Thread(target=lambda: out.append(work()))
    player.start()
    player.join(30)
    assert out, "the thread did not finish"
    return out[0]


def where() -> threading.Thread:
    return threading.current_thread()


def test_one_threads_calls_run_on_one_helper_not_a_thread_each() -> None:
    def play() -> tuple[threading.Thread, list[threading.Thread]]:
        return where(), [guard.guarded("x.py:f", "deciding", where) for _ in range(30)]

    caller, ran_on = on_a_thread(play)
    assert len({id(thread) for thread in ran_on}) == 1  # the threads are held: no id reused
    assert ran_on[0] is not caller and ran_on[0].name == "chaincatch-plugin"


def test_after_an_overrun_the_next_call_has_a_new_helper_and_its_answer() -> None:
    guard.set_decision_timeout(0.2)
    release = threading.Event()

    def play() -> tuple[str, threading.Thread, threading.Thread, int]:
        first = guard.guarded("x.py:f", "deciding", where)
        try:
            guard.guarded("x.py:f", "deciding", lambda: release.wait(30))
            said = "no overrun"
        except guard.DecisionTimeout as exc:
            said = str(exc)
        release.set()
        second = guard.guarded("x.py:f", "deciding", where)
        return said, first, second, guard.guarded("x.py:f", "deciding", lambda: 7)

    said, first, second, answer = on_a_thread(play)
    assert "'x.py:f' took longer than 0.2 s" in said
    assert second is not first and answer == 7
    first.join(10)  # the overrun's helper, released, ends
    assert not first.is_alive()


def test_a_helper_ends_with_the_thread_it_served() -> None:
    helper = on_a_thread(lambda: guard.guarded("x.py:f", "deciding", where))
    deadline = time.monotonic() + 10
    while helper.is_alive() and time.monotonic() < deadline:
        gc.collect()
        helper.join(0.05)
    assert not helper.is_alive()


def test_an_exit_on_the_helper_is_still_an_error_that_names_the_plugin() -> None:
    def play() -> str:
        try:
            guard.guarded("x.py:f", "deciding", lambda: os._exit(4))
        except guard.PluginExit as exc:
            return str(exc) + " | " + str(guard.guarded("x.py:f", "deciding", lambda: 5))
        return "no error"

    said = on_a_thread(play)
    assert "'x.py:f' called os._exit(4)" in said and said.endswith("| 5")
