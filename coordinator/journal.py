"""The coordinator's journal: every finished cycle on disk, so a killed coordinator resumes.

A journal is JSON Lines, like a trace: a first line naming the game (its id and the trace
header of its start: seed, arena, every parameter, every robot's name, cell and role), then
a `seats` line whenever the robots' tokens change, and one `cycle` line per finished cycle
with everything the next cycle needs (the state after it: cells, roles, chain, leader,
target, the links under grace; its catches, rejected catches and missed moves). The rules'
seeded draws are functions of (seed, cycle), so the state is the whole seed stream.

The pure part reads and checks a journal's text: each record's shape as it is read
(`read_journal`), then that it is this game's (`check_same_game`), every value and the
game's invariants on every state (`check_cycles`, coordinator/journal_checks.py, which
rebuilds each cycle as it checks it: the journal is walked once), and that the game is not
over (`check_unfinished`: a finished game is never taken for a crash). `JournalFile` is the edge: it locks the file (one
coordinator a journal), drops a torn last record (a line the kill cut short), then appends
each record and flushes and fsyncs it before `append` returns, so a record is on disk
before the coordinator publishes the next state. A record the disk cannot take is cut off
again: the journal always ends on a whole record, and the game resumes from it.
"""

from __future__ import annotations

import fcntl
import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from chaincatch.checks import json_value
from chaincatch.closing import Closing
from chaincatch.coordinator.journal_checks import (
    check_cycle,
    check_ids,
    check_opening,
    check_shape,
    check_step,
    check_tokens,
    damaged,
)
from chaincatch.coordinator.rules import Catch, Cycle, RejectedCatch
from chaincatch.coordinator.trace import dumps, header_line, step_line
from chaincatch.errors import ConfigError
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import ROLE_CODES, GameState

JOURNAL_VERSION = 1


class JournalError(ConfigError):
    """A journal that cannot be resumed from as given (another game, damaged)."""


class FinishedJournal(JournalError):
    """The journal of a game that is over: never resumed. It carries what it holds, for the
    one thing still to do with it (coordinator/resume.py `finish_trace`)."""

    def __init__(self, message: str, journal: Journal) -> None:
        super().__init__(message)
        self.journal = journal


@dataclass
class Journal:
    """What a journal holds: its game, the robots' tokens, its cycles (as written)."""

    game: str
    header: dict[str, Any]
    tokens: dict[int, str] = field(default_factory=dict)
    cycles: list[dict[str, Any]] = field(default_factory=list)
    good_bytes: int = 0  # the length of its whole records; a torn tail lies beyond
    torn: bool = False
    lines: list[int] = field(default_factory=list)  # each cycle's line in the file
    seats_line: int = 0  # the line of the last seats record (0: none)
    played: list[Cycle] = field(default_factory=list)  # its cycles rebuilt, once checked

    @property
    def last_step(self) -> int:
        return int(self.cycles[-1]["step"]) if self.cycles else 0


# --- records -----------------------------------------------------------------------------


def opening(game: str, start: GameState) -> dict[str, Any]:
    return {
        "type": "journal",
        "version": JOURNAL_VERSION,
        "game": game,
        "header": header_line(start),
    }


def seats_record(tokens: dict[int, str]) -> dict[str, Any]:
    return {"type": "seats", "tokens": {str(i): t for i, t in sorted(tokens.items())}}


def cycle_record(cycle: Cycle) -> dict[str, Any]:
    """The trace's step line and what else the next cycle needs (grace, refused moves)."""
    return {
        **step_line(cycle),
        "type": "cycle",
        "grace": sorted(list(link) for link in cycle.state.grace),
        "refused": sorted(cycle.refused),
    }


def encode(record: dict[str, Any]) -> bytes:
    return (dumps(record) + "\n").encode("utf-8")


# --- reading -----------------------------------------------------------------------------


def read_journal(raw: bytes, path: str = "journal") -> Journal:
    """The journal in `raw`; a torn last line is dropped, any other damage is a JournalError.

    Each record is checked for its shape here (coordinator/journal_checks.py); its values
    are checked against the game by `check_cycles`, once the game is known to be this one.
    """
    lines = raw.split(b"\n")
    whole, tail = lines[:-1], lines[-1]  # `tail` is b"" unless the last line was cut short
    records, good = [], 0
    for number, line in enumerate(whole, start=1):
        try:
            records.append(json_value(line))
        except ValueError:
            if number < len(whole) or tail:
                raise JournalError(
                    f"{path}: line {number} is damaged, not only the last one: it cannot be "
                    "resumed from; start the game again with another --journal file"
                ) from None
            return _journal(records, good, torn=True, path=path)
        good += len(line) + 1
    return _journal(records, good, torn=bool(tail), path=path)


def _journal(records: list[Any], good: int, torn: bool, path: str) -> Journal:
    if not records:
        raise JournalError(f"{path}: empty journal (no game in it); remove it to start anew")
    first = records[0]
    if not isinstance(first, dict) or first.get("type") != "journal":
        raise JournalError(f"{path} is not a chaincatch journal (a trace? give another file)")
    if first.get("version") != JOURNAL_VERSION:
        raise JournalError(
            f"{path} is a journal of version {first.get('version')!r}, this chaincatch writes "
            f"version {JOURNAL_VERSION}: finish that game with the chaincatch that began it"
        )
    with journal_errors():
        check_shape(first, f"{path}:1", 1, first=True)
        game, header = check_opening(first, f"{path}:1", 1)
        journal = Journal(game, header, good_bytes=good, torn=torn)
        for number, record in enumerate(records[1:], start=2):
            where = f"{path}:{number}"
            if check_shape(record, where, number, first=False) == "seats":
                journal.tokens = check_tokens(record, where, number)
                journal.seats_line = number
            else:
                _check_next(journal, check_step(record, where, number), where, number)
                journal.cycles.append(record)
                journal.lines.append(number)
    return journal


@contextmanager
def journal_errors() -> Iterator[None]:
    """A record's ConfigError (coordinator/journal_checks.py) as a JournalError."""
    try:
        yield
    except JournalError:
        raise
    except ConfigError as exc:
        raise JournalError(str(exc)) from None


def _check_next(journal: Journal, step: int, where: str, line: int) -> None:
    if step != journal.last_step + 1:
        raise damaged(where, f"cycle {step} follows cycle {journal.last_step}", line)


def check_cycles(journal: Journal, start: GameState, path: str) -> None:
    """Every record's values and the state it holds, against the game (JournalError), each
    rebuilt as the rules made it once checked (`journal.played`): the one walk a resume
    makes through its journal's cycles."""
    params = start.params
    with journal_errors():
        if journal.seats_line:
            check_ids(
                journal.tokens, params.agents, f"{path}:{journal.seats_line}", journal.seats_line
            )
        played = []
        for record, line in zip(journal.cycles, journal.lines, strict=True):
            check_cycle(record, params, f"{path}:{line}", line)
            played.append(cycle_from(record, params, start.names))
    journal.played = played


def check_unfinished(journal: Journal, params: Params, path: str) -> None:
    """JournalError for the journal of a finished game: it is never taken for a crash."""
    if not journal.cycles:
        return
    last = journal.played[-1] if journal.played else cycle_from(journal.cycles[-1], params, ())
    if last.state.over:
        raise FinishedJournal(
            f"{path} is the journal of game {journal.game!r}, finished at cycle "
            f"{last.state.step}: a finished game is not resumed; give a new --journal file "
            "(and a new --game id) to play the next game",
            journal,
        )


def check_same_game(journal: Journal, game: str, start: GameState, path: str) -> None:
    """JournalError naming the first difference between the journal's game and this one."""
    if journal.game != game:
        raise JournalError(
            f"{path} is the journal of game {journal.game!r}, not {game!r}: give --game "
            f"{journal.game} to resume it, or another --journal file for a new game"
        )
    difference = first_difference(journal.header, header_line(start))
    if difference is not None:
        where, theirs, ours = difference
        raise JournalError(
            f"{path} was written for another game: its {where} is {theirs}, this command "
            f"line gives {ours}; give the options of that game to resume it, or another "
            "--journal file for a new game"
        )


def first_difference(a: Any, b: Any, where: str = "") -> tuple[str, Any, Any] | None:
    """The first place (e.g. "params.seed", "agents[2].name") where `a` and `b` differ.

    The options a user gives come first, then what follows from them (e.g. the start cells).
    """
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=lambda k: _order(k, a.get(k))):
            found = first_difference(a.get(key), b.get(key), f"{where}.{key}" if where else key)
            if found is not None:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            found = first_difference(x, y, f"{where}[{i}]")
            if found is not None:
                return found
        return None
    if isinstance(a, list) and isinstance(b, list):
        return (f"{where} count", len(a), len(b))
    return None if a == b else (where, a, b)


GIVEN_FIRST = ("params", "agents", "seed", "width", "height", "escapee", "chain", "catch_by")


def _order(key: Any, value: Any) -> tuple[bool, int, str]:
    """Options a user gives before the values derived from them; start cells last."""
    rank = GIVEN_FIRST.index(key) if key in GIVEN_FIRST else len(GIVEN_FIRST)
    return isinstance(value, list), rank, str(key)


# --- rebuilding --------------------------------------------------------------------------


def cycles_of(journal: Journal, params: Params, names: tuple[str, ...]) -> Iterator[Cycle]:
    """The journal's cycles, as the rules made them (rebuilt again: a journal read by
    `JournalFile.open` has them in `played`)."""
    for record in journal.cycles:
        yield cycle_from(record, params, names)


def cycle_from(record: dict[str, Any], params: Params, names: tuple[str, ...]) -> Cycle:
    wire = {**record, "roles": [ROLE_CODES[r] for r in record["roles"]]}
    state = GameState.from_wire(params, wire, names)
    return Cycle(
        state,
        tuple(Catch(**c) for c in record["catches"]),
        tuple(RejectedCatch(**r) for r in record["rejected"]),
        tuple(int(i) for i in record["missed"]),
        tuple(int(i) for i in record.get("refused", ())),
    )


# --- the file ----------------------------------------------------------------------------


class JournalFile(Closing):
    """A journal on disk, open for appending; every record is fsynced before `append` returns.

    `JournalFile.open(path, game, start)` starts a new journal, or reads the one at `path`
    (checked to be this game's, unfinished, every record valid, a torn tail cut off) to
    resume from it: `journal`. The file is locked (flock) while it is open: one coordinator
    a journal. The kernel drops the lock when the process ends, however it ends (kill -9
    too); the lock's holder is named in `FILE.owner` beside it, for the one refused.
    """

    def __init__(self, path: Path, journal: Journal, file: IO[bytes]) -> None:
        self.path, self.journal, self._file = path, journal, file
        self._tokens = dict(journal.tokens)

    @classmethod
    def open(cls, path: str | Path, game: str, start: GameState) -> JournalFile:
        path = Path(path)
        file = _locked(path)
        try:
            raw = file.read()
            if not raw:
                return cls._new(path, game, start, file)
            journal = read_journal(raw, str(path))
            check_same_game(journal, game, start, str(path))
            check_cycles(journal, start, str(path))
            check_unfinished(journal, start.params, str(path))
            if journal.torn:
                file.truncate(journal.good_bytes)
                _sync(file, path)
        except BaseException:
            _release(file, path)
            raise
        return cls(path, journal, file)

    @classmethod
    def _new(cls, path: Path, game: str, start: GameState, file: IO[bytes]) -> JournalFile:
        journal = Journal(game, header_line(start))
        made = cls(path, journal, file)
        made._append(opening(game, start))
        return made

    @property
    def resumed(self) -> bool:
        return bool(self.journal.cycles) or bool(self.journal.tokens)

    def seats(self, tokens: dict[int, str]) -> None:
        """Record the robots' tokens, if they changed since the last record."""
        if tokens != self._tokens:
            self._tokens = dict(tokens)
            self._append(seats_record(tokens))

    def cycle(self, cycle: Cycle) -> None:
        self._append(cycle_record(cycle))

    def _append(self, record: dict[str, Any]) -> None:
        """One whole record, fsynced; a record the disk could not take is cut off again, so
        that the journal ends on the last whole one and the game resumes from it."""
        end = self._file.seek(0, os.SEEK_END)
        try:
            self._file.write(encode(record))
            _sync(self._file, self.path)
        except (OSError, JournalError) as exc:
            with suppress(OSError):
                self._file.truncate(end)
            if isinstance(exc, JournalError):
                raise
            raise not_written(self.path, exc) from None

    def close(self) -> None:
        _release(self._file, self.path)


def owner_file(path: Path) -> Path:
    return path.with_name(path.name + ".owner")


def _locked(path: Path) -> IO[bytes]:
    """The journal's file, open for reading and appending (made if missing, never cut), and
    locked for this process; JournalError naming the holder when another has it."""
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise JournalError(
            f"cannot write journal {path}: {exc.strerror}; give a --journal in a folder that "
            "exists and is writable"
        ) from None
    file = os.fdopen(fd, "r+b", buffering=0)  # unbuffered: nothing left to flush on close
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        file.close()
        raise JournalError(
            f"{path} is in use by {holder(path)}: one coordinator a journal; stop that one, "
            "or give this one another --journal file"
        ) from None
    with suppress(OSError):  # a folder we cannot write in: the lock holds all the same
        owner_file(path).write_text(f"{os.getpid()} {socket.gethostname()}\n")
    return file


def holder(path: Path) -> str:
    """The lock holder as `FILE.owner` names it: "the coordinator of pid N on host H"."""
    try:
        pid, host = owner_file(path).read_text().split()
    except (OSError, ValueError):
        return "another coordinator (its pid and host are not known)"
    return f"the coordinator of pid {pid} on host {host}"


def _release(file: IO[bytes], path: Path) -> None:
    """Close the journal; its lock goes with it, and the owner file if it still names us."""
    with suppress(OSError, ValueError):
        if owner_file(path).read_text().split()[0] == str(os.getpid()):
            owner_file(path).unlink()
    file.close()


def _sync(file: IO[bytes], path: Path) -> None:
    try:
        file.flush()
        os.fsync(file.fileno())
    except OSError as exc:
        raise not_written(path, exc) from None


def not_written(path: Path, exc: OSError) -> JournalError:
    """A full disk (or any failed write): the journal still ends on its last whole record."""
    return JournalError(
        f"cannot write journal {path}: {exc.strerror or exc}; the game so far is in it: "
        "make room, then run the same command line again to resume the game"
    )
