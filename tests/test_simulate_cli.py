"""`chaincatch simulate` as a user runs it: real processes, real files."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from process_cases import run_cli

from chaincatch.cli import main

pytestmark = pytest.mark.process  # every test here starts the command as a process

RESULT_KEYS = {
    "core",  # ours: which core played
    "finished",
    "steps",
    "agents",
    "escapee",
    "chain",
    "catch_by",
    "seed",
    "catches",
    "rejected_catches",
    "chain_order",
    "missed_moves",
    "params",
}
TRACE_PARAMS = {
    "escapee",
    "chain",
    "catch_by",
    "allow_stay",
    "link_slack",
    "ends_apart",
    "join_grace",
    "leader_distance",
    "leader_hysteresis",
}


def chaincatch(*args: str) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, timeout=120)


def test_json_prints_the_result_object_and_nothing_else() -> None:
    run = chaincatch("simulate", "--seed", "3", "--agents", "6", "--json")
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    assert set(result) == RESULT_KEYS
    assert result["agents"] == 6 and result["seed"] == 3
    assert {"diameter", "r1", "r2"} <= set(result["params"])


def test_trace_follows_spec_and_is_byte_identical_for_the_same_seed(tmp_path: Path) -> None:
    a, b = tmp_path / "a.jsonl", tmp_path / "b.jsonl"
    for path in (a, b):
        assert (
            main(
                [
                    "simulate",
                    "--seed",
                    "11",
                    "--agents",
                    "7",
                    "--escapee",
                    "sliding-slope",
                    "--chain",
                    "variance",
                    "--catch-by",
                    "any",
                    "--trace",
                    str(path),
                    "--quiet",
                ]
            )
            == 0
        )
    assert a.read_bytes() == b.read_bytes()
    lines = [json.loads(line) for line in a.read_text().splitlines()]
    header, steps, result = lines[0], lines[1:-1], lines[-1]
    assert header["type"] == "header" and header["version"] == 1
    assert {
        "seed",
        "width",
        "height",
        "diameter",
        "r1",
        "r2",
        "max_steps",
        "params",
        "agents",
    } <= set(header)
    assert set(header["params"]) >= TRACE_PARAMS
    assert all(set(a) == {"id", "name", "x", "y", "role"} for a in header["agents"])
    assert [s["step"] for s in steps] == list(range(1, len(steps) + 1))
    for s in steps:
        assert s["type"] == "step" and len(s["positions"]) == 7 and s["missed"] == []
        assert {"roles", "chain", "catches", "rejected"} <= set(s)
    assert result["type"] == "result" and set(result) - {"type"} == RESULT_KEYS
    assert [c for s in steps for c in s["catches"]] == result["catches"]


def test_a_different_seed_gives_a_different_game(tmp_path: Path) -> None:
    one = json.loads(chaincatch("simulate", "--seed", "1", "--json").stdout)
    two = json.loads(chaincatch("simulate", "--seed", "2", "--json").stdout)
    assert one["catches"] != two["catches"]


def test_human_summary_shows_tc_and_the_catches() -> None:
    run = chaincatch("simulate", "--seed", "1", "--agents", "4")
    assert run.returncode == 0
    assert "Tc = " in run.stdout and "caught" in run.stdout


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--agents", "1"], "at least 2"),
        (["--agents", "30", "--width", "6", "--height", "6"], "do not fit"),
        (["--escapee", "clever"], "unknown escapee strategy 'clever'"),
        (["--diameter", "-2"], "at least 1"),
        (["--max-steps", "0"], "at least 1"),
        (["--scenario", "/nonexistent.toml"], "does not exist"),
    ],
)
def test_bad_options_get_one_clear_line_and_exit_2(args: list[str], needle: str) -> None:
    run = chaincatch("simulate", *args)
    assert run.returncode == 2
    assert needle in run.stderr
    assert "Traceback" not in run.stderr
    assert len(run.stderr.strip().splitlines()) == 1


SCENARIO = """
[arena]
width = 20
height = 20
[params]
diameter = 2
[[agents]]
x = 10
y = 10
role = "catcher"
name = "alpha"
[[agents]]
x = {x}
y = {y}
"""


@pytest.mark.parametrize(
    ("x", "y", "needle"), [(0, 5, "in a wall"), (10, 10, "both at (10, 10)"), (25, 3, "outside")]
)
def test_bad_scenarios_say_what_is_wrong(tmp_path: Path, x: int, y: int, needle: str) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(x=x, y=y))
    run = chaincatch("simulate", "--scenario", str(path))
    assert run.returncode == 2 and needle in run.stderr and "Traceback" not in run.stderr


def test_a_scenario_places_the_agents_and_sets_the_parameters(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(x=13, y=14))
    trace = tmp_path / "t.jsonl"
    assert main(["simulate", "--scenario", str(path), "--trace", str(trace), "--quiet"]) == 0
    header = json.loads(trace.read_text().splitlines()[0])
    assert header["diameter"] == 2 and header["width"] == 20
    assert [(a["name"], a["x"], a["y"], a["role"]) for a in header["agents"]] == [
        ("alpha", 10, 10, "catcher"),
        ("robot-1", 13, 14, "escapee"),
    ]


def test_malformed_scenario_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text("[arena\nwidth=")
    run = chaincatch("simulate", "--scenario", str(path))
    assert run.returncode == 2 and "not valid TOML" in run.stderr


def test_literal_sets_every_rule_parameter_as_printed() -> None:
    result = json.loads(chaincatch("simulate", "--literal", "--json", "--max-steps", "5").stdout)
    p = result["params"]
    assert (p["link_slack"], p["ends_apart"], p["join_grace"]) == (0.0, 6.0, False)
    assert (p["leader_distance"], p["leader_hysteresis"]) == (3.0, 0.0)


def test_help_documents_every_option_and_default() -> None:
    run = chaincatch("simulate", "--help")
    for flag in (
        "--agents",
        "--width",
        "--height",
        "--diameter",
        "--escapee",
        "--chain",
        "--catch-by",
        "--max-steps",
        "--seed",
        "--scenario",
        "--literal",
        "--json",
        "--trace",
        "--link-slack",
        "--ends-apart",
        "--join-grace",
        "--leader-distance",
        "--leader-hysteresis",
        "--allow-stay",
        "--nsd",
        "--dtheta",
        "--slope-leg",
    ):
        assert flag in run.stdout
    text = " ".join(run.stdout.split())
    assert "(default 10)" in text and "(default 3000)" in text and "(default k-circle)" in text
