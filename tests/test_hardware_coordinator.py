"""`chaincatch coordinator --hardware` with the parts as separate processes, as on several
machines: emulated radio, gateway, coordinator and agents, over Zenoh on 127.0.0.1."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from process_cases import expected_game

from chaincatch.deploy.hardware_play import read_url, robots_toml
from chaincatch.deploy.processes import Process, chaincatch_argv, free_port, spawn, stop

pytestmark = pytest.mark.integration

GAME = ["--agents", "4", "--width", "20", "--height", "20", "--seed", "5"]
NAMES = [f"robot-{i}" for i in range(4)]


def test_a_coordinator_in_hardware_mode_waits_for_the_robots_and_plays_simulates_game(
    tmp_path: Path,
) -> None:
    robots = tmp_path / "robots.toml"
    robots.write_text(robots_toml(NAMES))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--game", "hw", "--connect", endpoint]
    procs: list[Process] = []
    try:
        radio = spawn(
            chaincatch_argv("emulate-radio", "--robots", str(robots), "--tcp", "0"),
            tmp_path / "radio.log",
            stdout=subprocess.PIPE,
        )
        procs.append(radio)
        url = read_url(radio, 60)
        coordinator = subprocess.Popen(
            chaincatch_argv(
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
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        procs.append(coordinator)
        gateway = chaincatch_argv("gateway", "--port", url, "--robots", str(robots), *common)
        procs.append(spawn(gateway, tmp_path / "gateway.log"))
        for name in NAMES:
            agent = chaincatch_argv("agent", "--robot", name, *common)
            procs.append(spawn(agent, tmp_path / f"{name}.log"))
        out, err = coordinator.communicate(timeout=240)
    finally:
        codes = [stop(p) for p in reversed(procs)]
        for p in procs:
            for pipe in (p.stdout, p.stderr):
                if pipe is not None:
                    pipe.close()
    assert coordinator.returncode == 0, err.decode()[-2000:]
    assert all(code == 0 for code in codes[:-1] if code is not None), codes
    simulated = expected_game(tmp_path, *GAME)
    assert json.loads(out) == json.loads(simulated.result)
    assert (tmp_path / "hw.jsonl").read_bytes() == simulated.trace.read_bytes()
    steps = json.loads(out)["steps"]
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in err.decode()
