"""`experiment` resumes only rows that are what the plan says, through the CLI.

run.json edited to `"seed": 7` and the run repeated with `--seed 7` used to report the
seed-0 rows as seed 7's; now every row's agents, seed, strategies and cap are checked
against the plan's game, the shortest game is played once more, run.json's fields are
exact, a repeated row is reported and dropped, and each refusal is one line, exit code 2,
with every file left as it was.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from process_cases import run_cli

from chaincatch.experiment.cli import main
from chaincatch.experiment.plan import Plan
from chaincatch.experiment.results import load_results, row_key
from chaincatch.experiment.resume import describe

pytestmark = pytest.mark.process  # every test here starts the command as a process

PLAN = Plan(
    agents=(3, 4),
    experiments=2,
    escapees=("random", "naive"),
    chains=("tagging-ends",),
    options=(("max_steps", 600),),
)
ARGS = ["--agents", "3:4", "--experiments", "2", "--escapees", "random,naive",
        "--chains", "tagging-ends", "--max-steps", "600", "--jobs", "1"]  # fmt: skip


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("done") / "run"
    assert main(PLAN, out, jobs=1, progress=False) == 0
    return out


@pytest.fixture
def copy(done: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(done, out)
    return out


def edit_json(path: Path, change: Callable[[dict[str, Any]], None]) -> None:
    value = json.loads(path.read_text())
    change(value)
    path.write_text(json.dumps(value))


def refused(out: Path, *args: str) -> str:
    """Rerun into `out`: one line, exit code 2, results.csv and run.json untouched."""
    before = {n: (out / n).read_bytes() for n in ("run.json", "results.csv")}
    run = run_cli("experiment", "--quiet", *ARGS, *args, "--out", str(out))
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1, run.stderr
    assert {n: (out / n).read_bytes() for n in before} == before
    return run.stderr


def test_an_edited_run_seed_cannot_pass_the_rows_off_as_that_seed(copy: Path) -> None:
    edit_json(copy / "run.json", lambda run: run.update(seed=7))
    err = refused(copy, "--seed", "7")
    assert "results.csv:2: experiment " in err and "chain) was played with" in err
    assert "agents and seed" in err and "the plan gives it" in err
    assert "these rows are not this run's (was run.json edited?)" in err


def test_an_edited_row_is_refused_with_its_line(copy: Path) -> None:
    lines = (copy / "results.csv").read_text().splitlines(keepends=True)
    cells = lines[3].split(",")
    cells[1] = str(int(cells[1]) + 5)  # agents
    lines[3] = ",".join(cells)
    (copy / "results.csv").write_text("".join(lines))
    assert "results.csv:4: experiment" in refused(copy)


def test_a_row_of_no_game_of_the_plan_is_refused(copy: Path) -> None:
    lines = (copy / "results.csv").read_text().splitlines(keepends=True)
    lines.append("9" + lines[1][1:])
    (copy / "results.csv").write_text("".join(lines))
    assert "results.csv:6: experiment 9 (" in refused(copy)
    assert "is not a game of this run" in refused(copy)


def test_rows_played_with_another_cap_are_refused(copy: Path) -> None:
    edit_json(copy / "run.json", lambda run: run["options"].update(max_steps=50))
    assert "cycles, the cap is 50:" in refused(copy, "--max-steps", "50")


def test_rows_played_with_another_arena_are_refused_by_playing_one_again(copy: Path) -> None:
    edit_json(copy / "run.json", lambda run: run["options"].update(width=40))
    err = refused(copy, "--width", "40")
    assert "played again with this run's options gives Tc" in err, err


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("seed", 0.0, "run.json: seed = 0.0: give an integer from 0 to"),
        ("literal", 0, "run.json: literal = 0: give true or false"),
        ("experiments", True, "run.json: experiments = true: give an integer >= 1"),
        ("format", 2, "run.json: format = 2: give an integer from 1 to 1"),
        ("widht", 75, "run.json: widht: unknown key"),
        ("escapees", "random", "run.json: escapees = 'random': give a list"),
    ],
)
def test_run_json_fields_are_exact(copy: Path, field: str, value: Any, message: str) -> None:
    edit_json(copy / "run.json", lambda run: run.update({field: value}))
    assert message in refused(copy)


def test_a_repeated_row_is_reported_and_dropped(copy: Path, done: Path) -> None:
    lines = (copy / "results.csv").read_text().splitlines(keepends=True)
    (copy / "results.csv").write_text("".join([*lines, lines[2]]))
    run = run_cli("experiment", "--quiet", *ARGS, "--out", str(copy))
    assert run.returncode == 0, run.stderr
    assert f"results.csv:6: {describe(load_results(copy / 'results.csv')[1])} again, with " in (
        run.stderr
    )
    assert "with the same results (first on line 3): dropped" in run.stderr
    assert "0 played now, 4 already done" in run.stderr
    rows = load_results(copy / "results.csv")
    assert [row_key(r) for r in rows] == [row_key(r) for r in load_results(done / "results.csv")]


def test_out_naming_a_file_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("mine\n")
    for out in (tmp_path / "f", tmp_path / "f" / "run"):
        run = run_cli("experiment", "--quiet", *ARGS, "--out", str(out))
        assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr
        assert f"--out {out}:" in run.stderr
    assert (tmp_path / "f").read_text() == "mine\n"
