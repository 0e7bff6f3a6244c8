"""`play`'s agents are forked from a template process (deploy/processes.py `Template`).

Each agent is still its own OS process with its own Zenoh session, opened after the fork;
the template has imported what an agent needs and opened none. The game is simulate's.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path
from typing import Any

import pytest

from chaincatch.coordinator.engine import simulate
from chaincatch.deploy.play import AgentProcesses, PlayOptions, play
from chaincatch.deploy.processes import SPAWN_ENV, Forked, Template, free_port, stop_all
from chaincatch.errors import EXIT_INTERRUPTED
from chaincatch.protocol.params import make_params

pytestmark = pytest.mark.integration


def status(pid: int) -> dict[str, str]:
    lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    return dict(line.split(":\t", 1) for line in lines if ":\t" in line)


def test_agents_are_forked_from_a_template_without_a_session() -> None:
    params = make_params(agents=6, seed=3, max_steps=60)
    seen: dict[str, Any] = {}

    def on_ready(game: str, endpoint: str, agents: AgentProcesses) -> None:
        procs = list(agents.procs.values())
        seen["forked"] = all(isinstance(p, Forked) for p in procs)
        seen["pids"] = {p.pid for p in procs}
        parents = {int(status(p.pid)["PPid"]) for p in procs}
        seen["parents"] = parents
        # one thread: the template imported zenoh but started no session (a session runs
        # its own threads)
        seen["template_threads"] = [int(status(pid)["Threads"]) for pid in parents]

    outcome, codes = play(params, options=PlayOptions(), on_ready=on_ready)
    assert seen["forked"]
    assert len(seen["pids"]) == 6 and os.getpid() not in seen["pids"]
    assert len(seen["parents"]) == 1 and os.getpid() not in seen["parents"]
    assert seen["template_threads"] == [1]
    assert codes == {f"robot-{i}": 0 for i in range(6)}
    assert outcome.result == simulate(params)


def test_another_interpreter_is_spawned(monkeypatch: pytest.MonkeyPatch) -> None:
    """An agent python other than this one (a plugin's venv) cannot be forked from here;
    CHAINCATCH_SPAWN_AGENTS=1 spawns them all."""
    assert Template.available(os.path.realpath(sys.executable))
    assert not Template.available("/usr/bin/false")
    monkeypatch.setenv(SPAWN_ENV, "1")
    assert not Template.available(sys.executable)


def test_a_forked_agent_signalled_as_it_is_forked_stops_as_a_stop_not_a_failure(
    tmp_path: Path,
) -> None:
    """SIGINT at once after the fork (a Ctrl-C as play starts): it reaches the agent once it
    runs chaincatch's code, which ends it as a stop (0, or 130 before its own handler); in
    the fork server's code it would end it with 1 and no word."""
    template = Template()
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nobody there: the agents wait for their seats
    agents = [
        template.fork(
            ["agent", "--robot", f"r{i}", "--game", "g", "--connect", endpoint],
            tmp_path / f"r{i}.log",
        )
        for i in range(4)
    ]
    try:
        for agent in agents:
            agent.send_signal(signal.SIGINT)
        codes = [agent.wait(30) for agent in agents]
    finally:
        stop_all(agents, 5)
    assert set(codes) <= {0, EXIT_INTERRUPTED}, codes
