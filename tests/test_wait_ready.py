"""`deploy.processes.wait_ready`: the one wait for a started process's ready line in its log
(the camera `play` starts, the router `launch` starts), with real processes."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from chaincatch.deploy.processes import spawn, stop, wait_ready

pytestmark = pytest.mark.process


def python(code: str, log: Path) -> list[str]:
    return [sys.executable, "-c", f"import sys, time\n{code}"]


def test_it_is_ready_once_the_line_is_in_the_log(tmp_path: Path) -> None:
    log = tmp_path / "part.log"
    proc = spawn(
        python("time.sleep(0.2); print('x: listening on 1', file=sys.stderr, flush=True); "
               "time.sleep(60)", log),
        log,
    )  # fmt: skip
    try:
        assert wait_ready(proc, log, "listening on", 60)
        assert proc.poll() is None
    finally:
        stop(proc, grace=5)


def test_a_process_that_exits_first_is_not_ready_and_says_its_code(tmp_path: Path) -> None:
    log = tmp_path / "part.log"
    proc = spawn(python("print('no luck', file=sys.stderr); raise SystemExit(3)", log), log)
    assert not wait_ready(proc, log, "listening on", 600)  # only the exit ends this wait
    assert proc.poll() == 3


def test_a_line_written_just_before_the_exit_still_counts(tmp_path: Path) -> None:
    log = tmp_path / "part.log"
    proc = spawn(python("print('listening on 1', file=sys.stderr)", log), log)
    proc.wait(timeout=60)
    assert wait_ready(proc, log, "listening on", 60)


def test_at_the_deadline_it_is_not_ready_having_said_it_waits(tmp_path: Path) -> None:
    log = tmp_path / "part.log"
    proc = spawn(python("time.sleep(60)", log), log)
    said: list[float] = []
    try:
        assert not wait_ready(proc, log, "listening on", 0.3, said.append, every=0.1)
        assert proc.poll() is None  # still running: the time ran out
        assert said and all(seconds >= 0.1 for seconds in said)
    finally:
        stop(proc, grace=5)
