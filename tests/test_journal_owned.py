"""The journal is checked and owned: every record validated, the state the game's, one
coordinator a journal, a finished game never resumed, a full disk one line, and a resume's
--trace and --mcap continued only when they are the journal's game's.

The unit tests damage journals by hand and with Hypothesis; the process tests run
`chaincatch coordinator` as a user would, with its agents where a game must be played.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from process_cases import expected_trace, run_cli, wait_for

from chaincatch.coordinator.engine import cycles, start_game
from chaincatch.coordinator.journal import JournalError, JournalFile
from chaincatch.coordinator.journal_checks import broken_invariant
from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol.params import make_params

PARAMS = make_params(agents=6, width=20, height=20, max_steps=40, seed=7, catch_by="any")


def write(path: Path, n: int, params: Any = PARAMS) -> None:
    with JournalFile.open(path, "lab", start_game(params)) as journal:
        journal.seats({0: "aa", 1: "bb"})
        for i, cycle in enumerate(cycles(start_game(params)), start=1):
            journal.cycle(cycle)
            if i == n:
                break


def records(path: Path) -> list[Any]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def rewrite(path: Path, lines: list[Any]) -> None:
    path.write_text("".join(json.dumps(r, separators=(",", ":")) + "\n" for r in lines))


def damage(path: Path, line: int, change: Any) -> None:
    lines = records(path)
    lines[line - 1] = change(lines[line - 1])
    rewrite(path, lines)


def opened(path: Path) -> None:
    with JournalFile.open(path, "lab", start_game(PARAMS)):
        pass


def without(record: dict[str, Any], key: str) -> dict[str, Any]:
    return {k: v for k, v in record.items() if k != key}


def flipped(record: dict[str, Any]) -> dict[str, Any]:
    record = without(record, "positions")
    record["positoins"] = []
    return record


def role(record: dict[str, Any], name: str) -> dict[str, Any]:
    return {**record, "roles": [name, *record["roles"][1:]]}


# --- every record validated ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "change", "named"),
    [
        (4, lambda r: [r], r":4: a record is a map, this line holds \[\{"),
        (4, flipped, r":4: the cycle record lacks positions"),
        (4, lambda r: {**r, "pos": 1}, r":4: the cycle record has unknown key 'pos'"),
        (4, lambda r: role(r, "runner"), r":4: roles\[0\] = 'runner': give one of 'catcher'"),
        (4, lambda r: without(r, "positions"), r":4: the cycle record lacks positions"),
        (1, lambda r: without(r, "game"), r":1: the journal record lacks game"),
        (4, lambda r: {**r, "step": 2.0}, r":4: step = 2.0: give an integer >= 1"),
        (4, lambda r: {**r, "type": "cycel"}, r":4: record type 'cycel' is not one of"),
        (2, lambda r: {**r, "tokens": {"x": "aa"}}, r":2: tokens key 'x': give a robot id"),
        (5, lambda r: {**r, "positions": r["positions"][:2]}, r":5: positions holds 2 cells"),
        (5, lambda r: {**r, "leader": 99}, r":5: leader = 99: give an integer from -1 to 5"),
        (5, lambda r: {**r, "catches": [{"by": 0}]}, r":5: catches\[0\] = .*give a map of"),
    ],
    ids=["list", "flipped-key", "unknown-key", "unknown-role", "no-positions", "no-game",
         "float-step", "unknown-type", "bad-token-id", "cell-count", "leader", "catch"],
)  # fmt: skip
def test_a_damaged_record_is_refused_naming_its_line(
    tmp_path: Path, line: int, change: Any, named: str
) -> None:
    path = tmp_path / "game.journal"
    write(path, 5)
    damage(path, line, change)
    with pytest.raises(JournalError, match=named) as refused:
        opened(path)
    assert str(refused.value).startswith(f"{path}:{line}: ")
    assert "\n" not in str(refused.value) and "--journal" in str(refused.value)


def two_on_one_cell(record: dict[str, Any]) -> dict[str, Any]:
    positions = [list(p) for p in record["positions"]]
    positions[1] = positions[0]
    return {**record, "positions": positions}


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (two_on_one_cell, r"robots 0 and 1 are both at \(\d+, \d+\): one robot a cell"),
        (lambda r: {**r, "positions": [[0, 3], *r["positions"][1:]]}, "robot 0 at .0, 3. is in a wall"),
        (lambda r: {**r, "chain": [1, 1], "roles": ["chain"] * 2 + r["roles"][2:]}, r"the chain \[1, 1\] holds a robot twice"),
        (lambda r: {**r, "chain": [0, 1]}, r"the chain is \[0, 1\], but robots \[\] have"),
        (lambda r: role(r, "escapee"), "0 catchers before the first catch"),
    ],
    ids=["one-cell", "wall", "repeated-id", "roles-off-chain", "no-catcher"],
)  # fmt: skip
def test_a_state_the_game_cannot_reach_is_refused(tmp_path: Path, change: Any, named: str) -> None:
    path = tmp_path / "game.journal"
    write(path, 3)  # no catch yet at cycle 3 of this game
    assert records(path)[4]["chain"] == []
    damage(path, 5, change)
    with pytest.raises(JournalError, match=f"{path}:5: cycle 3: {named}"):
        opened(path)


def test_every_state_of_a_played_game_keeps_the_invariants() -> None:
    """The checks refuse nothing the rules make: catches, chains, the end."""
    for seed in range(6):
        params = make_params(agents=8, width=16, height=16, max_steps=200, seed=seed)
        for cycle in cycles(start_game(params)):
            s = cycle.state
            record = {
                "positions": s.positions.tolist(),
                "roles": [("catcher", "escapee", "chain")[r] for r in s.roles.tolist()],
                "chain": list(s.chain),
            }
            assert broken_invariant(record, params) == "", (seed, s.step)


JSON = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 40) | st.floats() | st.text(max_size=4),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3),
    max_leaves=8,
)  # fmt: skip


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_a_damaged_journal_resumes_a_legal_game_or_is_refused_in_one_line(
    tmp_path_factory: pytest.TempPathFactory, data: st.DataObject
) -> None:
    path = tmp_path_factory.mktemp("j") / "game.journal"
    write(path, 4)
    lines = records(path)
    line = data.draw(st.integers(1, len(lines)), label="line")
    record = lines[line - 1]
    key = data.draw(st.sampled_from(sorted(record)), label="key")
    how = data.draw(st.sampled_from(["value", "drop", "rename", "whole"]), label="how")
    if how == "value":
        record[key] = data.draw(JSON, label="value")
    elif how == "drop":
        del record[key]
    elif how == "rename":
        record[key + "x"] = record.pop(key)
    else:
        lines[line - 1] = data.draw(JSON, label="record")
    rewrite(path, lines)
    try:
        with JournalFile.open(path, "lab", start_game(PARAMS)) as journal:
            for cycle in journal.journal.cycles:
                assert broken_invariant(cycle, PARAMS) == ""
    except JournalError as refused:
        assert "\n" not in str(refused) and str(refused).startswith(str(path))


# --- a finished game is never resumed -------------------------------------------------------


def test_the_journal_of_a_finished_game_is_not_resumed(tmp_path: Path) -> None:
    path = tmp_path / "game.journal"
    write(path, 10_000)  # to the end
    with pytest.raises(
        JournalError,
        match=r"finished at cycle \d+: a finished game is not resumed; give a new --journal",
    ):
        opened(path)  # fmt: skip
    write(tmp_path / "later.journal", 5)  # an unfinished one still is
    with JournalFile.open(tmp_path / "later.journal", "lab", start_game(PARAMS)) as journal:
        assert journal.resumed and journal.journal.last_step == 5


# --- one coordinator a journal --------------------------------------------------------------


def coordinator(journal: Path, *more: str) -> list[str]:
    """The arguments of `chaincatch coordinator` on `journal`."""
    return [
        "coordinator", "--game", f"owned-{os.getpid()}-{journal.parent.name}",
        "--agents", "3", "--seed", "5", "--width", "20", "--height", "20", "--max-steps", "60",
        "--listen", f"tcp/127.0.0.1:{free_port()}", "--journal", str(journal),
        "--join-timeout", "30", *more,
    ]  # fmt: skip


@pytest.mark.process
def test_a_second_coordinator_on_one_journal_is_refused_naming_the_first(tmp_path: Path) -> None:
    journal = tmp_path / "game.journal"
    log = (tmp_path / "first.log").open("wb")
    first = subprocess.Popen(
        chaincatch_argv(*coordinator(journal)), stdin=subprocess.DEVNULL, stderr=log
    )
    try:
        wait_for(lambda: b"waiting for 3 robots" in (tmp_path / "first.log").read_bytes(),
                 "the first coordinator to start", 30, while_running=first)  # fmt: skip
        second = run_cli(*coordinator(journal), timeout=60)
        assert second.returncode == 2, second.stderr
        assert second.stderr.count("\n") == 1 and "Traceback" not in second.stderr
        assert (
            f"is in use by the coordinator of pid {first.pid} on host {socket.gethostname()}"
            in second.stderr
        )
        first.kill()  # kill -9: the kernel drops the lock
        first.wait(10)
        third = subprocess.Popen(
            chaincatch_argv(*coordinator(journal)), stdin=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        try:
            line = third.stderr.readline() if third.stderr else b""
            assert b"waiting for 3 robots" in line, line
        finally:
            third.kill()
            third.communicate(timeout=10)
    finally:
        if first.poll() is None:
            first.kill()
            first.wait(10)
        log.close()


@pytest.mark.process
def test_a_damaged_journal_is_one_line_and_exit_2_from_the_command_line(tmp_path: Path) -> None:
    journal = tmp_path / "game.journal"
    journal.write_text('{"type":"journal","version":1,"header":{}}\n[1, 2]\n')
    ran = run_cli(*coordinator(journal), timeout=60)
    assert ran.returncode == 2
    assert ran.stderr.strip().endswith("give another --journal") and ran.stderr.count("\n") == 1
    assert f"{journal}:1: the journal record lacks game" in ran.stderr


# --- a game over whose coordinator died before its result ---------------------------------


@pytest.mark.process
# the result; the last two steps and the result; half the result (killed as it wrote it)
@pytest.mark.parametrize("lost", [1, 3, 0.5])
def test_a_game_over_whose_trace_lacks_its_result_gets_it_from_the_journal(
    tmp_path: Path, lost: float
) -> None:
    """The coordinator was killed after the last cycle's journal record, before the trace
    had that cycle's line or the result: the same command line writes them, exits 0, and
    the trace is then the game's whole trace (simulate's); once whole, it is refused again."""
    argv = coordinator(tmp_path / "game.journal", "--trace", str(tmp_path / "game.jsonl"))
    game = argv[argv.index("--game") + 1]
    params = make_params(agents=3, seed=5, width=20, height=20, max_steps=60)
    with JournalFile.open(tmp_path / "game.journal", game, start_game(params)) as journal:
        for cycle in cycles(start_game(params)):
            journal.cycle(cycle)
    same_game = ["--agents", "3", "--seed", "5", "--width", "20", "--height", "20",
                 "--max-steps", "60"]  # fmt: skip
    assert " ".join(same_game) in " ".join(argv)
    simulated = expected_trace(tmp_path, *same_game, name="whole.jsonl")
    whole = simulated.read_text().splitlines(keepends=True)
    kept = "".join(whole[: -math.ceil(lost)])
    torn = whole[-1][: int(len(whole[-1]) * (1 - lost))] if lost < 1 else ""
    (tmp_path / "game.jsonl").write_text(kept + torn)
    finished = run_cli(*argv, timeout=60)
    assert finished.returncode == 0, finished.stderr
    assert "lacked the result, written now from the journal" in finished.stderr
    assert (tmp_path / "game.jsonl").read_text() == "".join(whole)
    again = run_cli(*argv, timeout=60)
    assert again.returncode == 2 and "a finished game is not resumed" in again.stderr
    assert (tmp_path / "game.jsonl").read_text() == "".join(whole)
