"""`chaincatch play --hardware emulated` as users run it: coordinator, agents, gateway, radio.

Real processes on 127.0.0.1 (multicast off), exit codes checked: with no faults the trace
and the `--json` result are simulate's, byte for byte, and SIGINT stops the whole set.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap_cases import check_against_trace, on, read_mcap, trace_lines
from process_cases import game_id, interrupt_after_steps, run_cli, same_game_as_simulate

from chaincatch.deploy.processes import chaincatch_argv

pytestmark = pytest.mark.integration

CASES = [
    ["--agents", "5", "--width", "20", "--height", "20", "--seed", "3"],
    ["--agents", "4", "--width", "20", "--height", "20", "--seed", "2", "--escapee", "naive",
     "--chain", "variance", "--max-steps", "60"],
]  # fmt: skip


@pytest.mark.parametrize("game", CASES, ids=game_id)
def test_a_hardware_game_is_the_game_simulate_plays(tmp_path: Path, game: list[str]) -> None:
    mcap = tmp_path / "hw.mcap"
    played = run_cli(
        "play",
        "--hardware",
        "emulated",
        *game,
        "--json",
        "--trace",
        str(tmp_path / "hw.jsonl"),
        "--mcap",
        str(mcap),
    )
    same_game_as_simulate(played, tmp_path / "hw.jsonl", *game)
    assert json.loads(played.stdout)["finished"]
    barrier = next(line for line in played.stderr.splitlines() if line.startswith("hardware:"))
    steps = json.loads(played.stdout)["steps"]
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in barrier
    assert "failed moves {}, missing results {}" in barrier
    # the recording has every cycle and, from the gateway's reports, each robot's link health
    check_against_trace(read_mcap(mcap), trace_lines(tmp_path / "hw.jsonl"))
    last = on(read_mcap(mcap), "/robots")[-1]["robots"]
    assert all(isinstance(robot["link_health"], dict) for robot in last), last


def test_sigint_stops_a_hardware_game_and_every_process_it_started(tmp_path: Path) -> None:
    trace = tmp_path / "hw.jsonl"
    logs = tmp_path / "agents"
    code, out, err = interrupt_after_steps(
        chaincatch_argv(
            "play",
            "--hardware",
            "emulated",
            "--agents",
            "4",
            "--max-steps",
            "3000",
            "--json",
            "--trace",
            str(trace),
            "--agent-logs",
            str(logs),
        ),
        trace,
    )
    assert code == 0, err
    assert "stopped at cycle" in err
    assert json.loads(out)["finished"] is False


def test_more_robots_than_a_gateway_drives_is_a_clear_error_before_any_process() -> None:
    done = run_cli("play", "--hardware", "emulated", "--agents", "1001", timeout=60)
    assert done.returncode == 2, done.stderr
    assert "1001 robots; a game's one gateway drives at most 1000" in done.stderr
    assert "chaincatch play: game" not in done.stderr  # no coordinator, agent or gateway began
