"""What an agent says to the person at its host, each line with the pattern that reads it.

An agent process says, whatever the log level (agent/node.py `say`), when it is seated,
when its game is over (with the result) and what it waits for; `launch` reads those lines
back to fold a robot host's robots into one line a game (deploy/robot_host.py). Each line
is written by a function here and read by the pattern beside it, so the two cannot drift
apart (tests/test_agent_lines.py: a line written, read, gives back what it was written
from).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

AGENT_LINE = re.compile(r"^chaincatch agent (?P<name>\S+): (?P<text>.*)$")
SEATED = re.compile(
    r"^seated in game (?P<game>\S+) as id (?P<id>\d+) \((?P<role>\w+) at (?P<cell>-?\d+, -?\d+)\)$"
)
OVER = re.compile(
    r"^game (?P<game>\S+) over at cycle (?P<cycle>\d+): (?P<how>[^;]*); (?P<fate>.*)$"
)
NEXT_GAME = "waiting for the next game of "
WAITING = "waiting for "  # every line of a wait begins so


def agent_line(name: str, text: str) -> str:
    """The line robot `name`'s agent prints for `text`."""
    return f"chaincatch agent {name}: {text}"


def seated_text(game: str, robot: int, role: str, x: int, y: int) -> str:
    """'seated in game lab as id 0 (catcher at 5, 13)'."""
    return f"seated in game {game} as id {robot} ({role} at {x}, {y})"


def over_text(game: str, cycle: int, how: str, fate: str) -> str:
    """'game lab over at cycle 64: finished, 5 catch(es); fb1 caught at cycle 12 by fb3':
    `how` the game ended (no ';' in it), `fate` what it did to this robot."""
    return f"game {game} over at cycle {cycle}: {how}; {fate}"


def next_game_text(game: str) -> str:
    return f"{NEXT_GAME}{game} (until Ctrl-C)"


def waiting_text(game: str, seconds: float, limit: str) -> str:
    """'waiting for the coordinator of game lab: 15 s until Ctrl-C' (or 'of 60')."""
    return f"{WAITING}the coordinator of game {game}: {seconds:.0f} s {limit}"


@dataclass(frozen=True)
class Seated:
    """A seated line, read: the game, the robot's id, its role and its cell ("x, y")."""

    game: str
    robot: int
    role: str
    cell: str


@dataclass(frozen=True)
class Over:
    """A game-over line, read."""

    game: str
    cycle: int
    how: str
    fate: str


def read_agent_line(line: str) -> tuple[str, str] | None:
    """(robot name, text) of an agent's line; None for any other line."""
    found = AGENT_LINE.match(line)
    return None if found is None else (found["name"], found["text"])


def read_seated(text: str) -> Seated | None:
    found = SEATED.match(text)
    if found is None:
        return None
    return Seated(found["game"], int(found["id"]), found["role"], found["cell"])


def read_over(text: str) -> Over | None:
    found = OVER.match(text)
    if found is None:
        return None
    return Over(found["game"], int(found["cycle"]), found["how"], found["fate"])
