"""A journaled coordinator's files, with real processes: a full disk, a kill with --mcap,
files that are not the game's, a read-only trace.

`chaincatch coordinator` listens on a free loopback port; three `chaincatch agent`
processes join it where a game must be played. A full disk is a
small tmpfs the test mounts for the file (grown again to make room); a read-only trace is
a read-only bind mount (both root only; skipped otherwise).
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from mcap_cases import on, read_mcap
from process_cases import expected_trace, one_error_line, run_cli, trace_steps, wait_for

from chaincatch.coordinator.engine import cycles, start_game
from chaincatch.coordinator.journal import JournalFile, read_journal
from chaincatch.coordinator.trace import dumps, header_line
from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol.params import make_params

pytestmark = pytest.mark.integration

GAME = ["--agents", "3", "--seed", "5", "--width", "20", "--height", "20", "--max-steps", "80",
        "--chain", "random"]  # fmt: skip
JOURNAL = Path("game.journal")  # the default: beside the test's other files
PARAMS = make_params(agents=3, seed=5, width=20, height=20, max_steps=80, chain="random")


def coordinator(tmp_path: Path, *outputs: str, journal: Path | None = JOURNAL) -> list[str]:
    """The coordinator's arguments (`chaincatch coordinator ...`); its journal
    `tmp_path/game.journal` unless given."""
    path = tmp_path / "game.journal" if journal is JOURNAL else journal
    return [
        "coordinator", "--game", f"jp-{os.getpid()}-{tmp_path.name}", *GAME,
        "--listen", f"tcp/127.0.0.1:{free_port()}", "--join-timeout", "30",
        *(["--journal", str(path)] if path else []), *outputs,
    ]  # fmt: skip


def endpoint_of(argv: list[str]) -> str:
    return argv[argv.index("--listen") + 1]


def game_of(argv: list[str]) -> str:
    return argv[argv.index("--game") + 1]


@contextmanager
def agents(argv: list[str], tmp_path: Path) -> Iterator[list[subprocess.Popen[bytes]]]:
    procs = []
    for i in range(3):
        with (tmp_path / f"robot-{i}.log").open("ab") as log:
            procs.append(subprocess.Popen(
                chaincatch_argv("agent", "--robot", f"robot-{i}", "--game", game_of(argv),
                                "--connect", endpoint_of(argv), "--coordinator-grace", "60"),
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=log,
            ))  # fmt: skip
    try:
        yield procs
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
            proc.wait(10)


def run(args: list[str]) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, timeout=120, stdin=subprocess.DEVNULL)


@contextmanager
def small_disk(folder: Path, size: str) -> Iterator[Path]:
    """`folder`, a tmpfs of `size` of its own: a disk that fills up (root only)."""
    folder.mkdir()
    mount = ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)]
    if os.geteuid() != 0 or subprocess.run(mount, capture_output=True).returncode:
        pytest.skip("a small disk of its own (a tmpfs mount) needs root")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=True)


def make_room(disk: Path) -> None:
    subprocess.run(["mount", "-o", "remount,size=4m", str(disk)], check=True)


def test_a_full_disk_is_one_line_and_the_same_command_resumes_the_game(tmp_path: Path) -> None:
    # first: the compiled rules are cached before the disk fills
    expected = expected_trace(tmp_path, *GAME).read_text()
    trace = tmp_path / "game.jsonl"
    with small_disk(tmp_path / "disk", "16k") as disk:
        journal = disk / "game.journal"
        argv = coordinator(tmp_path, "--trace", str(trace), journal=journal)
        with agents(argv, tmp_path) as robots:
            full = run(argv)  # the journal fills the disk a few dozen cycles in
            line = one_error_line(full.stderr, among="error:")
            assert full.returncode == 2
            assert (
                f"cannot write journal {journal}: No space left on device; the game so far "
                "is in it: make room, then run the same command line again" in line
            )
            stopped_at = read_journal(journal.read_bytes()).last_step  # whole records only
            assert 5 < stopped_at < 80
            make_room(disk)
            again = run(argv)
            assert again.returncode == 0, again.stderr
            assert f"resumed from its journal at cycle {stopped_at}," in again.stderr
            assert [r.wait(60) for r in robots] == [0, 0, 0]
    assert trace.read_text() == expected


def test_a_full_disk_while_writing_the_trace_is_one_line(tmp_path: Path) -> None:
    with small_disk(tmp_path / "disk", "8k") as disk:
        trace = disk / "game.jsonl"
        argv = coordinator(tmp_path, "--trace", str(trace), journal=None)
        with agents(argv, tmp_path):
            full = run(argv)
    assert full.returncode == 2
    one_error_line(
        full.stderr, f"cannot write the trace {trace}: No space left on device", among="error:"
    )


def test_the_same_command_line_with_mcap_resumes_after_a_kill(tmp_path: Path) -> None:
    pytest.importorskip("foxglove")
    trace, mcap = tmp_path / "game.jsonl", tmp_path / "game.mcap"
    argv = coordinator(tmp_path, "--trace", str(trace), "--mcap", str(mcap), "--rate", "40")
    with agents(argv, tmp_path) as robots:
        first = subprocess.Popen(
            chaincatch_argv(*argv), stdin=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        wait_for(lambda: trace_steps(trace) >= 15, "the game to get going", 60, while_running=first)
        first.kill()
        first.wait(10)
        again = run(argv)
        assert again.returncode == 0, again.stderr
        assert [r.wait(60) for r in robots] == [0, 0, 0]
    assert trace.read_text() == expected_trace(tmp_path, *GAME).read_text()
    states = on(read_mcap(mcap), "/state")
    played = trace_steps(trace)
    assert [s["step"] for s in states] == list(range(played + 1))  # the start, every cycle once
    assert len(on(read_mcap(mcap), "/result")) == 1


def journal_of_a_few_cycles(path: Path, n: int = 4) -> None:
    with JournalFile.open(path, game_of(coordinator(path.parent)), start_game(PARAMS)) as j:
        for _, cycle in zip(range(n), cycles(start_game(PARAMS)), strict=False):
            j.cycle(cycle)


@pytest.mark.parametrize("option", ["--trace", "--mcap"])
@pytest.mark.parametrize("cycles_in_it", [4, 0, -1], ids=["resumed", "opened-only", "empty"])
def test_a_file_of_another_game_is_not_continued_without_force(
    tmp_path: Path, option: str, cycles_in_it: int
) -> None:
    if cycles_in_it < 0:
        (tmp_path / "game.journal").write_bytes(b"")
    else:
        journal_of_a_few_cycles(tmp_path / "game.journal", cycles_in_it)
    other = tmp_path / "notes.txt"
    other.write_text("my notes, not a trace\n")
    ran = run(coordinator(tmp_path, option, str(other), "--join-timeout", "1"))
    assert ran.returncode == 2
    refusal = one_error_line(ran.stderr, among="error:")
    assert "the file exists and is not of the journal's game" in refusal or (
        cycles_in_it < 0 and "the file exists; give --force to replace it" in refusal
    )
    assert other.read_text() == "my notes, not a trace\n"


def test_a_trace_of_the_journal_game_is_continued_and_another_is_not(tmp_path: Path) -> None:
    journal_of_a_few_cycles(tmp_path / "game.journal")
    header = header_line(start_game(PARAMS))
    ours = tmp_path / "ours.jsonl"
    ours.write_text(dumps(header) + "\n")
    going = subprocess.Popen(chaincatch_argv(*coordinator(tmp_path, "--trace", str(ours))),
                             stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        line = going.stderr.readline() if going.stderr else ""
        assert "resumed from its journal at cycle 4, waiting for 3 robots" in line, line
        assert trace_steps(ours) == 4  # continued from the journal, before it waits
    finally:
        going.kill()
        going.communicate(timeout=10)
    other = tmp_path / "other.jsonl"
    other.write_text(dumps({**header, "seed": 6}) + "\n")
    refused = run(coordinator(tmp_path, "--trace", str(other), "--join-timeout", "1"))
    assert refused.returncode == 2 and "not of the journal's game" in refused.stderr


@contextmanager
def read_only(folder: Path) -> Iterator[Path]:
    """`folder` seen through a read-only bind mount."""
    view = folder.with_name(folder.name + "-ro")
    view.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "--bind", str(folder), str(view)]).returncode:
        pytest.skip("a read-only bind mount needs root")
    try:
        subprocess.run(["mount", "-o", "remount,ro,bind", str(view)], check=True)
        yield view
    finally:
        subprocess.run(["umount", str(view)], check=True)


def test_a_resume_whose_trace_is_read_only_is_one_line(tmp_path: Path) -> None:
    journal_of_a_few_cycles(tmp_path / "game.journal")
    folder = tmp_path / "traces"
    folder.mkdir()
    with read_only(folder) as view:
        ran = run(coordinator(tmp_path, "--trace", str(view / "game.jsonl")))
    assert ran.returncode == 2
    line = one_error_line(ran.stderr, among="error:")
    assert f"cannot continue the trace {view / 'game.jsonl'}: Read-only file system" in line
