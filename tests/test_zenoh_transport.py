"""The transport seam's contract, checked on the in-memory twin and on real Zenoh alike.

What the loops rely on: key expressions with `*` and `**`, queries answered from the
loop, liveliness tokens with history, and a token that goes when its transport closes.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

import pytest

from chaincatch.deploy.processes import free_port
from chaincatch.protocol.transport import (
    Asked,
    Event,
    Inbox,
    MemoryBus,
    Presence,
    Received,
    Transport,
    next_event,
)
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport


@contextmanager
def memory_pair() -> Iterator[Callable[[], Transport]]:
    bus = MemoryBus()
    yield bus.transport


@contextmanager
def zenoh_pair() -> Iterator[Callable[[], Transport]]:
    """The first transport asked for listens (a peer); the others are its clients."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    opened: list[Transport] = []

    def make() -> Transport:
        if not opened:
            transport = ZenohTransport.open(build_config(ZenohOptions(listen=(endpoint,))))
        else:
            transport = ZenohTransport.open(build_config(ZenohOptions(connect=(endpoint,))), 5.0)
        opened.append(transport)
        return transport

    try:
        yield make
    finally:
        for transport in reversed(opened):
            transport.close()


@pytest.fixture(params=["memory", "zenoh"])
def network(request: pytest.FixtureRequest) -> Iterator[Callable[[], Transport]]:
    maker = memory_pair if request.param == "memory" else zenoh_pair
    with maker() as factory:
        yield factory


E = TypeVar("E", bound=Event)


def wait_for(inbox: Inbox, kind: type[E], seconds: float = 5.0) -> E:
    for _ in range(100):
        event = next_event(inbox, seconds / 100)
        if isinstance(event, kind):
            return event
    raise AssertionError(f"no {kind.__name__} within {seconds} s")


def settle() -> None:
    threading.Event().wait(0.2)  # let Zenoh propagate declarations


def test_publish_reaches_matching_subscribers_only(network: Callable[[], Transport]) -> None:
    a, b = network(), network()
    star: Inbox = queue.SimpleQueue()
    deep: Inbox = queue.SimpleQueue()
    b.subscribe("chaincatch/g/move/*", star)
    b.subscribe("chaincatch/**", deep)
    settle()
    a.publish("chaincatch/g/move/3", b"m")
    a.publish("chaincatch/h/state", b"s")
    assert wait_for(star, Received) == Received("chaincatch/g/move/3", b"m")
    got = {wait_for(deep, Received).key for _ in range(2)}
    assert got == {"chaincatch/g/move/3", "chaincatch/h/state"}
    assert next_event(star, 0.3) is None


def test_a_query_is_answered_from_the_servers_loop(network: Callable[[], Transport]) -> None:
    server, asker = network(), network()
    inbox: Inbox = queue.SimpleQueue()
    server.serve("chaincatch/g/join", inbox)
    settle()
    answers: list[list[bytes]] = []
    thread = threading.Thread(
        target=lambda: answers.append(asker.ask("chaincatch/g/join", b"who", 5.0))
    )
    thread.start()
    asked = wait_for(inbox, Asked)
    assert isinstance(asked, Asked) and asked.payload == b"who"
    asked.answer(b"you")
    thread.join(timeout=10)
    assert answers == [[b"you"]]


def test_tokens_have_history_and_go_with_their_transport(network: Callable[[], Transport]) -> None:
    watcher, robot = network(), network()
    robot.announce("chaincatch/g/alive/fb1")
    settle()
    inbox: Inbox = queue.SimpleQueue()
    watcher.watch("chaincatch/g/alive/*", inbox)
    assert wait_for(inbox, Presence) == Presence("chaincatch/g/alive/fb1", True)
    robot.close()
    assert wait_for(inbox, Presence) == Presence("chaincatch/g/alive/fb1", False)
