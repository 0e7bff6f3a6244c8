"""`chaincatch launch` of a deployment that names its robots' radio (`[gateway]`, here an
emulated one): router, emulated radio, gateway, coordinator in hardware mode and agents, each
a real process over Zenoh on 127.0.0.1, and the game is the one `simulate` plays."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from process_cases import expected_game, run_cli

from chaincatch.deploy.hardware_play import robots_toml
from chaincatch.deploy.processes import chaincatch_argv, free_port

pytestmark = pytest.mark.integration

NAMES = [f"robot-{i}" for i in range(4)]
GAME = {"seed": 5, "width": 20, "height": 20}


def deployment(tmp: Path, endpoint: str) -> Path:
    connect = f'connect = ["{endpoint}"]'
    lines = [
        "[game]",
        'id = "launch-hw"',
        *(f"{key} = {value}" for key, value in GAME.items()),
        "[router]",
        'host = "here"',
        f'listen = ["{endpoint}"]',
        "[coordinator]",
        'host = "here"',
        connect,
        f'trace = "{tmp / "launch.jsonl"}"',
        "json = true",
        "[gateway]",
        'host = "here"',
        connect,
        'port = "emulated"',
        'robots = "robots.toml"',
    ]
    for name in NAMES:
        lines += ["[[robots]]", f'name = "{name}"', 'host = "here"', connect]
    (tmp / "robots.toml").write_text(robots_toml(NAMES), encoding="utf-8")
    path = tmp / "deployment.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def stop_router(plan: Path) -> None:
    """`launch --stop`: the router a launch leaves running for the next game."""
    subprocess.run(chaincatch_argv("launch", str(plan), "--stop"), check=True, timeout=60)


def launch_one_game(plan: Path) -> subprocess.CompletedProcess[str]:
    """`launch --host here` of a one-host deployment, then its router stopped."""
    try:
        return run_cli("launch", str(plan), "--host", "here", timeout=300)
    finally:
        stop_router(plan)


def test_a_deployment_with_an_emulated_radio_plays_simulates_game_through_the_gateway(
    tmp_path: Path,
) -> None:
    plan = deployment(tmp_path, f"tcp/127.0.0.1:{free_port()}")
    launched = launch_one_game(plan)
    assert launched.returncode == 0, launched.stderr[-3000:]
    options = [f"--{key}={value}" for key, value in GAME.items()]
    simulated = expected_game(tmp_path, "--agents", "4", *options)
    assert json.loads(launched.stdout) == json.loads(simulated.result)
    assert (tmp_path / "launch.1.jsonl").read_bytes() == simulated.trace.read_bytes()
    steps = json.loads(launched.stdout)["steps"]
    # the coordinator waited for the gateway's report of every cycle
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in launched.stderr
    assert "gateway: game launch-hw" in launched.stderr  # the gateway's own summary line
