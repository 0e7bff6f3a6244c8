"""Drifting Fire Birds brought back by a perfect camera (real processes, a real router).

Every part is its own process on 127.0.0.1, clients of one `chaincatch router`: the emulated
radio with four stock Fire Birds whose true speed and turn rate are off their calibration
(`emulate-radio --drift`), publishing their true poses (`--truth`); `chaincatch gateway`;
`chaincatch coordinator --hardware` and four agents. The test itself is the camera: a relay
that publishes the emulator's truth as `camera/poses` (a perfect camera).

Without the camera the robots drift off their cells; with it every robot ends within half a
cell of its game cell (on it), and the game is `simulate`'s either way: the trace is
simulate's but for the step lines' optional "observed" (where the camera saw the robots),
which the coordinator writes when a camera is there.
"""

from __future__ import annotations

import json
import queue
import re
import signal
import subprocess
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from camera_cases import pose_errors, said_of
from process_cases import expected_trace
from test_hardware_faults import NAMES, Lab, final_positions

from chaincatch.deploy.hardware_play import read_url
from chaincatch.deploy.processes import Process, chaincatch_argv, free_port, spawn
from chaincatch.protocol import keys
from chaincatch.protocol.transport import Inbox, Received, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

GAME = ["--agents", "4", "--seed", "3", "--width", "20", "--height", "20",
        "--max-steps", "30", "--chain", "random"]  # fmt: skip
DRIFT = "0.2"  # each robot's speed and turn rate are 10 to 20 % off its calibration


def firebirds_toml() -> str:
    """Four stock Fire Birds, quick enough for a test: a cell in 0.05 s, 45° in 0.0625 s."""
    lines = ["[radio]", 'frames = "series1"', "baud = 115200", "status_timeout_s = 0.5", ""]
    for i, name in enumerate(NAMES):
        lines += [f'[robots."{name}"]', 'driver = "firebird"', f"address16 = {i + 1}",
                  f'[robots."{name}".calibration]', "cell_cm = 3.0", "speed_cm_s = 60.0",
                  "turn_deg_s = 720.0", "settle_s = 0.02", "tolerance_s = 0.5", ""]  # fmt: skip
    return "\n".join(lines)


class DriftLab(Lab):
    """`test_hardware_faults`' lab with drifting Fire Birds whose radio tells the truth."""

    def __init__(self, tmp: Path, game: str) -> None:
        super().__init__(tmp, game)
        self.robots.write_text(firebirds_toml(), encoding="utf-8")

    def radio(self) -> Process:
        argv = ["emulate-radio", "--robots", str(self.robots), "--tcp", "0", "--drift", DRIFT,
                "--seed", "7", "--truth", "--truth-every", "0.05", "--game", self.game,
                "--connect", self.endpoint]  # fmt: skip
        radio = spawn(chaincatch_argv(*argv), self.log("radio"), stdout=subprocess.PIPE)
        self.procs.append(radio)
        self.url = read_url(radio, 60)
        return radio

    def play(self) -> tuple[Process, Process, Process]:
        radio = self.radio()
        coordinator = self.start(
            "coordinator", "coordinator", *GAME, "--game", self.game, "--connect",
            self.endpoint, "--hardware", "--trace", str(self.trace),
        )  # fmt: skip
        gateway = self.start(
            "gateway", "gateway", "--port", self.url, "--robots", str(self.robots),
            "--game", self.game, "--connect", self.endpoint, "--verbose",
            "--camera-lag", "0.02", "--camera-look", "2",
        )  # fmt: skip
        self.agents()
        return radio, coordinator, gateway


@contextmanager
def perfect_camera(endpoint: str, game: str) -> Iterator[list[int]]:
    """The emulator's true poses published as the camera's; the frames relayed so far."""
    config = build_config(ZenohOptions(mode="client", connect=(endpoint,)))
    relayed, stop = [0], threading.Event()
    with ZenohTransport.open(config, retry_for=10) as transport:
        inbox: Inbox = queue.SimpleQueue()
        transport.subscribe(keys.emulator_truth(game), inbox)

        def relay() -> None:
            while not stop.is_set():
                event = next_event(inbox, 0.1)
                if isinstance(event, Received):
                    transport.publish(keys.camera_poses(game), event.payload)
                    relayed[0] += 1

        thread = threading.Thread(target=relay, daemon=True)
        thread.start()
        try:
            yield relayed
        finally:
            stop.set()
            thread.join(5)


def play(tmp: Path, camera: bool) -> tuple[dict[str, tuple[float, float]], str]:
    """One game: each robot's final pose error and the gateway's strays line."""
    lab = DriftLab(tmp, f"drift-{'camera' if camera else 'blind'}-{free_port()}")
    try:
        lab.router()
        with perfect_camera(lab.endpoint, lab.game) if camera else _nothing() as relayed:
            radio, coordinator, gateway = lab.play()
            assert coordinator.wait(120) == 0, lab.log("coordinator").read_text()[-3000:]
            assert gateway.wait(60) == 0, lab.log("gateway").read_text()[-3000:]
            radio.send_signal(signal.SIGINT)
            assert radio.wait(10) == 0
        assert bool(relayed[0]) == camera
    finally:
        lab.close()
    expected = expected_trace(tmp, *GAME)
    lines = [json.loads(line) for line in lab.trace.read_text().splitlines()]
    observed = [line.pop("observed", None) for line in lines]
    assert lines == [json.loads(line) for line in expected.read_text().splitlines()]
    steps = [seen for seen, line in zip(observed, lines, strict=True) if line["type"] == "step"]
    # the trace records where the camera saw the robots (an optional key: simulate's lacks it)
    assert all(steps) if camera else not any(observed), observed[:3]
    strays = re.findall(r"^strays: .*$", lab.log("gateway").read_text(), re.M)
    radio_log = lab.log("radio").read_text()
    return pose_errors(final_positions(lab.trace), radio_log, NAMES), strays[-1]


@contextmanager
def _nothing() -> Iterator[list[int]]:
    yield [0]


def report(what: str, errors: dict[str, tuple[float, float]], strays: str) -> None:
    print(f"\n{what}: {said_of(errors)}; {strays}")


def test_drifting_firebirds_drift_off_their_cells_without_a_camera(tmp_path: Path) -> None:
    errors, strays = play(tmp_path, camera=False)
    report("without the camera", errors, strays)
    assert max(a for _, a in errors.values()) > 0.5, errors  # a robot is off its cell
    assert strays.startswith("strays: 0 found off"), strays  # a Fire Bird cannot say


def test_a_perfect_camera_brings_every_drifting_firebird_back_to_its_cell(
    tmp_path: Path,
) -> None:
    errors, strays = play(tmp_path, camera=True)
    report("with a perfect camera", errors, strays)
    assert all(a <= 0.5 for _, a in errors.values()), errors  # each on its game cell
    assert not strays.startswith("strays: 0 found off"), strays
