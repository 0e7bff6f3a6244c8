"""Nothing the user wrote is lost: a killed game keeps every finished cycle in
its trace, and a game stopped by Ctrl-C says in its result that it was stopped and how
many cycles it played. Real `chaincatch play` processes (a coordinator and one process per
agent over Zenoh on 127.0.0.1), in a process group of their own that the test signals as
a terminal would, and always ends.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import pytest
from process_cases import trace_steps, wait_for

from chaincatch.deploy.processes import chaincatch_argv

pytestmark = pytest.mark.process  # every test here starts the command as a process

PLAY = ["play", "--agents", "4", "--max-steps", "100000", "--rate", "10", "--quiet"]
LIMIT = 240.0  # seconds for anything to happen on a loaded machine


@contextmanager
def game(trace: Path, *extra: str) -> Iterator[subprocess.Popen[str]]:
    """`chaincatch play` in a session of its own; killed with its agents on exit."""
    argv = chaincatch_argv(*PLAY, "--trace", str(trace), *extra)
    proc = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=LIMIT)
        with suppress(ProcessLookupError):  # the agents too (same group): none outlives the test
            os.killpg(proc.pid, signal.SIGKILL)


def wait_for_steps(trace: Path, steps: int, proc: subprocess.Popen[str]) -> None:
    def what() -> str:  # with what it said once it has exited (a running game is not waited for)
        said = "" if proc.poll() is None else f": {proc.communicate()[1][-2000:]}"
        return f"{steps} cycles{said}"

    wait_for(lambda: trace_steps(trace) >= steps, what, LIMIT, while_running=proc)


def test_a_sigkill_loses_at_most_the_cycle_in_progress(tmp_path: Path) -> None:
    trace = tmp_path / "killed.jsonl"
    with game(trace) as proc:
        wait_for_steps(trace, 5, proc)
        seen = trace_steps(trace)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=LIMIT)
    text = trace.read_text()
    assert text.endswith("\n"), "a torn last line"
    lines = [json.loads(line) for line in text.splitlines()]  # every line whole
    assert lines[0]["type"] == "header"
    steps = [line["step"] for line in lines[1:]]
    assert steps == list(range(1, len(steps) + 1)) and len(steps) >= seen


def test_a_game_stopped_with_ctrl_c_says_so_and_how_far_it_went(tmp_path: Path) -> None:
    trace = tmp_path / "stopped.jsonl"
    with game(trace, "--json") as proc:
        wait_for_steps(trace, 5, proc)
        os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
        out, err = proc.communicate(timeout=LIMIT)
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    played = [line for line in lines if line["type"] == "step"]
    result = json.loads(out)
    assert result == {k: v for k, v in lines[-1].items() if k != "type"}, err
    assert result["stopped"] is True and result["finished"] is False
    assert result["cycles"] == len(played) == played[-1]["step"] >= 5
    assert f"stopped at cycle {result['cycles']}" in err
