"""Faults with real processes: an agent SIGKILLed mid-game, then restarted under its name.

The game goes on without it (its moves are missed, it is reported missing), and the new
process gets the same id back and plays on until game over. Only the processes this test
started are signalled, by PID.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import step_line
from chaincatch.deploy.play import AgentProcesses, PlayOptions, agent_argv, play
from chaincatch.deploy.processes import Process, spawn, stop_all, wait_all
from chaincatch.protocol.params import make_params
from chaincatch.protocol.transport import Inbox, Stop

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
        time.sleep(0.01)  # about 6 s of game: time enough to restart a process, and
        if k > RESTART_AT and 3 in steps[-1]["missed"]:
            time.sleep(0.2)  # slower until it is back: a loaded machine starts it slowly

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
    """SIGSTOP for 3 cycles (0.9 s): its token stays (1.5 s lease), so each waits the deadline."""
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


def test_an_agent_stopped_for_15_s_is_reported_within_the_lease_and_plays_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """SIGSTOP for 15 s (ten leases): seen missing when its lease ends, not waited for after
    that; SIGCONT: its session comes back, it asks for its seat again and plays to the end."""
    caplog.set_level(logging.WARNING, logger="chaincatch.coordinator")
    params = make_params(agents=4, seed=11, max_steps=900, width=60, height=60, chain="random")
    options = PlayOptions(deadline=10.0)
    seen: dict[str, Any] = {}
    steps: list[dict[str, Any]] = []
    took: list[float] = []  # each cycle's wall time, from the previous cycle's end
    victim = 2

    def on_ready(game: str, endpoint: str, agents: AgentProcesses) -> None:
        seen["proc"] = agents.procs[f"robot-{victim}"]

    def on_cycle(cycle: Cycle) -> None:
        now = time.monotonic()
        took.append(now - seen.get("last", now))
        seen["last"] = now
        steps.append(step_line(cycle))
        if cycle.state.step == 20:
            seen["proc"].send_signal(signal.SIGSTOP)
            seen["stopped"] = now
        if "stopped" in seen and "continued" not in seen and now - seen["stopped"] >= 15.0:
            seen["proc"].send_signal(signal.SIGCONT)
            seen["continued"] = cycle.state.step
        time.sleep(0.02)  # about 40 cycles a second: the game outlasts the stop

    try:
        outcome, codes = play(params, options=options, on_ready=on_ready, on_cycle=on_cycle)
    finally:
        seen["proc"].send_signal(signal.SIGCONT)  # never leave it stopped (no-op once reaped)
    missed = [i + 1 for i, s in enumerate(steps) if victim in s["missed"]]
    assert missed, "the stopped agent was never missed"
    first, last = missed[0], missed[-1]
    slow = [k + 1 for k, t in enumerate(took) if t > 0.5 * options.deadline]
    print(f"\nSIGSTOP at cycle 20: cycle {first} took {took[first - 1]:.2f} s; slow cycles {slow}")
    # cycle 21's state is out before on_cycle(20) returns: the agent may have sent that move
    # before SIGSTOP reaches it, so its first miss is cycle 21 or 22 (CI saw 22)
    assert first in (21, 22) and missed == list(range(first, last + 1)), missed  # one run
    assert took[first - 1] < 0.8 * options.deadline, "the stop was seen only at the deadline"
    assert len(slow) == 0, "a cycle waited the deadline for the stopped agent"
    # back in the cycle after SIGCONT at the soonest (that cycle's state may reach it before
    # the coordinator has seen it back); the game may then end by a catch at any time, since
    # the missed moves changed it: ten cycles played after the last miss are enough
    assert seen["continued"] <= last, "it was back before it was continued"
    assert len(steps) - last >= 10, "it never played again after SIGCONT"
    assert all(s["missed"] == [] for s in steps[last:])
    assert outcome.result["missed_moves"] == len(missed)
    assert codes == {f"robot-{i}": 0 for i in range(4)}
    assert f"robot robot-{victim} (id {victim}) is missing" in caplog.text
    assert f"robot robot-{victim} (id {victim}) is back" in caplog.text


def test_the_agents_of_a_stopped_game_are_stopped_at_once_not_waited_for(
    tmp_path: Path,
) -> None:
    """An agent still waiting for its seat when the game is stopped (Ctrl-C at cycle 0)
    would wait out its join timeout: play SIGINTs it at once instead of waiting half its
    grace for it to leave (here 600 s, a process that never leaves by itself)."""
    sleeper = spawn([sys.executable, "-c", "import time; time.sleep(600)"], tmp_path / "s.log")
    agents = AgentProcesses(procs={"robot-0": sleeper}, game_stopped=True)
    stopping = threading.Thread(target=agents.stop, args=(1200.0,), daemon=True)
    stopping.start()
    try:
        stopping.join(60)
        assert not stopping.is_alive(), "stop() waited for an agent of a stopped game"
        assert agents.codes.keys() == {"robot-0"} and sleeper.poll() is not None
    finally:
        stop_all([sleeper], 5)


def test_a_game_stopped_before_it_starts_stops_its_agents_and_none_fails() -> None:
    """A Stop as soon as the agents are started: the outcome is stopped at cycle 0, play
    stops every agent at once, and none counts as failed (seated, waiting, or too late)."""
    params = make_params(agents=6, seed=2, width=20, height=20)
    inbox: Inbox = queue.SimpleQueue()
    seen: dict[str, AgentProcesses] = {}

    def on_ready(game: str, endpoint: str, agents: AgentProcesses) -> None:
        seen["agents"] = agents
        inbox.put(Stop("the test's Ctrl-C"))

    outcome, codes = play(params, inbox=inbox, on_ready=on_ready)
    assert outcome.aborted and outcome.played == 0
    assert seen["agents"].game_stopped
    assert len(codes) == 6 and seen["agents"].failed() == {}, codes
