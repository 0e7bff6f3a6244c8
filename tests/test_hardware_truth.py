"""`play --hardware emulated` with drifting Fire Birds and a perfect camera (real processes).

`play_with_emulated_radio(..., hardware=HardwareOptions(truth=True))` starts the emulated
radio on the game's network once the game has its id: it publishes its robots' true poses,
which the test relays as the camera's (a perfect camera). The coordinator, the agents, the
gateway and the radio are processes; the game is `simulate`'s, and every drifting robot ends
on its game cell.
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from pathlib import Path

import pytest
from camera_cases import pose_errors
from process_cases import run_cli
from test_hardware_faults import NAMES
from test_strays_camera import DRIFT, firebirds_toml, perfect_camera

from chaincatch.coordinator.rules import Cycle
from chaincatch.deploy.hardware_play import HardwareOptions, play_with_emulated_radio
from chaincatch.deploy.play import AgentProcesses
from chaincatch.protocol.params import make_params

pytestmark = pytest.mark.integration

PARAMS = make_params(agents=4, width=20, height=20, seed=4, max_steps=24, chain="random")


def test_play_hardware_emulated_with_the_radios_truth_as_the_camera(tmp_path: Path) -> None:
    robots = tmp_path / "robots.toml"
    robots.write_text(firebirds_toml(), encoding="utf-8")
    hardware = HardwareOptions(
        truth=True,
        emulator_argv=("--drift", DRIFT, "--seed", "2", "--truth-every", "0.05"),
        # the gateway's own --camera-lag (0.1 s): it tells a late frame by the time it was
        # taken (the radio's), so the lag covers the relay's quickest delay, a few ms, not a
        # loaded machine's worst; a cycle's moves wait up to 2 s for a frame at rest (the
        # drain after game over waits for one of every robot, whatever this says)
        gateway_argv=("--camera-look", "2"),
        log_dir=str(tmp_path),
    )
    cycles: list[Cycle] = []
    with ExitStack() as stack:
        relayed: list[list[int]] = []

        def camera_up(game: str, endpoint: str, agents: AgentProcesses) -> None:
            relayed.append(stack.enter_context(perfect_camera(endpoint, game)))

        outcome, codes = play_with_emulated_radio(
            PARAMS,
            on_cycle=cycles.append,
            robots_file=str(robots),
            hardware=hardware,
            on_ready=camera_up,
        )
    assert set(codes.values()) == {0}, codes
    assert relayed and relayed[0][0] > 0  # the radio's truth came, and was the camera's
    simulated = run_cli(
        "simulate", "--agents", "4", "--width", "20", "--height", "20", "--seed", "4",
        "--max-steps", "24", "--chain", "random", "--json", timeout=120, check=True,
    )  # fmt: skip
    assert outcome.result == json.loads(simulated.stdout)
    final = cycles[-1].state.positions.tolist()
    errors = pose_errors(final, (tmp_path / "emulate-radio.log").read_text(), NAMES)
    off = {name: axis for name, (_, axis) in errors.items()}
    print(f"\nplay --hardware emulated, a perfect camera: worst distance along an axis {off}")
    gateway_log = (tmp_path / "gateway.log").read_text()
    assert all(d <= 0.5 for d in off.values()), (off, gateway_log[-3000:])
    strays = gateway_log.splitlines()[-1]
    assert strays.startswith("strays:") and "0 corrective move(s) {}, 0 heading" not in strays
