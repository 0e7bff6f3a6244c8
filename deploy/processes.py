"""The one place that starts and stops the processes of a game (play, launch and the tests).

Every part runs as `python -m chaincatch COMMAND ...` (`chaincatch_argv`), its stderr in a
log file of a log directory (`log_dir`: the one asked for, or a temporary one), stdin
closed. It is stopped as a user stops it: SIGINT first, SIGKILL only after a grace period
(`stop`, `stop_all`), so every part can say goodbye on Zenoh and write its last lines.
A part that says in its log when it is ready (the router "listening on", the camera's first
line) is waited for by `wait_ready`.

Many processes of this very interpreter (play's agents) are forked instead from a template
process (`Template`: multiprocessing's fork server) that has imported numpy, the
strategies and the agent's modules but opened no Zenoh session: each agent is still its
own OS process, opening its own session after the fork, but none pays Python's start and
the imports again (on two cores, 100 agents spent 10-15 s on them). As with any
multiprocessing program, a script that calls `play` keeps its top level under
`if __name__ == "__main__":` (a forked child imports the script's module again);
`python -m chaincatch`, the `chaincatch` command and pytest do.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from multiprocessing.process import BaseProcess
from pathlib import Path
from typing import IO, Protocol

from chaincatch.errors import EXIT_INTERRUPTED, TransportError
from chaincatch.waiting import Waiting

GRACE = 10.0  # seconds between SIGINT and SIGKILL
POLL_S = 0.05  # seconds between two looks at a log for its ready line
Process = subprocess.Popen[bytes]
# what the template imports once for every agent forked from it
TEMPLATE_PRELOAD = ("chaincatch.cli", "chaincatch.agent.node_cli", "chaincatch.deploy.processes")
SPAWN_ENV = "CHAINCATCH_SPAWN_AGENTS"  # "1": spawn every agent, never fork from a template
BEGIN_WAIT = 5.0  # seconds a signal waits for a forked process to begin (`Forked`)


class Child(Protocol):
    """What stopping a process needs: a spawned `Process` or a `Forked` one."""

    @property
    def pid(self) -> int: ...
    @property
    def returncode(self) -> int | None: ...
    def poll(self) -> int | None: ...
    def send_signal(self, sig: int) -> None: ...
    def wait(self, timeout: float | None = None) -> int: ...
    def kill(self) -> None: ...


def chaincatch_argv(command: str, *args: str, python: str = sys.executable) -> list[str]:
    """The command line of `chaincatch COMMAND ARGS...` run by `python`."""
    return [python, "-m", "chaincatch", command, *args]


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port free on `host` right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


@contextmanager
def log_dir(path: str | Path | None, prefix: str = "chaincatch-") -> Iterator[Path]:
    """`path` (made if needed), or a temporary directory removed at the end."""
    if path is not None:
        Path(path).mkdir(parents=True, exist_ok=True)
        yield Path(path)
        return
    with tempfile.TemporaryDirectory(prefix=prefix) as tmp:
        yield Path(tmp)


def spawn(
    argv: Sequence[str],
    log: Path | None = None,
    stdout: int | IO[bytes] | None = subprocess.DEVNULL,
    env: Mapping[str, str] | None = None,
    stderr: int | None = None,
) -> Process:
    """Start `argv` with stdin closed and stderr into `log` (None: `stderr`, by default
    this process's stderr)."""
    if log is None:
        return subprocess.Popen(
            list(argv), stdin=subprocess.DEVNULL, stdout=stdout, stderr=stderr, env=env
        )
    with log.open("wb") as err:
        return subprocess.Popen(
            list(argv), stdin=subprocess.DEVNULL, stdout=stdout, stderr=err, env=env
        )


def stop(proc: Child, grace: float = GRACE) -> int:
    """SIGINT, then SIGKILL after `grace` seconds; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def wait_all(procs: Iterable[Child], seconds: float) -> None:
    """Wait up to `seconds` in all for every process to end (those that do not are left)."""
    deadline = time.monotonic() + seconds
    for proc in procs:
        try:
            proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            continue


def stop_all(procs: Iterable[Child], grace: float = GRACE) -> list[int]:
    """SIGINT every process at once, SIGKILL those still running `grace` s later; exit codes."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    wait_all(procs, grace)
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
    return [proc.wait() for proc in procs]


def read_line(proc: Process, timeout_s: float, what: str) -> str:
    """The first line `proc` prints on its stdout pipe, waiting at most `timeout_s`."""
    assert proc.stdout is not None
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stdout, selectors.EVENT_READ)
        if not sel.select(timeout_s):
            raise TransportError(f"{what} printed nothing within {timeout_s:g} s")
    line = proc.stdout.readline().decode().strip()
    if not line:
        raise TransportError(f"{what} exited ({proc.poll()}) before printing a line")
    return line


def wait_ready(
    proc: Child,
    log: Path,
    ready: str,
    timeout_s: float,
    waiting: Callable[[float], None] | None = None,
    every: float = math.inf,
) -> bool:
    """Whether `proc` wrote its `ready` line into `log` (its stderr) within `timeout_s`
    (False: it exited first, or the time ran out; `proc.poll()` says which). While it
    waits, `waiting(seconds waited)` every `every` s."""
    clock = Waiting(time.monotonic(), every, timeout_s)
    mark = ready.encode()
    while mark not in log.read_bytes():
        now = time.monotonic()
        if proc.poll() is not None or clock.over(now):
            return False
        if waiting is not None and clock.due(now) is not None:
            waiting(clock.waited(now))
        time.sleep(POLL_S)
    return True


# --- forked from a template ----------------------------------------------------------


class Forked:
    """A process forked from the `Template`, seen through what `Child` needs.

    A signal waits until the process runs `run_forked`, which says so by creating its log
    (until BEGIN_WAIT s after the fork at most): before that, in the fork server's own
    code, a SIGINT is lost or ends it with 1 and no word, a failure that play would report
    for a mere Ctrl-C.
    """

    def __init__(self, proc: BaseProcess, log: Path | None = None) -> None:
        self._proc = proc
        self._log = log
        self._begun_by = time.monotonic() + BEGIN_WAIT

    @property
    def pid(self) -> int:
        assert self._proc.pid is not None
        return self._proc.pid

    @property
    def returncode(self) -> int | None:
        return self._proc.exitcode

    def poll(self) -> int | None:
        return self._proc.exitcode

    def send_signal(self, sig: int) -> None:
        if self._proc.exitcode is None:
            self._wait_begun()
            os.kill(self.pid, sig)

    def _wait_begun(self) -> None:
        while not self._begun() and time.monotonic() < self._begun_by:
            time.sleep(0.005)

    def _begun(self) -> bool:
        return self._log is None or self._log.exists() or self._proc.exitcode is not None

    def wait(self, timeout: float | None = None) -> int:
        self._proc.join(timeout)
        if self._proc.exitcode is None:
            raise subprocess.TimeoutExpired(f"chaincatch process {self.pid}", timeout or 0.0)
        return self._proc.exitcode

    def kill(self) -> None:
        if self._proc.exitcode is None:
            self._proc.kill()


class Template:
    """The template process agents are forked from (multiprocessing's fork server, with
    TEMPLATE_PRELOAD imported); None from `available` where it cannot serve."""

    def __init__(self) -> None:
        self._context = multiprocessing.get_context("forkserver")
        self._context.set_forkserver_preload(list(TEMPLATE_PRELOAD))

    @staticmethod
    def available(python: str) -> bool:
        """Whether agents run by `python` can be forked here (this interpreter, Unix, and
        not CHAINCATCH_SPAWN_AGENTS=1)."""
        same = os.path.realpath(python) == os.path.realpath(sys.executable)
        forks = "forkserver" in multiprocessing.get_all_start_methods()
        return same and forks and os.environ.get(SPAWN_ENV, "") != "1"

    def fork(self, args: Sequence[str], log: Path | None = None) -> Forked:
        """`chaincatch ARGS...` in a process forked from the template, stderr into `log`."""
        if log is not None:
            log.unlink(missing_ok=True)  # its log appears when it begins (`Forked`)
        proc = self._context.Process(
            target=run_forked, args=(list(args), str(log) if log else None), daemon=False
        )
        proc.start()
        return Forked(proc, log)


def run_forked(args: list[str], log: str | None) -> None:
    """The body of a forked process: `chaincatch ARGS...` as `python -m chaincatch` runs
    it, with stdout closed and stderr into `log`."""
    try:
        if log is not None:  # first: it says that this process runs our code now
            with open(log, "wb") as err:
                os.dup2(err.fileno(), 2)
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        from chaincatch.cli import main

        code = main(args)
    except KeyboardInterrupt:  # SIGINT before the command took over its stop: as cli.main
        code = EXIT_INTERRUPTED
    sys.exit(code)
