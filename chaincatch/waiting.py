"""A wait that tells the person at the host it still waits, and may give up at a deadline.

An agent or a gateway waiting for its game's coordinator, a session waiting for its router,
`launch` waiting for the router it started: each says, every so many seconds, what it waits
for and how long it has, whatever the log level, so that a wait never looks like a hang.
`Waiting` is that clock; the loop around it does the asking and the saying.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from chaincatch.errors import GameError


@dataclass
class Waiting:
    """Since `began`, a line due every `every` s, and over after `timeout` s (inf: never)."""

    began: float
    every: float
    timeout: float = math.inf
    said: int = 0  # lines said so far

    def waited(self, now: float) -> float:
        return now - self.began

    def over(self, now: float) -> bool:
        """The deadline has passed: the caller gives up."""
        return self.waited(now) >= self.timeout

    def due(self, now: float) -> float | None:
        """When a line is due, the whole seconds it is to say (a multiple of `every`), and
        the line counted as said; otherwise None."""
        waited = self.waited(now)
        if waited < (self.said + 1) * self.every:
            return None
        self.said = int(waited // self.every)
        return self.said * self.every


def no_coordinator(game: str, timeout: float) -> GameError:
    """Nobody answered for game `game` within `timeout` s: what to check."""
    return GameError(
        f"no coordinator of game {game!r} answered within {timeout:g} s; start it, check "
        "--game and --connect"
    )
