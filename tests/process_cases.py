"""Helpers for tests that run the command line as real processes."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path


def trace_steps(trace: Path) -> int:
    """How many step lines a (possibly still growing) trace holds so far."""
    try:
        return trace.read_text().count('"type":"step"')
    except FileNotFoundError:
        return 0


def interrupt_after_steps(
    argv: list[str], trace: Path, steps: int = 5, timeout: float = 120
) -> tuple[int, str, str]:
    """Start `argv`, wait until its trace has `steps` cycles, SIGINT it: (code, out, err)."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and trace_steps(trace) < steps and proc.poll() is None:
            time.sleep(0.1)
        assert trace_steps(trace) >= steps, "the game did not start"
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, out, err
