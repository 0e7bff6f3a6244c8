"""A resumed coordinator's monitor history holds the game from its first cycle: the cycles
its journal played are in it before any robot comes back, so a monitor started after the
crash shows the whole game, not only what came after the resume. In one process: the
coordinator in a thread on the in-memory bus, the monitor's query from the test."""

from __future__ import annotations

import itertools
import queue
import threading

from process_cases import wait_for

from chaincatch.coordinator.engine import Record, cycles, start_game
from chaincatch.coordinator.node import CoordinatorSettings, Outcome, Resumed, run_coordinator
from chaincatch.coordinator.trace import step_line
from chaincatch.protocol import keys
from chaincatch.protocol.feed_history import Frame, decode_history
from chaincatch.protocol.params import make_params
from chaincatch.protocol.transport import Inbox, MemoryBus, MemoryTransport, Stop

GAME = "resumed-history"


def history(monitor: MemoryTransport) -> list[Frame] | None:
    answers = monitor.ask(keys.monitor_history(GAME), b"", 1.0)
    return decode_history(answers[0]) if answers else None


def test_a_resumed_coordinators_history_holds_the_game_from_its_start() -> None:
    params = make_params(agents=6, width=20, height=20, max_steps=40, seed=4)
    start = start_game(params)
    done = list(itertools.islice(cycles(start_game(params)), 8))
    assert len(done) == 8 and not done[-1].state.over  # a game under way
    record = Record()
    for cycle in done:
        record.add(cycle)
    resumed = Resumed(done[-1].state, record, {}, tuple(done))
    bus, outcome = MemoryBus(), list[Outcome]()
    inbox: Inbox = queue.SimpleQueue()
    settings = CoordinatorSettings(GAME, join_timeout=60, linger=0)

    def coordinate() -> None:
        with bus.transport() as transport:
            outcome.append(run_coordinator(transport, inbox, start, settings, resumed=resumed))

    thread = threading.Thread(target=coordinate, daemon=True)
    thread.start()
    try:
        with bus.transport() as monitor:
            frames = wait_for(lambda: history(monitor), "the coordinator's history", 30)
    finally:
        inbox.put(Stop("test over"))
        thread.join(30)
    assert frames[0]["type"] == "header"
    steps = [f for f in frames if f["type"] == "step"]
    assert [f["step"] for f in steps] == list(range(1, 9))  # the journal's cycles, every one
    assert [f["positions"] for f in steps] == [step_line(c)["positions"] for c in done]
    assert outcome and outcome[0].aborted  # stopped while it waited for its robots
