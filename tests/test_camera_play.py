"""`chaincatch play --hardware emulated --drift F [--camera synthetic]`, as a user runs it.

Real processes: `play` itself (coordinator and agents), the emulated radio with three stock
Fire Birds 10 to 20 % off their calibration (`--drift 0.2`), the gateway and, with
`--camera synthetic`, `chaincatch camera` filming the radio's true poses through the
renderer (rough frames). The game is `simulate`'s either way (the trace but for the step
lines' "observed", which only a game with a camera has); without the camera the robots end
off their cells, with it every one ends on its game cell; a camera killed mid-game is a
warning and the game goes on to its end.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from camera_cases import pose_errors, said_of
from process_cases import expected_trace, one_error_line, run_cli, wait_for
from test_bad_input import GUARD
from test_hardware_faults import final_positions

from chaincatch.deploy.hardware_play import camera_frame_size, robots_toml
from chaincatch.deploy.processes import chaincatch_argv, spawn
from chaincatch.gateway.config import load_radio_config

# three robots on 16 x 16: a game that is not over before its 12 cycles
GAME = ["--agents", "3", "--width", "16", "--height", "16", "--max-steps", "12", "--seed", "3",
        "--chain", "random"]  # fmt: skip
NAMES = ("robot-0", "robot-1", "robot-2")


def test_the_written_robot_file_has_fire_birds_with_markers_and_the_frames_fit_the_arena(
    tmp_path: Path,
) -> None:
    path = tmp_path / "robots.toml"
    path.write_text(robots_toml(NAMES, firebirds=True, markers=True), encoding="utf-8")
    robots = load_radio_config(str(path)).robots
    assert [(r.driver, r.marker) for r in robots] == [("firebird", m) for m in (4, 5, 6)]
    assert {r.calibration.speed_cm_s for r in robots} == {60.0}
    path.write_text(robots_toml(NAMES), encoding="utf-8")
    assert [(r.driver, r.marker) for r in load_radio_config(str(path)).robots] == [
        ("grid", None)
    ] * 3
    for width, height in ((16, 16), (8, 30), (40, 9)):
        w, h = camera_frame_size(width, height)
        # the renderer fills 94 % of the frame with the arena and 0.8 cell round it
        assert min(0.94 * w / (width + 1.6), 0.94 * h / (height + 1.6)) >= 64
        assert w % 16 == h % 16 == 0
    assert max(camera_frame_size(75, 75)) == 3840  # beyond: warned, the camera may miss some


@pytest.mark.process
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--camera", "synthetic"], "--camera is for the emulated radio's robots: add --hardware"),
        (["--drift", "0.2"], "--drift is for the emulated radio's robots: add --hardware"),
        (["--hardware", "emulated", "--drift", "1.5"], "--drift 1.5: give a fraction from 0"),
        (["--hardware", "emulated", "--drift", "0.1", "--firmware", "{d}/x.elf"], "give one"),
        (["--hardware", "emulated", "--camera", "synthetic", "--agents", "47"], "at most 46"),
    ],
)
def test_bad_camera_and_drift_options_are_one_line_and_exit_2(
    tmp_path: Path, argv: list[str], needle: str
) -> None:
    (tmp_path / "sitecustomize.py").write_text(GUARD)  # a Zenoh session exits 99
    (tmp_path / "x.elf").write_bytes(b"\x7fELF")
    (tmp_path / "gridbot-sim").write_bytes(b"")
    run = run_cli(
        "play", *(a.format(d=tmp_path) for a in argv), timeout=60, stdin=subprocess.DEVNULL,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )  # fmt: skip
    assert run.returncode == 2, run.stderr[-2000:]
    one_error_line(run.stderr, needle)


# --- whole games ----------------------------------------------------------------------------


def play_args(tmp: Path, *extra: str) -> list[str]:
    return [
        "play", "--hardware", "emulated", "--drift", "0.2", *GAME, *extra,
        "--trace", str(tmp / "trace.jsonl"), "--agent-logs", str(tmp / "logs"),
    ]  # fmt: skip


def same_game_as_simulate(tmp: Path) -> list[dict[str, Any] | None]:
    """The trace is simulate's but for "observed"; the step lines' "observed"."""
    simulated = expected_trace(tmp, *GAME).read_text().splitlines()
    lines = [json.loads(line) for line in (tmp / "trace.jsonl").read_text().splitlines()]
    observed = [line.pop("observed", None) for line in lines if line["type"] == "step"]
    assert lines == [json.loads(line) for line in simulated]
    return observed


def errors_at_the_end(tmp: Path) -> dict[str, tuple[float, float]]:
    """`pose_errors` of the game played in `tmp` (its trace and its radio's log)."""
    radio_log = (tmp / "logs" / "emulate-radio.log").read_text()
    return pose_errors(final_positions(tmp / "trace.jsonl"), radio_log, NAMES)


def report(what: str, errors: dict[str, tuple[float, float]], seconds: float) -> None:
    print(f"\n{what}: {said_of(errors)}; play took {seconds:.1f} s")


def played(tmp: Path, *extra: str) -> tuple[subprocess.CompletedProcess[str], float]:
    began = time.monotonic()
    run = run_cli(*play_args(tmp, *extra), timeout=240, stdin=subprocess.DEVNULL)
    return run, time.monotonic() - began


@pytest.mark.integration
def test_drifting_fire_birds_end_off_their_cells_without_a_camera(tmp_path: Path) -> None:
    run, seconds = played(tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    assert not any(same_game_as_simulate(tmp_path))  # no camera: nothing observed
    errors = errors_at_the_end(tmp_path)
    report("without the camera", errors, seconds)
    assert max(a for _, a in errors.values()) > 0.5, errors  # a robot is off its cell


@pytest.mark.integration
@pytest.mark.parametrize("secure", [(), ("--secure",)], ids=["plain", "secure"])
def test_the_synthetic_camera_brings_every_drifting_fire_bird_back_to_its_cell(
    tmp_path: Path, secure: tuple[str, ...]
) -> None:
    """Under `--secure` too: the radio's truth, the camera's poses and the gateway's moves
    each cross the router's rules with the part's own credential."""
    if secure:
        pytest.importorskip("cryptography", reason="--secure needs the 'secure' extra")
    run, seconds = played(tmp_path, "--camera", "synthetic", *secure)
    assert run.returncode == 0, run.stderr[-3000:]
    observed = [seen for seen in same_game_as_simulate(tmp_path) if seen]
    assert len(observed) > 6, observed  # the trace says where the camera saw the robots
    errors = errors_at_the_end(tmp_path)
    report("with the synthetic camera", errors, seconds)
    gateway_log = (tmp_path / "logs" / "gateway.log").read_text()
    assert all(a <= 0.5 for _, a in errors.values()), (errors, gateway_log[-3000:])  # on its cell
    strays = gateway_log.splitlines()[-1]
    assert strays.startswith("strays:") and "0 corrective move(s) {}" not in strays, strays


def camera_pid(parent: int) -> int | None:
    """The `chaincatch camera` process that `parent` started, if it runs."""
    for entry in Path("/proc").iterdir():
        try:
            stat = (entry / "stat").read_text()
            argv = (entry / "cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError):
            continue
        ppid = int(stat.rpartition(")")[2].split()[1])
        if ppid == parent and argv[2:4] == [b"chaincatch", b"camera"]:
            return int(entry.name)
    return None


def observed_steps(trace: Path) -> int:
    if not trace.exists():
        return 0
    return trace.read_text().count('"observed"')


@pytest.mark.integration
def test_a_camera_killed_mid_game_is_a_warning_and_the_game_goes_on(tmp_path: Path) -> None:
    argv = chaincatch_argv(*play_args(tmp_path, "--camera", "synthetic"))
    play = spawn(argv, tmp_path / "play.log")

    def camera_seen() -> int | None:
        if observed_steps(tmp_path / "trace.jsonl") < 2:  # the camera has not been seen yet
            return None
        return camera_pid(play.pid)

    def awaited() -> str:
        return f"the camera, seen in the trace ({(tmp_path / 'play.log').read_text()[-3000:]})"

    try:
        pid = wait_for(camera_seen, awaited, 120, every=0.05, while_running=play)
        os.kill(pid, signal.SIGKILL)
        assert play.wait(timeout=180) == 0, (tmp_path / "play.log").read_text()[-3000:]
    finally:
        if play.poll() is None:
            play.kill()
            play.wait()
    said = (tmp_path / "play.log").read_text()
    assert "the camera stopped mid-game (exit code -9" in said, said[-3000:]
    assert "the game goes on, its robots followed as without a camera" in said
    observed = same_game_as_simulate(tmp_path)  # played to its end, simulate's game
    frames = [seen["frame"] for seen in observed if seen]
    assert frames == sorted(set(frames)), frames  # each frame once: a dead camera's not again
    assert observed[-1] is None, observed  # the last cycles were not seen
    gateway = (tmp_path / "logs" / "gateway.log").read_text()
    assert "the camera sent no frame for" in gateway, gateway[-3000:]
