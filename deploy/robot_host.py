"""What a robot host says: one line per game for all of its robots, from its agents' lines.

Each agent of `launch --host pi-a` says, for the person at that host (agent/node.py `say`,
in the lines of agent/lines.py, read back here by that module's patterns), when it is
seated, when the game is over (with the result) and what it waits for. Three robots on
a host would say each thing three times; `HostLines` folds them into one line for the
host: `pi-a: fb1 (id 0, catcher at 5, 13), fb2 (...), fb3 (...) seated in game lab`,
then `pi-a: game lab over at cycle 64: finished, 5 catch(es); fb1 made 3 catch(es), fb2
caught at cycle 7 by fb1, ...; waiting for the next game`. A line it does not know (a
warning, an error, a seat asked again mid-game) is passed on as it is. `relay` is the
I/O: one thread per agent reading its stderr into a queue.
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass, field
from typing import IO

from chaincatch.agent.lines import NEXT_GAME, WAITING, read_agent_line, read_over, read_seated


@dataclass
class HostLines:
    """The fold of one host's agent lines (pure: lines in, lines out)."""

    host: str
    robots: tuple[str, ...]
    seated: dict[str, str] = field(default_factory=dict)  # robot -> how it sits
    fates: dict[str, str] = field(default_factory=dict)  # robot -> what the game did to it
    said_seated: bool = False
    last_wait: str = ""

    def feed(self, line: str) -> list[str]:
        """The lines to print for one line an agent said."""
        found = read_agent_line(line)
        if found is None:
            return [line]
        name, text = found
        if (seat := read_seated(text)) is not None and not self.said_seated:
            self.seated[name] = f"{name} (id {seat.robot}, {seat.role} at {seat.cell})"
            if set(self.seated) < set(self.robots):
                return []
            self.said_seated, self.last_wait = True, ""
            sitting = ", ".join(self.seated[r] for r in self.robots if r in self.seated)
            return [f"{self.host}: {sitting} seated in game {seat.game}"]
        if (over := read_over(text)) is not None:
            self.fates[name] = over.fate
            if set(self.fates) < set(self.robots):
                return []
            fates = ", ".join(self.fates[r] for r in self.robots if r in self.fates)
            self.seated, self.fates, self.said_seated = {}, {}, False
            return [
                f"{self.host}: game {over.game} over at cycle {over.cycle}: "
                f"{over.how}; {fates}; waiting for the next game"
            ]
        if text.startswith(NEXT_GAME):
            return []  # said at the end of the game-over line
        if text.startswith(WAITING):  # every robot waits alike: once for the host
            if text == self.last_wait:
                return []
            self.last_wait = text
            return [f"{self.host}: {text}"]
        return [line]


def relay(name: str, stream: IO[str], lines: queue.SimpleQueue[str]) -> threading.Thread:
    """A daemon thread that puts every line of `stream` (an agent's stderr) in `lines`."""

    def read() -> None:
        for line in stream:
            lines.put(line.rstrip("\n"))

    thread = threading.Thread(target=read, name=f"relay-{name}", daemon=True)
    thread.start()
    return thread
