"""Faults with real processes: an agent SIGKILLed mid-game, then restarted under its name.

The game goes on without it (its moves are missed, it is reported missing), and the new
process gets the same id back and plays on until game over. Only the processes this test
started are signalled, by PID.
"""

from __future__ import annotations

import logging
import os
import signal
import time
from typing import Any

import pytest

from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import step_line
from chaincatch.deploy.play import AgentProcesses, PlayOptions, agent_argv, play
from chaincatch.deploy.processes import Process, spawn, stop_all, wait_all
from chaincatch.protocol.params import make_params

pytestmark = pytest.mark.integration

KILL_AT, RESTART_AT = 20, 40
VICTIM = "robot-3"


def test_a_killed_agent_is_missed_then_rejoins_with_its_id(
    caplog: pytest.LogCaptureFixture,
) -> None:
    caplog.set_level(logging.WARNING, logger="chaincatch.coordinator")
    params = make_params(agents=5, seed=11, max_steps=600, width=40, height=40)
    options = PlayOptions(deadline=5.0)
    seen: dict[str, Any] = {}
    steps: list[dict[str, Any]] = []
    restarted: list[Process] = []

    def on_ready(game: str, endpoint: str, agents: AgentProcesses) -> None:
        seen.update(game=game, endpoint=endpoint, agents=agents)

    def on_cycle(cycle: Cycle) -> None:
        steps.append(step_line(cycle))
        k = cycle.state.step
        if k == KILL_AT:
            os.kill(seen["agents"].procs[VICTIM].pid, signal.SIGKILL)
        if k == RESTART_AT:
            argv = agent_argv(options, VICTIM, seen["game"], seen["endpoint"], 30.0)
            restarted.append(spawn(argv))
        time.sleep(0.01)  # about 6 s of game: time enough to restart a process

    try:
        outcome, codes = play(params, options=options, on_ready=on_ready, on_cycle=on_cycle)
    finally:
        wait_all(restarted, 20)  # it leaves on game over, else it is stopped
        stop_all(restarted)
    victim = 3
    missed = [victim in s["missed"] for s in steps]
    first_missed = missed.index(True) + 1
    back = len(missed) - missed[::-1].index(True) + 1  # first cycle played again
    assert KILL_AT < first_missed <= KILL_AT + 2
    assert RESTART_AT < back < len(steps), "the restarted agent never played"
    assert not any(missed[back - 1 :]), "after rejoining it misses no move"
    assert all(missed[first_missed - 1 : back - 1])
    assert codes[VICTIM] == -signal.SIGKILL
    assert all(code == 0 for name, code in codes.items() if name != VICTIM)
    assert [p.returncode for p in restarted] == [0]
    assert outcome.result["missed_moves"] == back - first_missed
    log = caplog.text
    assert f"robot {VICTIM} (id 3) is missing" in log
    assert f"robot {VICTIM} (id 3) is back" in log


def test_a_hung_agent_costs_one_deadline_per_cycle_then_plays_on() -> None:
    """SIGSTOP: its token stays (no lease expiry in 1 s), so each cycle waits the deadline."""
    params = make_params(agents=4, seed=12, max_steps=40, width=30, height=30)
    options = PlayOptions(deadline=0.3)
    seen: dict[str, Any] = {}
    steps: list[dict[str, Any]] = []

    def on_ready(game: str, endpoint: str, agents: AgentProcesses) -> None:
        seen["proc"] = agents.procs["robot-2"]

    def on_cycle(cycle: Cycle) -> None:
        steps.append(step_line(cycle))
        if cycle.state.step == 10:
            seen["proc"].send_signal(signal.SIGSTOP)
        if cycle.state.step == 13:
            seen["proc"].send_signal(signal.SIGCONT)

    try:
        outcome, codes = play(params, options=options, on_ready=on_ready, on_cycle=on_cycle)
    finally:
        seen["proc"].send_signal(signal.SIGCONT)  # never leave it stopped (no-op once reaped)
    hung = [i + 1 for i, s in enumerate(steps) if 2 in s["missed"]]
    assert hung and hung[0] in (11, 12) and hung[-1] <= 15, hung
    assert all(s["missed"] in ([], [2]) for s in steps)
    assert outcome.result["missed_moves"] == len(hung)
    assert set(codes.values()) == {0}
    assert outcome.rejected.get("stale", 0) >= 1  # its late moves came, and were refused
