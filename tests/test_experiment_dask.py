"""`experiment --dask`: a real scheduler and two real workers, separate processes on 127.0.0.1.

The run on Dask must give the rows of the local run (order aside), written only by the
process that runs `experiment`; a worker SIGKILLed mid-run loses nothing, since its games
are played again by the other. A scheduler SIGKILLed mid-run is one line that says what
happened, how many rows were kept and how to resume.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

import distributed
import pytest
from process_cases import run_cli, wait_for, wait_for_rows

from chaincatch.deploy.processes import chaincatch_argv, stop_all
from chaincatch.experiment.plan import Plan
from chaincatch.experiment.results import Row, load_results, row_key
from chaincatch.experiment.runner import execute

pytestmark = pytest.mark.integration

PLAN = Plan(agents=(5, 10), experiments=2, options=(("max_steps", 400),))
PLAN_ARGS = ["--agents", "5:10", "--experiments", "2", "--max-steps", "400"]
START_S = 60.0


def spawn(*args: str) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [sys.executable, "-m", "dask", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def scheduler_address(file: Path, scheduler: subprocess.Popen[bytes]) -> str:
    def address() -> str | None:
        with suppress(FileNotFoundError, json.JSONDecodeError):
            return str(json.loads(file.read_text())["address"])
        return None

    what = f"the Dask scheduler to write {file}"
    return wait_for(address, what, START_S, every=0.1, while_running=scheduler)


@contextmanager
def dask_cluster(tmp: Path, workers: int) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A scheduler and `workers` single-threaded workers (no nanny: a kill is a death):
    its address and the processes, the scheduler first."""
    file = tmp / "scheduler.json"
    quiet = ["--no-dashboard", "--scheduler-file", str(file)]
    scheduler = spawn("scheduler", "--host", "127.0.0.1", "--port", "0", *quiet)
    started = [scheduler]
    try:
        address = scheduler_address(file, scheduler)
        for i in range(workers):
            started.append(
                spawn("worker", "--no-nanny", "--nthreads", "1", "--name", f"w{i}", *quiet)
            )
        with distributed.Client(address, timeout=START_S, set_as_default=False) as client:
            client.wait_for_workers(workers, timeout=START_S)
        yield address, started
    finally:
        stop_all(started, 15.0)  # SIGINT, SIGKILL after 15 s


def outcome(rows: list[Row]) -> dict[tuple[int, str, str], tuple[object, ...]]:
    """Each game's result, without its wall time (the one column that may differ)."""
    return {row_key(r): tuple(v for k, v in r.items() if k != "wall_time") for r in rows}


def started_run(address: str, out: Path, games: list[str]) -> subprocess.Popen[str]:
    """`experiment --dask ADDRESS` in its own process, once it has written 3 rows."""
    run = subprocess.Popen(
        chaincatch_argv("experiment", "--quiet", "--dask", address, "--out", str(out), *games),
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    wait_for_rows(out / "results.csv", 3, run, 120)
    return run


def test_a_run_on_dask_equals_the_local_run_and_outlives_a_dead_worker(tmp_path: Path) -> None:
    out = tmp_path / "dask"
    with dask_cluster(tmp_path, workers=2) as (address, cluster):
        workers = cluster[1:]
        run = started_run(address, out, PLAN_ARGS)
        workers[0].kill()  # SIGKILL mid-run: the games it held must be played again
        _, err = run.communicate(timeout=240)
        assert run.returncode == 0, err
        assert workers[1].poll() is None
    dask_rows = load_results(out / "results.csv")
    assert len(dask_rows) == len(PLAN.games()) == 50
    local = execute(PLAN, tmp_path / "local", jobs=1, progress=False)
    assert outcome(dask_rows) == outcome(local.rows)


def test_an_unreachable_scheduler_is_one_line_and_exit_code_2(tmp_path: Path) -> None:
    done = run_cli(
        "experiment", "--quiet", "--dask", "tcp://127.0.0.1:9", "--out", str(tmp_path / "x"),
        *PLAN_ARGS, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert "tcp://127.0.0.1:9" in done.stderr and "dask scheduler" in done.stderr


def test_a_scheduler_killed_mid_run_is_one_line_with_the_rows_kept(tmp_path: Path) -> None:
    out = tmp_path / "dask"
    games = ["--agents", "5:10", "--experiments", "8", "--max-steps", "400"]  # 200 games
    with dask_cluster(tmp_path, workers=1) as (address, cluster):
        run = started_run(address, out, games)
        cluster[0].kill()  # the scheduler, SIGKILLed mid-run
        _, err = run.communicate(timeout=120)
    assert run.returncode == 1, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    rows = load_results(out / "results.csv")
    assert 3 <= len(rows) < 200
    assert f"the Dask scheduler at {address} was lost in the middle of the run" in err
    assert f"the {len(rows)} of 200 games done are kept in {out / 'results.csv'}" in err
    assert "start the scheduler and its workers again and run the same command" in err
