"""The coordinator has one loop: while it waits for the gateway it still answers joins and
stops on Ctrl-C. Real processes (`chaincatch coordinator --hardware`, two agents) over Zenoh
on 127.0.0.1; this test is the gateway: it holds the gateway's token and never reports."""

from __future__ import annotations

import queue
import signal
import time
from contextlib import ExitStack
from pathlib import Path

import pytest
from process_cases import running, wait_for_token

from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CycleGoal,
    GameOverMsg,
    JoinReply,
    JoinRequest,
    decode,
    encode,
    kind_of,
)
from chaincatch.protocol.transport import Inbox, Received, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

GAME = "one-loop"
HANDLED_WITHIN = 1.0  # seconds (the promise: both are handled within a second)
WAIT = 120.0  # seconds the coordinator would wait for a report: far longer than the test


def first(inbox: Inbox, wanted: type, timeout: float) -> tuple[object, float]:
    """The first message of kind `wanted` in `inbox`, and when it came (monotonic)."""
    deadline = time.monotonic() + timeout
    while (left := deadline - time.monotonic()) > 0:
        event = next_event(inbox, left)
        if isinstance(event, Received):
            kind, _ = kind_of(event.payload)
            if kind == wanted.KIND:  # type: ignore[attr-defined]
                return decode(wanted, event.payload, GAME), time.monotonic()
    raise AssertionError(f"no {wanted.__name__} within {timeout} s")


def rejoin(transport: ZenohTransport, name: str) -> tuple[JoinReply, float]:
    """Robot `name` asks for its seat again; the reply and how long it took."""
    asked = time.monotonic()
    replies = transport.ask(keys.join(GAME, name), encode(JoinRequest(GAME, name)), 10.0)
    took = time.monotonic() - asked
    assert replies, f"no answer to {name}'s join within 10 s"
    return decode(JoinReply, replies[0], GAME), took


def test_joins_and_ctrl_c_are_handled_while_the_coordinator_waits_for_the_gateway(
    tmp_path: Path,
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    options = ["--agents", "2", "--width", "12", "--height", "12", "--seed", "3"]
    coordinator_argv = chaincatch_argv(
        "coordinator",
        *options,
        "--robots",
        "a,b",
        "--game",
        GAME,
        "--listen",
        endpoint,
        "--hardware",
        "--hardware-timeout",
        f"{WAIT:g}",
    )
    with ExitStack() as stack:
        coordinator = stack.enter_context(running(coordinator_argv, tmp_path / "coordinator.log"))
        transport = stack.enter_context(
            ZenohTransport.open(
                build_config(ZenohOptions(mode="client", connect=(endpoint,))), retry_for=60
            )
        )
        goals: Inbox = queue.SimpleQueue()
        ends: Inbox = queue.SimpleQueue()
        transport.subscribe(keys.gateway_goal(GAME), goals)
        transport.subscribe(keys.events(GAME), ends)
        wait_for_token(transport, keys.coordinator(GAME))  # its queryables are declared by then

        # 1. waiting for the gateway's token: a robot's join is answered
        reply, took = rejoin(transport, "a")
        assert (reply.id, reply.cycle) == (0, 1)
        assert took < HANDLED_WITHIN, f"a join took {took:.2f} s while waiting for the gateway"

        # 2. the gateway is here, the agents play cycle 1, the coordinator waits for its report
        transport.announce(keys.gateway_alive(GAME))
        for name in ("a", "b"):
            argv = chaincatch_argv("agent", "--robot", name, "--game", GAME, "--connect", endpoint)
            stack.enter_context(running(argv, tmp_path / f"{name}.log"))
        goal, _ = first(goals, CycleGoal, 120)
        assert isinstance(goal, CycleGoal) and goal.step == 1

        # 3. while it waits for cycle 1's report: a rejoin, then Ctrl-C
        reply, took = rejoin(transport, "b")
        assert (reply.id, reply.cycle) == (1, 1)
        assert took < HANDLED_WITHIN, f"a rejoin took {took:.2f} s during the hardware wait"
        interrupted = time.monotonic()
        coordinator.send_signal(signal.SIGINT)
        over, at = first(ends, GameOverMsg, 30)
        assert isinstance(over, GameOverMsg) and over.aborted and over.cycle == 0
        assert at - interrupted < HANDLED_WITHIN, f"Ctrl-C took {at - interrupted:.2f} s"
        assert coordinator.wait(timeout=30) == 0
    log = (tmp_path / "coordinator.log").read_text()
    assert "coordinator stopped" in log and "stopped at cycle 0" in log
