"""The coordinator's journal: every finished cycle on disk, so a killed coordinator resumes.

A journal is JSON Lines, like a trace: a first line naming the game (its id and the trace
header of its start: seed, arena, every parameter, every robot's name, cell and role), then
a `seats` line whenever the robots' tokens change, and one `cycle` line per finished cycle
with everything the next cycle needs (the state after it: cells, roles, chain, leader,
target, the links under grace; its catches, rejected catches and missed moves). The rules'
seeded draws are functions of (seed, cycle), so the state is the whole seed stream.

The pure part reads and checks a journal's text (`read_journal`, `check_same_game`) and
rebuilds the cycles (`cycles_of`). `JournalFile` is the edge: it drops a torn last record
(a line the kill cut short), then appends each record and flushes and fsyncs it before
`append` returns, so a record is on disk before the coordinator publishes the next state.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from chaincatch.checks import json_value
from chaincatch.closing import Closing
from chaincatch.coordinator.rules import Catch, Cycle, RejectedCatch
from chaincatch.coordinator.trace import dumps, header_line, step_line
from chaincatch.errors import ConfigError
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import ROLE_CODES, GameState

JOURNAL_VERSION = 1


class JournalError(ConfigError):
    """A journal that cannot be resumed from as given (another game, damaged)."""


@dataclass
class Journal:
    """What a journal holds: its game, the robots' tokens, its cycles (as written)."""

    game: str
    header: dict[str, Any]
    tokens: dict[int, str] = field(default_factory=dict)
    cycles: list[dict[str, Any]] = field(default_factory=list)
    good_bytes: int = 0  # the length of its whole records; a torn tail lies beyond
    torn: bool = False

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
    """The journal in `raw`; a torn last line is dropped, any other damage is a JournalError."""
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
            f"{path} is a journal of version {first.get('version')}, this chaincatch writes "
            f"version {JOURNAL_VERSION}: finish that game with the chaincatch that began it"
        )
    journal = Journal(str(first["game"]), dict(first["header"]), good_bytes=good, torn=torn)
    for record in records[1:]:
        if record.get("type") == "seats":
            journal.tokens = {int(i): str(t) for i, t in record["tokens"].items()}
        elif record.get("type") == "cycle":
            _check_next(journal, record, path)
            journal.cycles.append(record)
    return journal


def _check_next(journal: Journal, record: dict[str, Any], path: str) -> None:
    if int(record["step"]) != journal.last_step + 1:
        raise JournalError(
            f"{path}: cycle {record['step']} follows cycle {journal.last_step}: the journal "
            "is damaged; start the game again with another --journal file"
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
    """The journal's cycles, as the rules made them."""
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
    (checked to be this game's, a torn tail cut off) to resume from it: `journal`.
    """

    def __init__(self, path: Path, journal: Journal, file: IO[bytes]) -> None:
        self.path, self.journal, self._file = path, journal, file
        self._tokens = dict(journal.tokens)

    @classmethod
    def open(cls, path: str | Path, game: str, start: GameState) -> JournalFile:
        path = Path(path)
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raw = b""
        except OSError as exc:
            raise JournalError(f"cannot read journal {path}: {exc.strerror}") from None
        if not raw:
            return cls._new(path, game, start)
        journal = read_journal(raw, str(path))
        check_same_game(journal, game, start, str(path))
        file = _open_append(path)
        if journal.torn:
            file.truncate(journal.good_bytes)
            _sync(file)
        return cls(path, journal, file)

    @classmethod
    def _new(cls, path: Path, game: str, start: GameState) -> JournalFile:
        journal = Journal(game, header_line(start))
        made = cls(path, journal, _open_append(path))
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
        self._file.seek(0, os.SEEK_END)
        self._file.write(encode(record))
        _sync(self._file)

    def close(self) -> None:
        self._file.close()


def _open_append(path: Path) -> IO[bytes]:
    try:
        return path.open("r+b" if path.exists() else "wb")
    except OSError as exc:
        raise JournalError(f"cannot write journal {path}: {exc.strerror}") from None


def _sync(file: IO[bytes]) -> None:
    file.flush()
    os.fsync(file.fileno())
