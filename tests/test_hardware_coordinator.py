"""`chaincatch coordinator --hardware` with the parts as separate processes, as on several
machines: emulated radio, gateway, coordinator and agents, over Zenoh on 127.0.0.1."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from chaincatch.coordinator.play import free_port
from chaincatch.gateway.hardware_play import read_url, robots_toml, stop_process

pytestmark = pytest.mark.integration

CLI = [sys.executable, "-m", "chaincatch"]
GAME = ["--agents", "4", "--width", "20", "--height", "20", "--seed", "5"]
NAMES = [f"robot-{i}" for i in range(4)]


def test_a_coordinator_in_hardware_mode_waits_for_the_robots_and_plays_simulates_game(
    tmp_path: Path,
) -> None:
    robots = tmp_path / "robots.toml"
    robots.write_text(robots_toml(NAMES))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--game", "hw", "--connect", endpoint]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        radio = subprocess.Popen(
            [*CLI, "emulate-radio", "--robots", str(robots), "--tcp", "0"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
        )
        procs.append(radio)
        url = read_url(radio, 60)
        coordinator = subprocess.Popen(
            [
                *CLI,
                "coordinator",
                *GAME,
                "--game",
                "hw",
                "--listen",
                endpoint,
                "--hardware",
                "--json",
                "--trace",
                str(tmp_path / "hw.jsonl"),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        procs.append(coordinator)
        gateway = subprocess.Popen(
            [*CLI, "gateway", "--port", url, "--robots", str(robots), *common],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        procs.append(gateway)
        for name in NAMES:
            procs.append(
                subprocess.Popen(
                    [*CLI, "agent", "--robot", name, *common],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        out, err = coordinator.communicate(timeout=240)
    finally:
        codes = [stop_process(p) for p in reversed(procs)]
        for p in procs:
            for pipe in (p.stdout, p.stderr):
                if pipe is not None:
                    pipe.close()
    assert coordinator.returncode == 0, err.decode()[-2000:]
    assert all(code == 0 for code in codes[:-1] if code is not None), codes
    simulated = subprocess.run(
        [*CLI, "simulate", *GAME, "--json", "--trace", str(tmp_path / "sim.jsonl")],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    )
    assert json.loads(out) == json.loads(simulated.stdout)
    assert (tmp_path / "hw.jsonl").read_bytes() == (tmp_path / "sim.jsonl").read_bytes()
    steps = json.loads(out)["steps"]
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in err.decode()
