"""`chaincatch check-strategy`: the built-in strategies pass it; broken plugins fail it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from process_cases import run_cli

from chaincatch.experiment.conformance import check, roles_of
from chaincatch.protocol.params import CHAIN_STRATEGIES, ESCAPEE_STRATEGIES

SAMPLE = Path(__file__).parent / "plugins" / "sample.py"
BUILTINS = [(n, "escapee") for n in ESCAPEE_STRATEGIES] + [(n, "chain") for n in CHAIN_STRATEGIES]


@pytest.mark.parametrize(("name", "role"), BUILTINS)
def test_every_builtin_strategy_passes_the_check(name: str, role: str) -> None:
    report = check(name, role, cycles=8, seeds=(1,))
    assert report.passed, report.to_dict()
    assert all(f.decisions > 0 for f in report.findings)
    assert [t.agents for t in report.timings] == [10, 100]


@pytest.mark.parametrize(
    ("fn", "failing"),
    [
        ("unequal_alone", {"all at once = one at a time"}),
        ("restless", {"same state, same move", "all at once = one at a time"}),
    ],
)
def test_a_plugin_that_breaks_a_rule_fails_that_check(fn: str, failing: set[str]) -> None:
    report = check(f"{SAMPLE}:{fn}", "escapee", cycles=3, seeds=(1,))
    assert not report.passed
    assert {f.name for f in report.findings if not f.passed} == failing


def test_a_plugin_that_cannot_play_is_reported_with_its_error() -> None:
    report = check(f"{SAMPLE}:nan", "chain", cycles=3, seeds=(1,))
    assert not report.passed and "NaN" in (report.error or "")


def test_roles_a_name_is_checked_in() -> None:
    assert roles_of("random") == ["escapee", "chain"]
    assert roles_of("tagging") == ["chain"]
    assert roles_of("x.py:f") == ["escapee", "chain"]


@pytest.mark.process
def test_the_command_exit_codes_and_json() -> None:
    good = run_cli(
        "check-strategy", f"{SAMPLE}:naive_terms", "--role", "escapee", "--cycles", "3", "--json"
    )
    assert good.returncode == 0, good.stderr
    (report,) = json.loads(good.stdout)
    assert report["passed"] and report["timings"][1]["agents"] == 100
    bad = run_cli("check-strategy", f"{SAMPLE}:restless", "--role", "escapee", "--cycles", "2")
    assert bad.returncode == 1 and "FAILED same state, same move" in bad.stdout
    unknown = run_cli("check-strategy", "bogus")
    assert unknown.returncode == 2 and "unknown escapee strategy 'bogus'" in unknown.stderr
