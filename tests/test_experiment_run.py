"""`chaincatch experiment` end to end: small runs (few agents, few cycles), real files.

Outputs present and well formed, resume plays only the missing games, a run killed in a
real subprocess leaves a readable results.csv that the rerun completes, the table's
numbers are those of results.csv, and bad options give one line and exit code 2.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
from pathlib import Path

import pytest
from process_cases import run_cli, wait_for_rows

from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.errors import ConfigError
from chaincatch.experiment.cli import main
from chaincatch.experiment.plan import Plan
from chaincatch.experiment.results import header_line, load_results, row_key
from chaincatch.experiment.runner import exclusive, execute
from chaincatch.experiment.stats import cell_table

pytestmark = pytest.mark.process  # every test here starts the command as a process

SMALL = Plan(
    agents=(3, 6),
    experiments=2,
    escapees=("random", "k-circle"),
    chains=("random", "tagging-ends", "variance-any"),
    options=(("max_steps", 150),),
)
SMALL_ARGS = [
    "--agents", "3:6", "--experiments", "2", "--escapees", "random,k-circle",
    "--chains", "random,tagging-ends,variance-any", "--max-steps", "150",
]  # fmt: skip


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    assert main(SMALL, out, jobs=1, progress=False) == 0
    return out


def test_outputs_are_present_and_well_formed(small_run: Path) -> None:
    rows = load_results(small_run / "results.csv")
    assert len(rows) == 12
    assert len({row_key(r) for r in rows}) == 12
    assert (small_run / "results.csv").read_text().startswith(header_line())
    assert json.loads((small_run / "run.json").read_text())["experiments"] == 2
    table = (small_run / "table.md").read_text().splitlines()
    assert table[0] == "| chain \\ escapee | random | k-circle |"
    assert [line.split(" | ")[0] for line in table[2:5]] == [
        "| random",
        "| tagging-ends",
        "| variance-any",
    ]
    report = (small_run / "report.md").read_text()
    assert "- paper:    `random < k-circle`" in report
    assert "sign-flip" in report and "censored" in report
    for chain in SMALL.chains:
        png = small_run / f"tc-vs-agents-{chain}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(small_run.glob(".*.tmp"))


def test_table_equals_numbers_recomputed_from_results(small_run: Path) -> None:
    rows = load_results(small_run / "results.csv")
    with open(small_run / "table.csv", newline="") as f:
        table = {r["chain"]: r for r in csv.DictReader(f)}
    for (chain, escapee), cell in cell_table(rows, SMALL.chains, SMALL.escapees).items():
        games = [r for r in rows if row_key(r)[1:] == (escapee, chain)]
        tcs = [r["tc"] for r in games]
        got = table[chain]
        assert int(got[f"{escapee} games"]) == len(tcs) == 2
        assert int(got[f"{escapee} finished"]) == sum(r["finished"] for r in games)
        if cell.finished == 0:
            assert got[f"{escapee} mean"] == ">150"
        else:
            assert float(got[f"{escapee} mean"]) == pytest.approx(sum(tcs) / len(tcs))
            spread = (sum((t - sum(tcs) / 2) ** 2 for t in tcs)) ** 0.5  # ddof=1, two games
            assert float(got[f"{escapee} std"]) == pytest.approx(spread)


def test_rerun_plays_only_the_missing_games(
    small_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "resume"
    out.mkdir()
    for name in ("run.json", "results.csv"):
        (out / name).write_bytes((small_run / name).read_bytes())
    assert main(SMALL, out, jobs=1, progress=False) == 0
    assert "0 played now, 12 already done" in capsys.readouterr().err
    lines = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-3]) + lines[-3][:10])  # 3 lost, 1 torn
    assert main(SMALL, out, jobs=1, progress=False) == 0
    assert "3 played now, 9 already done" in capsys.readouterr().err
    again = load_results(out / "results.csv")
    assert sorted(map(row_key, again)) == sorted(
        map(row_key, load_results(small_run / "results.csv"))
    )


def test_report_only_plays_nothing_and_marks_an_incomplete_run(
    small_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "partial"
    out.mkdir()
    (out / "run.json").write_bytes((small_run / "run.json").read_bytes())
    lines = (small_run / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:-3]))
    assert main(SMALL, out, jobs=1, progress=False, play_games=False) == 0
    assert len(load_results(out / "results.csv")) == 9
    assert "INCOMPLETE RUN: 9 of its 12 games" in (out / "report.md").read_text()
    assert (out / "table.md").read_text().startswith("**INCOMPLETE RUN")


def test_other_options_are_refused_in_the_same_directory(small_run: Path) -> None:
    done = run_cli("experiment", "--quiet", *SMALL_ARGS, "--out", str(small_run))
    assert done.returncode == 0, done.stderr
    assert "0 played now" in done.stderr
    other = run_cli(
        "experiment", "--quiet", *SMALL_ARGS, "--experiments", "3", "--out", str(small_run)
    )
    assert other.returncode == 2
    assert "other options (experiments: 2 there, 3 now)" in other.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (["--agents", "9:3"], "FROM (9) is greater than TO (3)"),
        (["--escapees", "naive,sneaky"], "unknown 'sneaky'"),
        (["--chains", "tagging"], "unknown 'tagging'"),
        (
            ["--experiments", "0"],
            "argument --experiments: 0 is out of range: give an integer from 1 to 10000",
        ),
        (["--jobs", "0"], "--jobs must be at least 1"),
        (["--catch-by", "any"], "--catch-by is part of each chain method"),
    ],
)
def test_bad_options_give_one_line_and_exit_code_2(
    tmp_path: Path, args: list[str], message: str
) -> None:
    done = run_cli("experiment", "--quiet", *args, "--out", str(tmp_path / "x"))
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert not (tmp_path / "x").exists()


def _default_sigint() -> None:
    # A shell without job control starts background jobs with SIGINT ignored, and Python
    # keeps an inherited SIG_IGN: give the run a normal Ctrl-C whatever runs the tests.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


KILL_ARGS = ["--agents", "3:8", "--experiments", "2", "--max-steps", "200", "--jobs", "2"]


@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGINT])
def test_an_interrupted_run_is_readable_and_resumes(tmp_path: Path, how: signal.Signals) -> None:
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        chaincatch_argv("experiment", "--quiet", *KILL_ARGS, "--out", str(out)),
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=_default_sigint,
    )
    wait_for_rows(out / "results.csv", 5, proc, 200)
    os.killpg(proc.pid, how) if how == signal.SIGKILL else proc.send_signal(how)
    _, err = proc.communicate(timeout=60)
    if how == signal.SIGINT:
        assert proc.returncode == 130
        assert "run the same command again to resume" in err
    first = load_results(out / "results.csv")
    assert 5 <= len(first) < 50
    assert not list(out.glob(".*.tmp"))
    done = run_cli("experiment", "--quiet", *KILL_ARGS, "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert f"{50 - len(first)} played now, {len(first)} already done" in done.stderr
    rows = load_results(out / "results.csv")
    assert len(rows) == len({row_key(r) for r in rows}) == 50


def test_two_runs_cannot_share_a_directory(tmp_path: Path) -> None:
    with exclusive(tmp_path), pytest.raises(ConfigError, match="another chaincatch experiment"):
        execute(SMALL, tmp_path, jobs=1, progress=False)
