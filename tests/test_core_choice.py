"""Which core plays a game (chaincatch/compiled.py): the compiled kernels where they pay off
(a game of PAYS_OFF_AGENTS agents or more, a process that said `always`), the numpy
reference for a small game alone, whose whole play is shorter than numba's start-up; the
CHAINCATCH_CORE environment variable chooses one for every game; the result says which."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from process_cases import run_cli

from chaincatch import compiled
from chaincatch.coordinator.engine import simulate
from chaincatch.errors import ConfigError
from chaincatch.protocol.params import make_params

pytest.importorskip("numba")


@pytest.fixture(autouse=True)
def fresh_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """As in a new process: no CHAINCATCH_CORE, nobody has said `always`."""
    monkeypatch.delenv(compiled.CORE_ENV, raising=False)
    monkeypatch.setattr(compiled, "_always", False)


def test_a_small_game_plays_on_numpy_and_a_large_one_on_the_kernels() -> None:
    least = compiled.PAYS_OFF_AGENTS
    assert not compiled.compiled_for(least - 1) and compiled.compiled_for(least)
    assert compiled.kernels("chaincatch.coordinator.kernels", least - 1) is None
    assert compiled.kernels("chaincatch.coordinator.kernels", least) is not None
    assert compiled.compiled_for(None)  # the kernels asked for by name
    assert simulate(make_params(agents=12, seed=2, max_steps=20))["core"] == "numpy"
    big = make_params(agents=least, width=60, height=60, seed=2, max_steps=3)
    assert simulate(big)["core"] == "numba"


def test_always_puts_every_later_game_on_the_kernels() -> None:
    small = make_params(agents=12, seed=2, max_steps=20)
    before = simulate(small)
    compiled.always()
    after = simulate(small)
    assert (before["core"], after["core"]) == ("numpy", "numba")
    assert {**before, "core": None} == {**after, "core": None}  # the very same game


@pytest.mark.parametrize(("choice", "agents", "core"), [("numba", 12, "numba"),
                                                          ("numpy", 400, "numpy")])  # fmt: skip
def test_chaincatch_core_chooses_for_every_game(
    monkeypatch: pytest.MonkeyPatch, choice: str, agents: int, core: str
) -> None:
    monkeypatch.setenv(compiled.CORE_ENV, choice)
    compiled.always()  # the variable wins over it too
    assert compiled.core_name(agents) == core
    p = make_params(agents=agents, width=60, height=60, seed=1, max_steps=2)
    assert simulate(p)["core"] == core


# in a new process: the game, then whether numba was imported for it
GAME_AND_IMPORTS = """
import json, sys
from chaincatch.cli import main
main(["simulate", "--agents", sys.argv[1], "--max-steps", "5", "--json"])
print(json.dumps("numba" in sys.modules))
"""


@pytest.mark.process
@pytest.mark.parametrize(("agents", "core"), [(30, "numpy"), (compiled.PAYS_OFF_AGENTS, "numba")])
def test_a_small_simulate_never_imports_numba_and_a_large_one_does(agents: int, core: str) -> None:
    """The start-up a user waits for: a small game's process does without numba."""
    env = {k: v for k, v in os.environ.items() if k != compiled.CORE_ENV}
    out = subprocess.run(
        [sys.executable, "-c", GAME_AND_IMPORTS, str(agents)], capture_output=True, text=True,
        timeout=120, check=True, env=env,
    ).stdout.splitlines()  # fmt: skip
    result, imported = json.loads("\n".join(out[:-1])), json.loads(out[-1])
    assert (result["core"], imported) == (core, core == "numba"), out


def test_a_core_that_is_neither_is_refused_not_taken_for_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv(compiled.CORE_ENV, "Numba")
    with pytest.raises(ConfigError, match="CHAINCATCH_CORE='Numba': give numba or numpy"):
        compiled.compiled_for(500)


@pytest.mark.process
@pytest.mark.parametrize("command", [["simulate", "--agents", "5"], ["--version"]])
def test_a_chaincatch_core_typo_is_one_line_and_exit_2(command: list[str]) -> None:
    ran = run_cli(*command, timeout=60, env={**os.environ, compiled.CORE_ENV: "fast"})
    assert ran.returncode == 2 and ran.stdout == "", ran
    assert ran.stderr.count("\n") == 1 and "Traceback" not in ran.stderr, ran.stderr
    assert "CHAINCATCH_CORE='fast': give numba or numpy" in ran.stderr
