"""The README's "Using it" block, run as a newcomer runs it: every command, as written, in a
scratch directory with the files the docs name (`shy.py` from docs/research.md's first code
block), `chaincatch` on PATH as `source .venv/bin/activate` puts it. Commands that serve
until Ctrl-C get their Ctrl-C once they have shown what they are for; the paper-size
`experiment` runs with the smaller options the README gives for it. A line added to the
block without a test here fails `test_every_command_of_the_block_is_run`."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from process_cases import run_cli, wait_for

from chaincatch.deploy.processes import free_port, stop

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
RESEARCH = (ROOT / "docs" / "research.md").read_text(encoding="utf-8")
BIN = Path(sys.executable).parent  # the venv's bin: where `chaincatch` is after bootstrap
SMALL_EXPERIMENT = "--experiments 1 --agents 10 --escapees k-circle --chains tagging-ends"

pytestmark = pytest.mark.integration


def block() -> list[str]:
    """The commands of the "Using it" block, comments cut, in order."""
    section = README.split("## Using it", 1)[1]
    code = section.split("```sh\n", 1)[1].split("```", 1)[0]
    lines = [line.split("  #", 1)[0].strip() for line in code.splitlines()]
    return [line for line in lines if line]


def command(start: str) -> str:
    """The block's one command that starts with `start`."""
    found = [line for line in block() if line.startswith(start)]
    assert len(found) == 1, f"README's block has {len(found)} commands starting {start!r}"
    return found[0]


def scratch(tmp: Path) -> dict[str, str]:
    """The environment of an activated venv, in the scratch directory `tmp`."""
    env = {**os.environ, "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}"}
    env.pop("PYTHONPATH", None)
    return env


def argv(line: str) -> list[str]:
    words = shlex.split(line.rstrip("&").strip())
    assert words[0] == "chaincatch"
    return words


def run(line: str, tmp: Path, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(
        argv(line), cwd=tmp, env=scratch(tmp), capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, f"{line}\n{done.stderr[-2000:]}"
    return done


@contextmanager
def serving(line: str, tmp: Path, name: str) -> Iterator[Callable[[str, float], str]]:
    """`line` running in the background; a function waiting for its output to match."""
    out = tmp / f"{name}.out"
    with out.open("w") as sink:
        proc = subprocess.Popen(
            argv(line), cwd=tmp, env=scratch(tmp), stdout=sink, stderr=subprocess.STDOUT, text=True
        )

    def wait_for_output(pattern: str, seconds: float = 60) -> str:
        found = wait_for(
            lambda: re.search(pattern, out.read_text(errors="replace")),
            lambda: f"{pattern!r} from {line} in\n{out.read_text()[-2000:]}",
            seconds,
            every=0.1,
            while_running=proc,
        )
        return found.group(0)

    try:
        yield wait_for_output
    finally:
        code = stop(proc, 30)  # one SIGINT, what the README says ends it (then SIGKILL)
    assert code == 0, f"{line} exited {code}:\n{out.read_text()[-2000:]}"


def page(url: str) -> str:
    with urllib.request.urlopen(url, timeout=10) as response:
        return str(response.read().decode())


def write_shy(tmp: Path) -> None:
    """shy.py as the README says: docs/research.md's first code block."""
    code = RESEARCH.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp / "shy.py").write_text(code, encoding="utf-8")


# --- the commands ---------------------------------------------------------------------------


def test_the_venv_puts_chaincatch_on_path() -> None:
    assert "source .venv/bin/activate" in README and ".venv/bin/chaincatch" in README
    activate = ROOT / ".venv" / "bin" / "activate"
    if not activate.is_file() or activate.parent != BIN:
        pytest.skip("not run from the checkout's own .venv")
    found = subprocess.run(
        ["bash", "-c", f"source {shlex.quote(str(activate))} && command -v chaincatch"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert found.stdout.strip() == str(BIN / "chaincatch")


def test_the_first_simulate(tmp_path: Path) -> None:
    run(command("chaincatch simulate --agents 30"), tmp_path)


def test_simulate_replay_and_the_recording(tmp_path: Path) -> None:
    done = run(command("chaincatch simulate --json --trace game.jsonl"), tmp_path)
    assert '"finished"' in done.stdout and (tmp_path / "game.jsonl").is_file()
    with serving(command("chaincatch replay game.jsonl"), tmp_path, "replay") as wait_for:
        assert "<html" in page(wait_for(r"http://127\.0\.0\.1:\d+/", 60)).lower()
    run(command("chaincatch simulate --mcap game.mcap"), tmp_path)
    assert (tmp_path / "game.mcap").stat().st_size > 0


def test_play_with_its_monitor_page(tmp_path: Path) -> None:
    with serving(command("chaincatch play --agents 20 --monitor"), tmp_path, "play") as wait_for:
        url = wait_for(r"http://127\.0\.0\.1:\d+/", 90)
        assert "<html" in page(url).lower()


def test_a_game_followed_in_a_terminal(tmp_path: Path) -> None:
    """The block's `play --listen ... &` gives the monitor its game (the port made free:
    tests run side by side)."""
    endpoint = "tcp/127.0.0.1:7447"
    game_line = command("chaincatch play --agents 20 --rate 5 --listen")
    monitor_line = command("chaincatch monitor --terminal --connect")
    assert game_line.endswith("&") and endpoint in game_line and endpoint in monitor_line
    mine = f"tcp/127.0.0.1:{free_port()}"
    with serving(game_line.replace(endpoint, mine), tmp_path, "game") as game:
        game(re.escape(f"on {mine}"), 60)
        with serving(monitor_line.replace(endpoint, mine), tmp_path, "monitor") as monitor:
            monitor(r"cycle \d+/3000\s+20 agents", 60)


def test_the_experiment_as_the_readme_shrinks_it(tmp_path: Path) -> None:
    line = command("chaincatch experiment --out runs/paper")
    assert f"same `experiment` with `{SMALL_EXPERIMENT[:30]}" in README.replace("\n", " ")
    assert " ".join(SMALL_EXPERIMENT.split()) in " ".join(README.split()).replace("` `", " ")
    run(f"{line} {SMALL_EXPERIMENT} --quiet", tmp_path, timeout=180)
    assert list((tmp_path / "runs" / "paper").iterdir())


def test_a_plugin_explained_and_checked_as_docs_research_shows(tmp_path: Path) -> None:
    write_shy(tmp_path)
    run(command("chaincatch simulate --escapee shy.py:shy"), tmp_path)
    assert (tmp_path / "g.jsonl").is_file()
    run(command("chaincatch check-strategy shy.py:shy"), tmp_path)
    shown = RESEARCH.split("$ chaincatch check-strategy shy.py:shy --role escapee\n", 1)[1]
    shown = shown.split("```", 1)[0]
    out = run("chaincatch check-strategy shy.py:shy --role escapee", tmp_path).stdout
    counts = re.compile(r"^  ok .*$", re.MULTILINE)
    assert counts.findall(out) == counts.findall(shown)  # 2151 it said, 4301 it counts


def test_play_through_the_emulated_radio_ends_without_alarm(tmp_path: Path) -> None:
    done = run(command("chaincatch play --hardware emulated"), tmp_path, timeout=240)
    assert "hardware:" in done.stderr and "stand still" not in done.stderr


def test_every_command_of_the_block_is_run() -> None:
    starts = [
        "chaincatch simulate --agents 30",
        "chaincatch simulate --json --trace game.jsonl",
        "chaincatch play --agents 20 --monitor",
        "chaincatch replay game.jsonl",
        "chaincatch simulate --mcap game.mcap",
        "chaincatch play --agents 20 --rate 5 --listen",
        "chaincatch monitor --terminal --connect",
        "chaincatch experiment --out runs/paper",
        "chaincatch simulate --escapee shy.py:shy",
        "chaincatch check-strategy shy.py:shy",
        "chaincatch play --hardware emulated",
    ]
    assert sorted(block()) == sorted(command(start) for start in starts)


def test_deploy_mds_dry_run_is_what_launch_prints() -> None:
    """docs/deploy.md's `launch --dry-run` of the lab, its lines as launch prints them (the
    lab's credentials are not in the checkout: the missing one named, exit code 2)."""
    doc = (ROOT / "docs" / "deploy.md").read_text(encoding="utf-8")
    shown = doc.split("$ chaincatch launch deploy/lab.toml --host base --dry-run\n", 1)[1]
    shown_lines = shown.split("$ echo $?", 1)[0].strip().splitlines()
    done = run_cli("launch", "deploy/lab.toml", "--host", "base", "--dry-run", timeout=60, cwd=ROOT)
    assert done.returncode == 2 and "$ echo $?\n2\n" in doc
    real = [line.replace(sys.executable, ".../python") for line in done.stdout.splitlines()]
    real += done.stderr.splitlines()
    assert len(real) == len(shown_lines), (real, shown_lines)
    for mine, said in zip(real, shown_lines, strict=True):
        head, _, tail = said.partition(" ... ")
        assert mine.startswith(head) and mine.endswith(tail), (mine, said)
