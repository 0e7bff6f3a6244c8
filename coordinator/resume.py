"""Taking a game up again from its journal: the state to go on from, its outputs continued.

`resume(journal, start)` rebuilds the journal's cycles with the rules' own values (the
coordinator/journal.py records) into what `run_coordinator` goes on from.

A resume continues the game's `--trace` and `--mcap` files only when they are that game's
(`owned_outputs`): a trace whose header is the journal's, an MCAP file whose
"chaincatch.game" metadata names the journal's game and header. Any other existing file
needs `--force`, as for a new game.

`continue_trace` cuts a trace back, in place, to its header and the steps the journal holds
(a killed coordinator may have written fewer; never more, since a cycle is journaled before
its trace line), and adds the steps it lacks from the journal: no step twice, none missing.
It writes no file beside the trace, so a trace in a read-only folder is continued too.

An MCAP file cannot be appended to, so a resume writes it anew (`McapReplay`): the
metadata, the coordinator's header, every journaled cycle at the time the old file had
logged it (the cycles it had lost, at the time of the resume), then the live game.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from chaincatch.checks import json_value, new_file
from chaincatch.coordinator.engine import Record, result_object
from chaincatch.coordinator.journal import Journal, JournalFile, cycles_of
from chaincatch.coordinator.node import Resumed
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import dumps, header_line, step_line
from chaincatch.errors import ConfigError
from chaincatch.protocol.state import GameState

GAME_METADATA = "chaincatch.game"  # the MCAP metadata record that says whose file it is


def resume(journal: JournalFile, start: GameState) -> tuple[Resumed | None, list[Cycle]]:
    """The game to go on from (None for a new journal) and the cycles it already played."""
    if not journal.resumed:
        return None, []
    done, record, state = replayed(journal.journal, start)
    return Resumed(state, record, dict(journal.journal.tokens), tuple(done)), done


def replayed(journal: Journal, start: GameState) -> tuple[list[Cycle], Record, GameState]:
    """The journal's cycles from `start`: each one, the record they make, the last state
    (the cycles `JournalFile.open` rebuilt as it checked them, not rebuilt again)."""
    whole = len(journal.played) == len(journal.cycles)
    done = list(journal.played) if whole else list(cycles_of(journal, start.params, start.names))
    record, state = Record(), start
    for cycle in done:
        record.add(cycle)
        state = cycle.state
    return done, record, state


def finish_trace(path: str | Path, start: GameState, journal: Journal) -> bool:
    """The trace at `path` of the game `journal` holds to its end, but without its result
    (its coordinator was killed between the last cycle's journal record and the result):
    its steps made the journal's and the result written, as the coordinator would have.
    Whether it was such a trace (a missing one, another game's, or a whole one: untouched)."""
    path = Path(path)
    if not path.is_file() or not trace_is_of(path, start) or has_result(path):
        return False
    done, record, state = replayed(journal, start)
    continue_trace(path, start, done)
    try:
        with path.open("a", encoding="utf-8") as file:
            file.write(dumps({"type": "result", **result_object(state, record)}) + "\n")
    except OSError as exc:
        raise ConfigError(f"cannot write the result into {path}: {exc.strerror or exc}") from None
    return True


def has_result(path: Path) -> bool:
    """The trace's last whole line is its result."""
    lines = path.read_text(encoding="utf-8", errors="replace").split("\n")[:-1]
    last = _parsed(lines[-1]) if lines else None
    return last is not None and last.get("type") == "result"


# --- whose files ----------------------------------------------------------------------------


def game_metadata(game: str, start: GameState) -> dict[str, str]:
    """What an MCAP file of this game carries to be known as its own on a resume."""
    return {"game": game, "header": dumps(header_line(start))}


def owned_outputs(args: argparse.Namespace, game: str, start: GameState) -> None:
    """ConfigError for an existing --trace or --mcap that is not this game's (no --force)."""
    if args.force:
        return
    if args.trace and not trace_is_of(Path(args.trace), start):
        refuse_other(args.trace, "--trace", game)
    if args.mcap and not mcap_is_of(Path(args.mcap), game_metadata(game, start)):
        refuse_other(args.mcap, "--mcap", game)


def refuse_other(path: str, option: str, game: str) -> None:
    if Path(path).is_file():
        raise ConfigError(
            f"{option} {path}: the file exists and is not of the journal's game {game!r}; "
            "give --force to replace it, or another name"
        )
    new_file(path, option)  # a folder, or no folder: its own words


def trace_is_of(path: Path, start: GameState) -> bool:
    """Missing, empty, or a trace whose header is this game's."""
    try:
        with path.open("rb") as file:
            first = file.readline()
    except FileNotFoundError:
        return True
    except OSError:
        return False
    return not first or _parsed(first) == json.loads(dumps(header_line(start)))


def mcap_is_of(path: Path, metadata: dict[str, str]) -> bool:
    """Missing, empty, or an MCAP file whose game metadata is `metadata`."""
    if not path.exists() or (path.is_file() and path.stat().st_size == 0):
        return True
    return read_mcap(path).metadata == metadata


# --- the trace ------------------------------------------------------------------------------


def continue_trace(path: str | Path, start: GameState, done: list[Cycle]) -> None:
    """Make the trace at `path` its header and one step line per cycle of `done`, in place."""
    path = Path(path)
    try:
        with path.open("r+b" if path.exists() else "wb") as file:
            kept = kept_lines(file.read().decode("utf-8", "replace"), len(done))
            lines = [] if kept else [dumps(header_line(start))]
            lines += [dumps(step_line(c)) for c in done[max(len(kept) - 1, 0) :]]
            end = sum(len(line.encode("utf-8")) + 1 for line in kept)
            file.truncate(end)
            file.seek(end)
            file.write("".join(line + "\n" for line in lines).encode("utf-8"))
    except OSError as exc:
        raise ConfigError(
            f"cannot continue the trace {path}: {exc.strerror or exc}; make it writable (or "
            "give a --trace in a writable folder) and run the same command line again"
        ) from None


def kept_lines(text: str, steps: int) -> list[str]:
    """The trace's header and its first step lines, up to `steps`, as written (the rest goes:
    a torn line, the steps after the journal's last, a result)."""
    kept: list[str] = []
    for line in text.split("\n")[:-1]:  # the last piece has no newline: torn or empty
        record = _parsed(line)
        if record is None:
            break
        if not kept:
            if record.get("type") != "header":
                return []
            kept.append(line)
        elif record.get("type") == "step" and record.get("step") == len(kept) <= steps:
            kept.append(line)
        else:
            break
    return kept


def _parsed(line: str | bytes) -> dict[str, Any] | None:
    try:
        record = json_value(line)
    except ValueError:
        return None
    return record if isinstance(record, dict) else None


# --- the MCAP file --------------------------------------------------------------------------


@dataclass
class OldMcap:
    """What a (maybe unfinished) MCAP file says: its game metadata, each step's log time."""

    metadata: dict[str, str] | None = None
    times: dict[int, int] = field(default_factory=dict)


def read_mcap(path: Path) -> OldMcap:
    """Every record up to the file's end, or up to where a kill cut it short."""
    from mcap.records import Channel, Message, Metadata
    from mcap.stream_reader import StreamReader

    old, state_channels = OldMcap(), set()
    try:
        with path.open("rb") as file:
            for record in _records(StreamReader(file, skip_magic=False).records):
                if isinstance(record, Metadata) and record.name == GAME_METADATA:
                    old.metadata = dict(record.metadata)
                elif isinstance(record, Channel) and record.topic == "/state":
                    state_channels.add(record.id)
                elif isinstance(record, Message) and record.channel_id in state_channels:
                    step = _parsed(record.data)
                    if step is not None and type(step.get("step")) is int:
                        old.times.setdefault(step["step"], record.log_time)
    except OSError:
        pass
    return old


def _records(records: Iterator[Any]) -> Iterator[Any]:
    """The records a reader gives until it meets the cut end (or damage) of the file."""
    while True:
        try:
            yield next(records)
        except StopIteration:
            return
        except Exception:  # mcap raises its own errors (EndOfFile, invalid magic, ...)
            return


@dataclass
class McapReplay:
    """A resumed game's MCAP file, written anew: the journaled cycles first, with their old
    times, after the coordinator's header."""

    metadata: dict[str, str]
    frames: list[dict[str, Any]] = field(default_factory=list)
    times: dict[int, int] = field(default_factory=dict)

    def time_of(self, step: int) -> int:
        return self.times.get(step, time.time_ns())


def mcap_replay(
    path: str | None, game: str, start: GameState, done: list[Cycle]
) -> McapReplay | None:
    """What a resume writes into --mcap before the live game (None without --mcap)."""
    if path is None:
        return None
    old = read_mcap(Path(path)) if done and Path(path).is_file() else OldMcap()
    frames = [{**step_line(c), "game": game} for c in done]
    return McapReplay(game_metadata(game, start), frames, old.times)
