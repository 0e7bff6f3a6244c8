"""Zenoh payloads larger than any of our messages are dropped by configuration.

Real Zenoh sessions on 127.0.0.1: a sender with Zenoh's own defaults (an outsider: 1 GiB
messages, shared memory) publishes payloads of several sizes to a session whose config
is ours (protocol/zconfig.py), directly and through a router of ours. Only the oversized
one is lost, and the sessions go on. Also: `MAX_PAYLOAD` is more than twice the largest
frame we send at the limits of the wire format.
"""

from __future__ import annotations

import json

import msgpack
import pytest
import zenoh
from process_cases import wait_for

from chaincatch.deploy.processes import free_port
from chaincatch.protocol import messages as m
from chaincatch.protocol.zconfig import MAX_PAYLOAD, ZenohOptions, build_config

pytestmark = pytest.mark.integration

SIZES = (1_000, 200_000, MAX_PAYLOAD - 64 * 1024, MAX_PAYLOAD + (1 << 20), 2_000)
OVERSIZED = MAX_PAYLOAD + (1 << 20)


def outsider(connect: str) -> zenoh.Config:
    """Zenoh's defaults, as anyone's session that reaches ours would have them."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([connect]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return config


def received(sub: zenoh.Session, pub: zenoh.Session) -> list[int]:
    """The sizes of SIZES that reach a subscriber on `sub`, published by `pub`, in order."""
    got: list[int] = []
    subscriber = sub.declare_subscriber(
        "cc-test/payload", lambda s: got.append(len(s.payload.to_bytes()))
    )
    # blocking, not Zenoh's default of dropping when its queue is full: on a loaded machine
    # the small last payload queued behind the large ones was dropped, and never came
    publisher = pub.declare_publisher(
        "cc-test/payload", congestion_control=zenoh.CongestionControl.BLOCK
    )
    wait_for(lambda: publisher.matching_status.matching, "the subscriber to be known", 20)  # type: ignore[attr-defined]
    for size in SIZES:
        publisher.put(b"x" * size)
    wait_for(lambda: got and got[-1] == SIZES[-1], "the last payload", 20)
    subscriber.undeclare()
    publisher.undeclare()
    return got


def test_every_config_limits_payloads_and_takes_no_shared_memory() -> None:
    config = build_config(ZenohOptions(listen=("tcp/127.0.0.1:7447",)))
    assert json.loads(config.get_json("transport/link/rx/max_message_size")) == MAX_PAYLOAD
    # shared memory would hand a payload of any size past the link's limit
    assert json.loads(config.get_json("transport/shared_memory/enabled")) is False


def test_a_session_of_ours_drops_an_oversized_payload_and_goes_on() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ours = build_config(ZenohOptions(listen=(endpoint,), mode="peer"))
    with zenoh.open(ours) as mine, zenoh.open(outsider(endpoint)) as theirs:
        got = received(mine, theirs)
    assert got == [s for s in SIZES if s != OVERSIZED]


def test_a_router_of_ours_forwards_no_oversized_payload() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = build_config(ZenohOptions(listen=(endpoint,), mode="router"))
    with (
        zenoh.open(router),
        zenoh.open(outsider(endpoint)) as listener,
        zenoh.open(outsider(endpoint)) as sender,
    ):
        got = received(listener, sender)
    assert got == [s for s in SIZES if s != OVERSIZED]


def test_the_limit_is_twice_the_largest_frame_at_the_wire_limits() -> None:
    n, far = m.MAX_AGENTS, m.MAX_COORD - 1
    names = [f"{'r' * 58}{i:06d}" for i in range(n)]  # 64 characters, the longest name
    cells = [[far - i % 7, far - i % 5] for i in range(n)]
    step = {  # a monitor step frame (coordinator monitor_step), every field at its longest
        "type": "step", "v": m.VERSION, "game": "g" * 64, "step": m.MAX_STEP - 1,
        "positions": cells, "roles": ["escapee"] * n, "chain": list(range(n)),
        "catches": [[i, i] for i in range(n)], "rejected": [], "missed": list(range(n)),
        "presence": dict.fromkeys(names, True), "decision_ms": dict.fromkeys(names, 123.456789),
    }  # fmt: skip
    largest = len(msgpack.packb(step, use_bin_type=True))
    start = m.GameStart("g" * 64, m.MAX_STEP - 1, far, far, tuple(names),
                        tuple((x, y) for x, y in cells), ("escapee",) * n)  # fmt: skip
    assert len(m.encode(start)) <= m.MAX_MESSAGE <= largest  # the others: 1 MiB on decode
    assert 2 * largest <= MAX_PAYLOAD <= 4 * largest, largest
