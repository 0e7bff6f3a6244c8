"""The one stop exception: a process was told to stop before its end.

A Stop event in an inbox (Ctrl-C, SIGTERM, the launcher, a test), or Ctrl-C in an
experiment run, raises `Stopped`; the loop that owns the process catches it, saves what it
has, and exits with its usual code. It is not an error: it says why, and how far it got.
"""

from __future__ import annotations


class Stopped(Exception):
    """Stopped before the end because of `reason`; `done` of `total` pieces of work finished
    (an experiment's games; 0 of 0 where nothing is counted)."""

    def __init__(self, reason: str = "stop", done: int = 0, total: int = 0) -> None:
        super().__init__(reason)
        self.reason = reason
        self.done = done
        self.total = total
