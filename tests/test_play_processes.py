"""`chaincatch play` as real processes on 127.0.0.1: the same game as `simulate`, byte for byte.

Few, real integration tests (habit 14): the command runs as users run it, its exit code is
checked, and its trace and `--json` result must equal simulate's for the same options.
"""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from process_cases import (
    expected_trace,
    game_id,
    interrupt_after_steps,
    run_cli,
    same_game_as_simulate,
    started,
)

from chaincatch.deploy.processes import chaincatch_argv

pytestmark = pytest.mark.integration


CASES = [
    ["--agents", "6", "--seed", "1", "--max-steps", "150"],
    ["--agents", "5", "--seed", "2", "--escapee", "naive", "--chain", "variance",
     "--catch-by", "any", "--max-steps", "120", "--width", "30", "--height", "30"],
    ["--agents", "8", "--seed", "3", "--escapee", "k-circle-rotation", "--max-steps", "100"],
    ["--agents", "4", "--seed", "4", "--escapee", "random", "--chain", "random",
     "--max-steps", "80"],
    ["--agents", "6", "--seed", "5", "--escapee", "sliding-slope", "--literal",
     "--max-steps", "100"],
]  # fmt: skip


@pytest.mark.parametrize("game", CASES, ids=game_id)
def test_play_writes_the_trace_and_result_of_simulate(tmp_path: Path, game: list[str]) -> None:
    played = run_cli("play", *game, "--json", "--trace", str(tmp_path / "play.jsonl"))
    same_game_as_simulate(played, tmp_path / "play.jsonl", *game)


def test_play_stops_cleanly_on_sigint(tmp_path: Path) -> None:
    trace = tmp_path / "play.jsonl"
    code, out, err = interrupt_after_steps(
        chaincatch_argv(
            "play", "--agents", "4", "--max-steps", "3000", "--json", "--trace", str(trace)
        ),
        trace,
    )
    assert code == 0, err
    result = json.loads(out)
    assert result["finished"] is False
    assert "stopped at cycle" in err
    assert trace.read_text().splitlines()[-1].startswith('{"type":"result"')


@pytest.mark.skipif(os.environ.get("CHAINCATCH_SKIP_SLOW") == "1", reason="slow test skipped")
def test_play_runs_100_agents_on_this_machine(tmp_path: Path) -> None:
    game = ["--agents", "100", "--seed", "7", "--max-steps", "30"]
    played = run_cli("play", *game, "--json", "--trace", str(tmp_path / "p.jsonl"), timeout=400)
    assert played.returncode == 0, played.stderr[-2000:]
    assert (tmp_path / "p.jsonl").read_bytes() == expected_trace(tmp_path, *game).read_bytes()


def test_play_with_monitor_serves_the_game_until_sigint() -> None:
    import urllib.request

    argv = ["play", "--agents", "4", "--seed", "2", "--max-steps", "60", "--monitor", "--json"]
    with started(*argv) as proc:
        assert proc.stderr is not None
        url = ""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if "monitor on " in line:
                url = line.split("monitor on ", 1)[1].strip()
            if "stays open" in line:
                break
        assert url.startswith("http://127.0.0.1:")
        with urllib.request.urlopen(url + "api/games", timeout=10) as response:
            games = json.loads(response.read())["games"]
        assert len(games) == 1 and games[0]["over"] and games[0]["step"] == 60
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err[-3000:]  # once -6: aborted with a session still open
    assert json.loads(out)["agents"] == 4
