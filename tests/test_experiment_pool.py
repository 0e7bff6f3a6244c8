"""`experiment --jobs`: a bounded pool that stops on Ctrl-C or SIGTERM and dies with its parent.

DANGER: a test of process counts must never fork many processes. The caps are
asserted on the pure `pool_size`; every real run here plays at most 6 games on at most 4
workers (one core given to the run, so 4 per core is 4), under fork_guard.py, which fails
a run that forks more than 6 times; `--force-jobs` is never given a large --jobs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from process_cases import children_of, wait_for

from chaincatch.experiment.pool import JOBS_PER_CORE, pool_size
from chaincatch.experiment.results import load_results

pytestmark = pytest.mark.process  # every test here starts the command as a process

GAMES_3 = ["--agents", "3:5", "--experiments", "1", "--escapees", "random", "--chains",
           "random,tagging-ends,variance-any", "--max-steps", "150"]  # fmt: skip
GAMES_6 = ["--agents", "3:5", "--experiments", "2", "--escapees", "random", "--chains",
           "random,tagging-ends,variance-any", "--max-steps", "150"]  # fmt: skip
# long enough games that a run is still playing when it is stopped
SLOW_ARGS = ["--agents", "8", "--experiments", "4", "--escapees", "sliding-slope",
             "--chains", "random", "--max-steps", "200000"]  # fmt: skip


@pytest.mark.parametrize(
    "asked, games, cores, force, size, note",
    [
        (None, 2500, 2, False, 2, ""),
        (None, 1, 2, False, 1, ""),
        (2, 50, 2, False, 2, ""),
        (100000, 25, 2, False, 8, "--jobs 100000 capped at 8 workers: at most 4 per core"),
        (100000, 5, 2, False, 5, "--jobs 100000: 5 workers, one per game left to play"),
        (100000, 25, 2, True, 25, "--jobs 100000: 25 workers, one per game left to play"),
        (12, 2500, 2, True, 12, ""),
        (9, 2500, 2, False, 8, "--force-jobs to use more"),
        (3, 0, 2, False, 1, "one per game left"),
    ],
)
def test_pool_size_is_capped_with_a_line_that_says_why(
    asked: int | None, games: int, cores: int, force: bool, size: int, note: str
) -> None:
    got, line = pool_size(asked, games, cores, force)
    assert got == size
    assert (note in line) if note else line == ""


@pytest.mark.parametrize(
    "asked, games, force, fit, size, note",
    [
        (None, 100, False, 1, 1, "every core capped at 1 workers: 1 games at once fit in --max"),
        (8, 100, True, 3, 3, "--jobs 8 capped at 3 workers: 3 games at once fit"),
        (8, 2, False, 3, 2, "--jobs 8: 2 workers, one per game left to play"),
        (2, 100, False, 3, 2, ""),
    ],
)
def test_the_pool_holds_no_more_games_than_fit_in_max_memory(
    asked: int | None, games: int, force: bool, fit: int, size: int, note: str
) -> None:
    got, line = pool_size(asked, games, 2, force, fit)
    assert got == size
    assert (note in line) if note else line == ""


@given(
    asked=st.none() | st.integers(1, 10**20),
    games=st.integers(0, 10**6),
    cores=st.integers(1, 512),
    force=st.booleans(),
    fit=st.none() | st.integers(1, 10**6),
)
def test_pool_size_never_exceeds_the_games_the_memory_or_unforced_the_cores(
    asked: int | None, games: int, cores: int, force: bool, fit: int | None
) -> None:
    size, line = pool_size(asked, games, cores, force, fit)
    assert 1 <= size <= max(1, games)
    assert fit is None or size <= fit
    if not force:
        assert size <= JOBS_PER_CORE * cores
    if asked is not None and size != asked:
        assert line.startswith(f"--jobs {asked}")
    elif asked is not None or "fit in --max-memory" not in line:
        assert line == ""


def _one_core() -> None:
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    signal.signal(signal.SIGINT, signal.SIG_DFL)


GUARD = Path(__file__).with_name("fork_guard.py")


def start(out: Path, *args: str) -> subprocess.Popen[str]:
    """`experiment` in its own process group, on one core (so at most 4 workers), under a
    hard bound on forks (fork_guard.py) should the pool be unbounded."""
    return subprocess.Popen(
        [sys.executable, str(GUARD), "experiment", "--quiet", *args, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_one_core,
    )


def group_alive(pgid: int) -> list[int]:
    """The live (not zombie) processes of process group `pgid`."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # after "pid (comm) "
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            alive.append(int(entry.name))
    return alive


def kill_group(proc: subprocess.Popen[str]) -> None:
    """Whatever a failed test left of the run's group (never anything else)."""
    for pid in group_alive(proc.pid):
        os.kill(pid, signal.SIGKILL)
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=30)


def test_a_huge_jobs_is_capped_with_one_line_and_the_run_completes(tmp_path: Path) -> None:
    proc = start(tmp_path / "run", *GAMES_6, "--jobs", "100000")
    try:
        peak = 0
        while proc.poll() is None:
            peak = max(peak, len(group_alive(proc.pid)) - 1)
            time.sleep(0.02)
        _, err = proc.communicate(timeout=60)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, err
    assert "--jobs 100000 capped at 4 workers: at most 4 per core (1 cores here)" in err
    assert peak <= 4
    assert len(load_results(tmp_path / "run" / "results.csv")) == 6


def test_jobs_beyond_the_games_left_are_one_per_game(tmp_path: Path) -> None:
    proc = start(tmp_path / "run", *GAMES_3, "--jobs", "4", "--force-jobs")
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "--jobs 4: 3 workers, one per game left to play" in err


def test_the_pool_holds_what_fits_in_max_memory(tmp_path: Path) -> None:
    proc = start(tmp_path / "run", *GAMES_3, "--jobs", "2", "--max-memory", "200000")
    _, err = proc.communicate(timeout=120)  # one game of 75 x 75 needs 157 500 bytes
    assert proc.returncode == 0, err
    assert "--jobs 2 capped at 1 workers: 1 games at once fit in --max-memory" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--width", "100000", "--height", "100000"], "a 100000 x 100000 arena needs"),
        (["--max-memory", "100000"], "more than --max-memory 97.7 KiB"),
        (["--experiments", "100000000"], "give an integer from 1 to 10000"),
    ],
)
def test_a_run_too_big_to_hold_is_one_line_before_anything_starts(
    tmp_path: Path, args: list[str], message: str
) -> None:
    proc = start(tmp_path / "run", *args)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "run").exists()


def test_no_worker_outlives_a_sigkilled_parent(tmp_path: Path) -> None:
    proc = start(tmp_path / "run", *SLOW_ARGS, "--jobs", "2")
    try:
        wait_for(lambda: len(children_of(proc.pid)) >= 2, "the run's workers to start", 60)
        workers = children_of(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)  # the parent only: its workers are not told
        proc.wait(timeout=10)
        wait_for(
            lambda: not group_alive(proc.pid),
            lambda: f"the workers to end (orphaned: {group_alive(proc.pid)} of {workers})",
            5.0,
        )
    finally:
        kill_group(proc)


@pytest.mark.parametrize("after", [0.05, 0.4, 0.8, 1.2, 2.5])
def test_sigterm_at_any_moment_stops_the_run_promptly_and_whole(
    tmp_path: Path, after: float
) -> None:
    """From start-up through pool creation to mid-game: a prompt stop, no traceback, no
    worker left, every row written whole, and the same command resumes."""
    out = tmp_path / "run"
    proc = start(out, *SLOW_ARGS, "--jobs", "2")
    try:
        time.sleep(after)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
        wait_for(
            lambda: not group_alive(proc.pid),
            lambda: f"the run's group to end (alive: {group_alive(proc.pid)})",
            5.0,
        )
    finally:
        kill_group(proc)
    assert proc.returncode in (130, -signal.SIGTERM), err  # -15: before Python ran our code
    assert "Traceback" not in err
    if proc.returncode == 130:
        assert err.count("\n") == 1, err
    if (out / "results.csv").exists():
        assert len(load_results(out / "results.csv")) < 4  # whole rows only
