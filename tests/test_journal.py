"""The coordinator's journal: append, read back, rebuild, drop a torn tail, refuse another game."""

from __future__ import annotations

from pathlib import Path

import pytest
from gamecases import same_state

from chaincatch.coordinator.engine import Record, cycles, result_object, simulate, start_game
from chaincatch.coordinator.journal import (
    JournalError,
    JournalFile,
    cycles_of,
    first_difference,
    read_journal,
)
from chaincatch.coordinator.rules import Cycle
from chaincatch.protocol.params import make_params

PARAMS = make_params(agents=6, width=20, height=20, max_steps=40, seed=7, catch_by="any")


def played(n: int) -> list[Cycle]:
    out = []
    for cycle in cycles(start_game(PARAMS)):
        out.append(cycle)
        if len(out) == n:
            break
    return out


def write(path: Path, n: int, tokens: dict[int, str] | None = None) -> None:
    with JournalFile.open(path, "lab", start_game(PARAMS)) as journal:
        if tokens:
            journal.seats(tokens)
        for cycle in played(n):
            journal.cycle(cycle)


def test_cycles_read_back_are_the_cycles_written(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 12, {0: "aa", 1: "bb"})
    with JournalFile.open(path, "lab", start_game(PARAMS)) as again:
        journal = again.journal
    assert journal.game == "lab" and journal.last_step == 12 and not journal.torn
    assert journal.tokens == {0: "aa", 1: "bb"}
    start = start_game(PARAMS)
    rebuilt = list(cycles_of(journal, PARAMS, start.names))
    for mine, theirs in zip(rebuilt, played(12), strict=True):
        assert same_state(mine.state, theirs.state)
        assert (mine.catches, mine.rejected, mine.missed) == (
            theirs.catches,
            theirs.rejected,
            theirs.missed,
        )


def test_a_game_resumed_from_its_journal_is_the_unbroken_game(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 17)
    with JournalFile.open(path, "lab", start_game(PARAMS)) as journal:
        record, state = Record(), start_game(PARAMS)
        for cycle in cycles_of(journal.journal, PARAMS, state.names):
            record.add(cycle)
            state = cycle.state
        for cycle in cycles(state):  # on from the last journaled cycle
            journal.cycle(cycle)
            record.add(cycle)
            state = cycle.state
    assert result_object(state, record) == simulate(PARAMS)
    assert read_journal(path.read_bytes()).last_step == state.step


def test_a_torn_last_record_is_dropped_and_the_file_cut_back(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 9)
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"type":"cycle","step":10,"posi')  # killed mid-write
    with JournalFile.open(path, "lab", start_game(PARAMS)) as journal:
        assert journal.journal.torn and journal.journal.last_step == 9
        journal.cycle(played(10)[-1])
    assert read_journal(path.read_bytes()).last_step == 10
    assert path.read_bytes().startswith(whole)


def test_damage_before_the_last_line_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 5)
    lines = path.read_bytes().split(b"\n")
    lines[2] = lines[2][:20]
    path.write_bytes(b"\n".join(lines))
    with pytest.raises(JournalError, match="line 3 is damaged"):
        JournalFile.open(path, "lab", start_game(PARAMS))


def test_a_journal_of_another_game_id_is_refused_by_name(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 3)
    with pytest.raises(JournalError, match="journal of game 'lab', not 'hall': give --game lab"):
        JournalFile.open(path, "hall", start_game(PARAMS))


@pytest.mark.parametrize(
    ("change", "named"),
    [
        ({"seed": 8}, "seed is 7, this command line gives 8"),
        ({"agents": 7}, "its params.agents is 6, this command line gives 7"),
        ({"escapee": "naive"}, "its params.escapee is k-circle, this command line gives naive"),
    ],
)
def test_a_journal_of_other_options_is_refused_naming_the_difference(
    tmp_path: Path, change: dict[str, object], named: str
) -> None:
    path = tmp_path / "game.journal"
    write(path, 3)
    given = {
        "agents": 6,
        "width": 20,
        "height": 20,
        "max_steps": 40,
        "seed": 7,
        "catch_by": "any",
        **change,
    }
    with pytest.raises(JournalError, match=named):
        JournalFile.open(path, "lab", start_game(make_params(**given)))  # type: ignore[arg-type]


def test_a_trace_or_an_empty_file_is_not_a_journal(tmp_path: Path) -> None:
    path = tmp_path / "game.jsonl"
    path.write_text('{"type":"header","version":1}\n')
    with pytest.raises(JournalError, match="not a chaincatch journal"):
        JournalFile.open(path, "lab", start_game(PARAMS))
    with pytest.raises(JournalError, match="empty journal"):
        read_journal(b"\n")


def test_the_first_difference_names_the_path() -> None:
    a = {"params": {"seed": 1}, "agents": [{"name": "x"}, {"name": "y"}]}
    b = {"params": {"seed": 1}, "agents": [{"name": "x"}, {"name": "z"}]}
    assert first_difference(a, b) == ("agents[1].name", "y", "z")
    assert first_difference(a, a) is None


def test_seats_are_written_only_when_they_change(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    with JournalFile.open(path, "lab", start_game(PARAMS)) as journal:
        journal.seats({0: "aa"})
        journal.seats({0: "aa"})
        journal.seats({0: "cc"})
    assert path.read_bytes().count(b'"type":"seats"') == 2
    assert read_journal(path.read_bytes()).tokens == {0: "cc"}


def test_a_resume_checks_and_rebuilds_each_journaled_cycle_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from chaincatch.coordinator import journal as journal_module
    from chaincatch.coordinator.resume import resume

    path = tmp_path / "game.journal"
    write(path, 9, {0: "aa"})
    walked: list[str] = []

    def counted(name: str) -> None:
        real = getattr(journal_module, name)

        def call(record: dict[str, object], *args: object) -> object:
            walked.append(f"{name} {record['step']}")
            return real(record, *args)

        monkeypatch.setattr(journal_module, name, call)

    counted("check_cycle")
    counted("cycle_from")
    start = start_game(PARAMS)
    with JournalFile.open(path, "lab", start) as journal:
        resumed, done = resume(journal, start)
    assert sorted(walked) == sorted(f"{name} {k}" for name in ("check_cycle", "cycle_from")
                                    for k in range(1, 10))  # fmt: skip
    assert resumed is not None and resumed.cycles == tuple(done) and len(done) == 9
    for mine, theirs in zip(done, played(9), strict=True):
        assert same_state(mine.state, theirs.state)
