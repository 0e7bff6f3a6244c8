"""The one place that starts and stops the processes of a game (play, launch and the tests).

Every part runs as `python -m chaincatch COMMAND ...` (`chaincatch_argv`), its stderr in a
log file of a log directory (`log_dir`: the one asked for, or a temporary one), stdin
closed. It is stopped as a user stops it: SIGINT first, SIGKILL only after a grace period
(`stop`, `stop_all`), so every part can say goodbye on Zenoh and write its last lines.
"""

from __future__ import annotations

import selectors
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path

from chaincatch.errors import TransportError

GRACE = 10.0  # seconds between SIGINT and SIGKILL
Process = subprocess.Popen[bytes]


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
    stdout: int | None = subprocess.DEVNULL,
    env: Mapping[str, str] | None = None,
) -> Process:
    """Start `argv` with stdin closed and stderr into `log` (None: this process's stderr)."""
    if log is None:
        return subprocess.Popen(list(argv), stdin=subprocess.DEVNULL, stdout=stdout, env=env)
    with log.open("wb") as err:
        return subprocess.Popen(
            list(argv), stdin=subprocess.DEVNULL, stdout=stdout, stderr=err, env=env
        )


def stop(proc: Process, grace: float = GRACE) -> int:
    """SIGINT, then SIGKILL after `grace` seconds; the exit code."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=grace)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def wait_all(procs: Iterable[Process], seconds: float) -> None:
    """Wait up to `seconds` in all for every process to end (those that do not are left)."""
    deadline = time.monotonic() + seconds
    for proc in procs:
        try:
            proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
        except subprocess.TimeoutExpired:
            continue


def stop_all(procs: Iterable[Process], grace: float = GRACE) -> list[int]:
    """SIGINT every process at once, SIGKILL those still running `grace` s later; exit codes."""
    procs = list(procs)
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    wait_all(procs, grace)
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return [int(proc.returncode) for proc in procs]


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
