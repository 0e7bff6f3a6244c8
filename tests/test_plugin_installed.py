"""A strategy plugin package, pip-installed into a temporary venv, played by every command.

`tests/plugins/chaincatch_demo_plugin` declares two entry points of `chaincatch.strategies`
(`demo-naive`, `demo-tagging`) that play as the built-in naive escapee and tagging chain;
its games must therefore be the built-in games, in `simulate`, `play`, `play --hardware
emulated` and `experiment`. The venv sees this checkout's chaincatch through a .pth file;
the plugin itself is installed into it for real, by pip.
"""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path
from typing import Any

import pytest
from process_cases import run_cli

pytestmark = pytest.mark.integration

PACKAGE = Path(__file__).parent / "plugins" / "chaincatch_demo_plugin"
GAME = ["--agents", "5", "--seed", "5", "--max-steps", "60", "--width", "30", "--height", "30"]
PLUGGED = ["--escapee", "demo-naive", "--chain", "demo-tagging"]
BUILTIN = ["--escapee", "naive", "--chain", "tagging"]


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with the demo plugin pip-installed; it finds chaincatch through a .pth."""
    root = tmp_path_factory.mktemp("plugin")
    env = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True)
    python = env / "bin" / "python"
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    ours = sysconfig.get_paths()["purelib"]
    Path(site, "_chaincatch_dev.pth").write_text(f"import site; site.addsitedir({ours!r})\n")
    source = root / "src"
    shutil.copytree(PACKAGE, source)  # the build writes its egg-info beside the source
    installed = subprocess.run(
        [
            str(python),
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            str(source),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert installed.returncode == 0, installed.stderr
    return python


def run(python: Path, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return run_cli(*args, python=str(python), timeout=300, cwd=cwd)


def same_game(a: str, b: str) -> bool:
    """Two result objects equal but for the strategies' names."""

    def plain(text: str) -> dict[str, Any]:
        r = json.loads(text)
        r["params"] = {k: v for k, v in r["params"].items() if k not in ("escapee", "chain")}
        return {k: v for k, v in r.items() if k not in ("escapee", "chain")}

    return plain(a) == plain(b)


def test_the_plugin_is_installed_and_only_there(venv: Path) -> None:
    listed = run(venv, "check-strategy", "demo-naive", "--cycles", "3", "--json")
    assert listed.returncode == 0, listed.stderr
    assert [r["role"] for r in json.loads(listed.stdout)] == ["escapee", "chain"]
    outside = run_cli("simulate", "--escapee", "demo-naive")
    assert outside.returncode == 2 and "unknown escapee strategy 'demo-naive'" in outside.stderr


def test_simulate_and_play_with_the_installed_plugin(venv: Path, tmp_path: Path) -> None:
    builtin = run(venv, "simulate", *GAME, *BUILTIN, "--json")
    simulated = run(venv, "simulate", *GAME, *PLUGGED, "--json", "--trace", str(tmp_path / "s"))
    assert simulated.returncode == 0, simulated.stderr
    assert same_game(simulated.stdout, builtin.stdout)
    assert json.loads(simulated.stdout)["catches"]
    played = run(venv, "play", *GAME, *PLUGGED, "--json", "--trace", str(tmp_path / "p"))
    assert played.returncode == 0, played.stderr
    assert played.stdout == simulated.stdout
    assert (tmp_path / "p").read_bytes() == (tmp_path / "s").read_bytes()


def test_play_hardware_emulated_with_the_installed_plugin(venv: Path) -> None:
    simulated = run(venv, "simulate", *GAME, *PLUGGED, "--json")
    played = run(venv, "play", "--hardware", "emulated", *GAME, *PLUGGED, "--json")
    assert played.returncode == 0, played.stderr
    assert played.stdout == simulated.stdout


def test_experiment_ranks_the_installed_plugin(venv: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    done = run(
        venv,
        "experiment",
        "--agents", "3:6", "--experiments", "2", "--max-steps", "150", "--jobs", "1", "--quiet",
        "--escapees", "demo-naive,naive", "--chains", "demo-tagging-ends,tagging-ends",
        "--out", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["escapee"] for r in rows} == {"demo-naive", "naive"}
    assert {r["chain"] for r in rows} == {"demo-tagging", "tagging"}
    tc = {(r["experiment"], r["escapee"], r["chain"]): r["tc"] for r in rows}
    for (exp, esc, chain), value in tc.items():
        assert tc[(exp, esc.removeprefix("demo-"), chain.removeprefix("demo-"))] == value
    assert "demo-naive" in (out / "table.md").read_text()
