"""Helpers for tests that run the command line as real processes.

They start and stop processes through `chaincatch.deploy.processes` (the one place that
does: `chaincatch_argv`, `stop`'s SIGINT then SIGKILL after a grace), adding only what a
test needs on top, such as the output in pipes (`run_cli`, `started`) or the game a test
expects (`expected_game`, `simulate`'s). `wait_for` is the tests' one poller: every wait
for a condition, with a deadline, goes through it.
"""

from __future__ import annotations

import json
import queue
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

from chaincatch.deploy.processes import (
    GRACE,
    Child,
    Process,
    chaincatch_argv,
    free_port,
    spawn,
    stop,
)
from chaincatch.protocol.transport import Event, Inbox, Presence, Transport, next_event

T = TypeVar("T")


def wait_for(
    condition: Callable[[], T | None],
    what: str | Callable[[], str],
    timeout: float = 10.0,
    *,
    every: float = 0.02,
    while_running: Child | None = None,
) -> T:
    """Poll `condition` every `every` s until it gives a true value, and return that value.

    AssertionError naming `what` (what is awaited; a function to say it only at the failure,
    e.g. with a log's tail) after `timeout` s, or as soon as `while_running` has exited
    without the condition met (a process that is gone will not bring it about).
    """
    deadline = time.monotonic() + timeout
    while True:
        exited = None if while_running is None else while_running.poll()
        value = condition()  # after the exit check: what it did before it exited counts
        if value:
            return value
        if exited is not None:
            raise AssertionError(f"the process exited ({exited}) while waiting for {_said(what)}")
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {_said(what)}")
        time.sleep(every)


def _said(what: str | Callable[[], str]) -> str:
    return what if isinstance(what, str) else what()


def wait_for_event(
    inbox: Inbox, matches: Callable[[Event], bool], what: str, timeout: float = 30.0
) -> Event:
    """`wait_for` an event of `inbox` that `matches` (those before it are read and dropped):
    that event."""

    def came() -> Event | None:
        while (event := next_event(inbox, 0)) is not None:
            if matches(event):
                return event
        return None

    return wait_for(came, what, timeout)


def wait_for_token(transport: Transport, key: str, timeout: float = 60.0) -> None:
    """Until a liveliness token on `key` is alive: the process that holds it is up."""
    presence: Inbox = queue.SimpleQueue()
    transport.watch(key, presence)
    wait_for_event(
        presence, lambda e: isinstance(e, Presence) and e.alive, f"a token on {key}", timeout
    )


def run_cli(
    *args: str,
    timeout: float | None = 240,
    python: str = sys.executable,
    cwd: str | Path | None = None,
    env: Mapping[str, str] | None = None,
    stdin: int | None = None,
    check: bool = False,
) -> subprocess.CompletedProcess[str]:
    """`chaincatch ARGS...` (`chaincatch_argv`, run by `python`) to its end, its stdout and
    stderr captured as text; the exit code is the test's to check (or `check`'s)."""
    return subprocess.run(
        chaincatch_argv(*args, python=python),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=check,
        cwd=cwd,
        env=env,
        stdin=stdin,
    )


class Simulated(NamedTuple):
    """The game `simulate` plays: its trace, and its result as `--json` prints it."""

    trace: Path
    result: str


def expected_game(folder: Path, *options: str, name: str = "simulated.jsonl") -> Simulated:
    """`chaincatch simulate OPTIONS... --json --trace folder/name` run to its end: the game a
    test's processes must play (byte for byte: the same options give the same game)."""
    trace = folder / name
    done = run_cli("simulate", *options, "--json", "--trace", str(trace), timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return Simulated(trace, done.stdout)


def expected_trace(folder: Path, *options: str, name: str = "simulated.jsonl") -> Path:
    """`expected_game`'s trace."""
    return expected_game(folder, *options, name=name).trace


def same_game_as_simulate(
    played: subprocess.CompletedProcess[str], trace: Path, *options: str
) -> None:
    """`played` (`chaincatch play OPTIONS... --json --trace TRACE`, or the like, run to its
    end) played simulate's game: the same trace, byte for byte, and the same result line."""
    assert played.returncode == 0, played.stderr[-3000:]
    expected = expected_game(trace.parent, *options, name=f"simulated-{trace.name}")
    assert trace.read_bytes() == expected.trace.read_bytes()
    assert played.stdout == expected.result


@contextmanager
def running(
    argv: Sequence[str],
    log: Path | None = None,
    stdout: int | None = subprocess.DEVNULL,
    grace: float = GRACE,
) -> Iterator[Process]:
    """`spawn(argv)` for the block; stopped (`stop`) when it ends."""
    proc = spawn(argv, log, stdout)
    try:
        yield proc
    finally:
        stop(proc, grace)
        if proc.stdout is not None:
            proc.stdout.close()


@contextmanager
def started(*args: str, grace: float = GRACE) -> Iterator[subprocess.Popen[str]]:
    """`chaincatch ARGS...`, its stdout and stderr in text pipes; stopped (`stop`: SIGINT,
    SIGKILL after `grace`) if it still runs when the block ends, then its pipes closed."""
    proc = subprocess.Popen(
        chaincatch_argv(*args),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        stop(proc, grace)
        with suppress(ValueError):  # already communicated: its pipes are closed
            proc.communicate()


@contextmanager
def router() -> Iterator[str]:
    """`chaincatch router` on a free port of 127.0.0.1 (no access rules): its endpoint;
    stopped with SIGINT at the end, and its exit code checked."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with started("router", "--listen", endpoint) as proc:
        assert proc.stderr is not None
        assert "listening" in proc.stderr.readline()
        yield endpoint
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0


def finish(proc: subprocess.Popen[str], timeout: float = 120) -> tuple[int, str, str]:
    """Wait for `proc` to end by itself: (exit code, stdout, stderr)."""
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def game_id(options: Sequence[str]) -> str:
    """A test id for the game of `options` (`--agents 5 --seed 2 ...`): its first four
    values, `5-2-...`."""
    return "-".join(options[1::2][:4])


def trace_steps(trace: Path) -> int:
    """How many step lines a (possibly still growing) trace holds so far."""
    try:
        return trace.read_text().count('"type":"step"')
    except FileNotFoundError:
        return 0


def step_lines(trace: Path) -> list[dict[str, Any]]:
    """The step lines a (possibly still growing) trace holds so far, parsed (a line still
    being written is left out)."""
    if not trace.exists():
        return []
    lines = [json.loads(ln) for ln in trace.read_text().splitlines() if ln.endswith("}")]
    return [line for line in lines if line.get("type") == "step"]


def interrupt_after_steps(
    argv: list[str], trace: Path, steps: int = 5, timeout: float = 120
) -> tuple[int, str, str]:
    """Start `argv`, wait until its trace has `steps` cycles, SIGINT it: (code, out, err)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(
            lambda: trace_steps(trace) >= steps,
            f"the game to start ({steps} cycles)",
            timeout,
            every=0.1,
            while_running=proc,
        )
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        stop(proc)
    return proc.returncode, out, err


def one_error_line(stderr: str, *words: str, among: str | None = None) -> str:
    """The one line of `stderr`, which holds no traceback and every word of `words`. With
    `among` (such as "error:"), stderr may say more than the error, e.g. a game's progress:
    the line is then the one line that holds `among`."""
    assert "Traceback" not in stderr, stderr
    if among is None:
        assert stderr.count("\n") == 1, stderr
        line = stderr
    else:
        lines = [line for line in stderr.splitlines() if among in line]
        assert len(lines) == 1, stderr
        line = lines[0]
    for word in words:
        assert word in line, stderr
    return line


def children_of(pid: int) -> list[int]:
    """The pids of the children of process `pid` right now (Linux /proc)."""
    found = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def wait_for_rows(results: Path, rows: int, proc: Child, timeout: float) -> None:
    """Until the results file of a running `chaincatch experiment` (`proc`) holds more than
    `rows` lines."""
    wait_for(
        lambda: results.exists() and results.read_text().count("\n") > rows,
        f"{rows} rows in {results}",
        timeout,
        every=0.05,
        while_running=proc,
    )


def wait_for_port(port: int, proc: subprocess.Popen[bytes], timeout: float = 60) -> None:
    """Until something listens on 127.0.0.1:`port` (AssertionError if `proc` exits first)."""

    def listens() -> bool:
        with socket.socket() as sock:
            return sock.connect_ex(("127.0.0.1", port)) == 0

    wait_for(listens, f"the router to listen on {port}", timeout, every=0.1, while_running=proc)
