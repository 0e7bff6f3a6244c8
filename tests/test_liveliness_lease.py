"""The liveliness lease with real processes: a hung process is seen gone fast, and comes back.

Each process is a separate OS process with the project's own Zenoh config (`build_config`):
a `chaincatch router`, token holders behind it as clients, and this test's watcher. A
SIGSTOPped holder loses its token when its own lease (zconfig.LEASE_MS) runs out, not
after Zenoh's 10 s; continued, its session comes back with its token. A router killed and
started again on the same port has every token back. The times are printed, not asserted
(the bounds below only tell the short lease from Zenoh's 10 s one on a loaded machine).
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import AbstractContextManager, ExitStack, contextmanager

import pytest

from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol.transport import Inbox, Presence, next_event
from chaincatch.protocol.zconfig import LEASE_MS, ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

ZENOH_DEFAULT_LEASE_S = 10.0
HUNG = "lease/hung"
SHORT_ENOUGH_S = 0.8 * ZENOH_DEFAULT_LEASE_S  # seen before the default lease could have

HOLDER = """
import sys, time
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport
endpoint, key = sys.argv[1], sys.argv[2]
with ZenohTransport.open(build_config(ZenohOptions(connect=(endpoint,))), retry_for=10) as transport:
    transport.announce(key)
    print("holding", flush=True)
    time.sleep(120)
"""


@contextmanager
def process(argv: list[str], ready: str, stream: str = "stdout") -> Iterator[subprocess.Popen[str]]:
    """A process that prints `ready` once it is up; SIGCONT then SIGKILL at the end."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pipe = proc.stdout if stream == "stdout" else proc.stderr
        assert pipe is not None
        line = pipe.readline()
        assert ready in line, f"{argv[:4]} did not start: {line!r}"
        yield proc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGCONT)  # never leave a stopped process behind
            proc.kill()
        proc.communicate(timeout=15)


def router(endpoint: str) -> AbstractContextManager[subprocess.Popen[str]]:
    return process(chaincatch_argv("router", "--listen", endpoint), "listening", "stderr")


def holder(endpoint: str, key: str) -> AbstractContextManager[subprocess.Popen[str]]:
    return process([sys.executable, "-c", HOLDER, endpoint, key], "holding")


def watcher(endpoint: str, inbox: Inbox) -> ZenohTransport:
    transport = ZenohTransport.open(build_config(ZenohOptions(connect=(endpoint,))), retry_for=10)
    transport.watch("lease/**", inbox)
    return transport


def wait_presence(inbox: Inbox, keys: list[str], alive: bool, timeout: float) -> dict[str, float]:
    """Seconds until each key of `keys` is seen alive (or gone); keys not seen are left out."""
    t0 = time.monotonic()
    seen: dict[str, float] = {}
    while len(seen) < len(keys) and (left := t0 + timeout - time.monotonic()) > 0:
        event = next_event(inbox, left)
        if isinstance(event, Presence) and event.key in keys and event.alive == alive:
            seen.setdefault(event.key, time.monotonic() - t0)
    return seen


def test_a_stopped_process_is_reported_gone_after_its_lease_and_comes_back() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    inbox: Inbox = queue.SimpleQueue()
    with router(endpoint), holder(endpoint, HUNG) as proc, watcher(endpoint, inbox):
        assert wait_presence(inbox, [HUNG], True, 10)
        os.kill(proc.pid, signal.SIGSTOP)
        gone = wait_presence(inbox, [HUNG], False, SHORT_ENOUGH_S).get(HUNG)
        time.sleep(max(0.0, LEASE_MS / 1000 * 2 - (gone or 0)))  # stopped well past its lease
        os.kill(proc.pid, signal.SIGCONT)
        back = wait_presence(inbox, [HUNG], True, 10).get(HUNG)
    print(f"\nlease {LEASE_MS} ms: a SIGSTOPped process seen gone after {gone} s, back {back} s")
    assert gone is not None, f"not reported gone within {SHORT_ENOUGH_S} s: the lease is not short"
    assert back is not None, "continued, its token never came back"


def test_a_restarted_router_brings_every_token_back() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = [f"lease/robot-{i}" for i in range(3)]
    inbox: Inbox = queue.SimpleQueue()
    with ExitStack() as stack:
        first_router = stack.enter_context(router(endpoint))
        for key in keys:
            stack.enter_context(holder(endpoint, key))
        stack.enter_context(watcher(endpoint, inbox))
        assert len(wait_presence(inbox, keys, True, 10)) == len(keys)
        first_router.kill()
        first_router.wait(10)
        time.sleep(1.0)
        restarted = time.monotonic()
        with router(endpoint):
            listening = time.monotonic() - restarted
            seen = wait_presence(inbox, keys, True, 15)
            all_back = time.monotonic() - restarted
    print(
        f"\nrouter restarted: listening after {listening:.2f} s, "
        f"every token back after {all_back:.2f} s"
    )
    assert sorted(seen) == keys, f"tokens not back: {sorted(set(keys) - set(seen))}"
