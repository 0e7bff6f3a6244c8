"""An agent keeps its seat while its coordinator is gone, and gives up only after the grace.

Over the in-memory transport (the twin of Zenoh's liveliness: a crashed transport's token
goes at once): a coordinator crashes mid-game and a new one takes the game id; the agents
wait, ask for their seats again and play the new coordinator's game to the end, the very
game `simulate` plays. A coordinator that never comes back: the agents exit with 1 after
`coordinator_grace`, saying so.

Robust under load: the kernels are compiled (or loaded from numba's cache) by `simulate`
in this process before any clock starts: the coordinator's and the agents' threads would
otherwise do it on their first cycle, and it took 17 s here at a load of 11, longer than
an agent waited for its seat. Every wait is a deadline for a thread's end, never a sleep.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any

import pytest

from chaincatch.agent.node import EXIT_LOST, AgentSettings, CoordinatorWatch, run_agent
from chaincatch.coordinator.engine import simulate, start_game
from chaincatch.coordinator.node import CoordinatorSettings, Outcome, run_coordinator
from chaincatch.coordinator.rules import Cycle
from chaincatch.errors import ConfigError, TransportError
from chaincatch.protocol.params import Params, make_params
from chaincatch.protocol.transport import Inbox, MemoryBus, MemoryTransport, Stop

GAME = "grace"
SEAT_TIMEOUT_S = 30.0  # a deadline: an agent is seated as soon as the coordinator answers


def join_all(threads: list[threading.Thread], timeout: float) -> None:
    """Wait for every thread's end, all within one deadline."""
    deadline = time.monotonic() + timeout
    for thread in threads:
        thread.join(max(0.0, deadline - time.monotonic()))


class Agents:
    """One agent loop per robot, each in a thread on its own memory transport."""

    def __init__(self, bus: MemoryBus, names: tuple[str, ...], grace: float) -> None:
        self.inboxes: list[Inbox] = [queue.SimpleQueue() for _ in names]
        self.codes: dict[str, int] = {}
        self.threads = [
            threading.Thread(target=self._run, args=(bus, name, inbox, grace), daemon=True)
            for name, inbox in zip(names, self.inboxes, strict=True)
        ]
        for thread in self.threads:
            thread.start()

    def _run(self, bus: MemoryBus, name: str, inbox: Inbox, grace: float) -> None:
        settings = AgentSettings(GAME, name, join_timeout=SEAT_TIMEOUT_S, coordinator_grace=grace)
        with bus.transport() as transport:
            self.codes[name] = run_agent(transport, inbox, settings)

    def join(self, timeout: float) -> dict[str, int]:
        join_all(self.threads, timeout)
        for inbox in self.inboxes:  # never leave a thread behind, whatever went wrong
            inbox.put(Stop("test over"))
        return self.codes


class CoordinatorThread:
    """`run_coordinator` in a thread; `crash()` drops its transport as a SIGKILL would."""

    def __init__(
        self, bus: MemoryBus, params: Params, on_cycle: Any = None, **settings: Any
    ) -> None:
        self.transport: MemoryTransport = bus.transport()
        self.outcome: Outcome | None = None
        self.crashed = False
        self.thread = threading.Thread(
            target=self._run, args=(params, on_cycle, settings), daemon=True
        )
        self.thread.start()

    def _run(self, params: Params, on_cycle: Any, settings: dict[str, Any]) -> None:
        inbox: Inbox = queue.SimpleQueue()
        config = CoordinatorSettings(GAME, join_timeout=SEAT_TIMEOUT_S, **settings)
        try:
            self.outcome = run_coordinator(
                self.transport, inbox, start_game(params), config, on_cycle
            )
        except TransportError:
            assert self.crashed  # its transport was pulled away mid-game: as a killed process
        finally:
            self.transport.close()

    def crash(self) -> None:
        self.crashed = True
        self.transport.crash()


def test_agents_wait_for_a_new_coordinator_and_play_its_game_to_the_end() -> None:
    params = make_params(agents=4, width=20, height=20, max_steps=30, seed=3)
    expected = simulate(params)  # and the kernels compiled before any clock starts
    bus = MemoryBus()
    crashed_at: list[int] = []

    def crash_at_cycle_5(cycle: Cycle) -> None:
        if cycle.state.step == 5 and not crashed_at:
            crashed_at.append(5)
            first.crash()

    first = CoordinatorThread(bus, params, crash_at_cycle_5)
    agents = Agents(bus, start_game(params).names, grace=30.0)
    first.thread.join(30)
    assert crashed_at == [5] and first.outcome is None
    steps: list[Cycle] = []
    second = CoordinatorThread(bus, params, steps.append)  # the same game id, a fresh game
    second.thread.join(60)
    codes = agents.join(30)
    assert second.outcome is not None and not second.outcome.aborted
    assert second.outcome.result == expected
    assert len(steps) == params.max_steps or second.outcome.result["finished"]
    assert codes == {name: 0 for name in start_game(params).names}


def test_agents_give_up_after_the_grace_and_say_so(caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.WARNING, logger="chaincatch.agent")
    params = make_params(agents=3, width=16, height=16, max_steps=200, seed=4)
    simulate(params)  # the kernels compiled before any clock starts
    bus = MemoryBus()

    def crash_at_cycle_3(cycle: Cycle) -> None:
        if cycle.state.step == 3:
            coordinator.crash()

    coordinator = CoordinatorThread(bus, params, crash_at_cycle_3)
    agents = Agents(bus, start_game(params).names, grace=0.5)
    coordinator.thread.join(30)
    codes = agents.join(30)
    assert codes == {name: EXIT_LOST for name in start_game(params).names}
    assert f"the coordinator of game {GAME} is gone: waiting up to 0.5 s" in caplog.text
    assert f"the coordinator of game {GAME} has been gone for 0.5 s" in caplog.text


def test_the_watch_counts_the_grace_from_the_first_loss() -> None:
    watch = CoordinatorWatch(grace=10.0)
    assert not watch.back() and not watch.reseat and watch.wait_s(0.0) == 1.0
    watch.left(100.0)
    watch.left(105.0)  # gone again before it came back: the grace runs from 100
    assert watch.wait_s(109.5) == pytest.approx(0.5)
    assert not watch.given_up(109.9) and watch.given_up(110.0)
    assert watch.back() and watch.reseat and not watch.given_up(200.0)


def test_a_grace_of_zero_is_refused_with_what_to_give() -> None:
    with pytest.raises(ConfigError, match="--coordinator-grace 0: give the seconds"):
        AgentSettings(GAME, "robot-0", coordinator_grace=0.0)
