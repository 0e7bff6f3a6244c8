"""Taking a game up again from its journal: the state to go on from, and its trace continued.

`resume(journal, start)` rebuilds the journal's cycles with the rules' own values (the
coordinator/journal.py records) into what `run_coordinator` goes on from. `continue_trace`
cuts a trace back to its header and the steps the journal holds (a killed coordinator may
have written fewer; never more, since a cycle is journaled before its trace line), adds the
steps it lacks from the journal, and leaves the file open for appending: no step twice,
none missing.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from chaincatch.checks import json_value
from chaincatch.coordinator.engine import Record
from chaincatch.coordinator.journal import JournalFile, cycles_of
from chaincatch.coordinator.node import Resumed
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.trace import dumps, header_line, step_line
from chaincatch.protocol.state import GameState


def resume(journal: JournalFile, start: GameState) -> tuple[Resumed | None, list[Cycle]]:
    """The game to go on from (None for a new journal) and the cycles it already played."""
    if not journal.resumed:
        return None, []
    done = list(cycles_of(journal.journal, start.params, start.names))
    record, state = Record(), start
    for cycle in done:
        record.add(cycle)
        state = cycle.state
    return Resumed(state, record, dict(journal.journal.tokens)), done


def continue_trace(path: str | Path, start: GameState, done: list[Cycle]) -> None:
    """Rewrite the trace at `path` as the header and one step line per cycle of `done`."""
    path = Path(path)
    kept = kept_lines(path, len(done))
    header = kept[0] if kept else dumps(header_line(start))
    steps = kept[1:]
    lines = [header, *steps, *(dumps(step_line(c)) for c in done[len(steps) :])]
    partial = path.with_name(path.name + ".resuming")
    partial.write_text("".join(line + "\n" for line in lines), encoding="utf-8")
    os.replace(partial, path)


def kept_lines(path: Path, steps: int) -> list[str]:
    """The trace's header and its first step lines, up to `steps`, as written (the rest goes:
    a torn line, the steps after the journal's last, a result)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    kept: list[str] = []
    for line in text.split("\n"):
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


def _parsed(line: str) -> dict[str, Any] | None:
    try:
        record = json_value(line)
    except ValueError:
        return None
    return record if isinstance(record, dict) else None
