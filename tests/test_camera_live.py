"""The camera's live loop: in memory, its faults (no arena, a robot's marker missing for a
second, a camera that stops) are warnings and it goes on; then as real processes over a
real `chaincatch router`: `--source synthetic` films the true poses this test publishes on
emulator/truth, and a camera waits for a recording that is not there yet, reads it, ends."""

from __future__ import annotations

import logging
import math
import queue
import shutil
import time
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

import cv2
import numpy as np
import pytest
from camera_cases import HEIGHT, WIDTH, markers_of, names_of, scatter
from process_cases import running, wait_for

from chaincatch.camera.detect import CameraSetup, Detector
from chaincatch.camera.live import LiveSettings, Tracker, run_live
from chaincatch.camera.sources import VideoSource
from chaincatch.camera.synthetic import CLEAN, Renderer, Truth
from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol import keys
from chaincatch.protocol.messages import CameraImage, ObservedPoses, RobotPose, decode, encode
from chaincatch.protocol.transport import Inbox, MemoryBus, Received, Stop, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

NAMES = names_of(4)


class Frames:
    """A source that gives these frames (None: no frame now), then stops the loop."""

    spec, is_file, ended, taken_at = "test-camera", False, False, None

    def __init__(self, frames: list[np.ndarray | None], inbox: Inbox) -> None:
        self.frames, self.inbox = list(frames), inbox

    def read(self) -> np.ndarray | None:
        if not self.frames:
            self.inbox.put(Stop())
            return None
        return self.frames.pop(0)

    def close(self) -> None:
        pass


class Clock:
    """A tenth of a second a reading: the loop's time, without waiting for it."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        self.now += 0.1
        return self.now


def test_no_arena_a_missing_marker_and_a_stopped_camera_are_warnings_and_it_goes_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    renderer = Renderer(WIDTH, HEIGHT, markers_of(NAMES), CLEAN, seed=1)
    truth = scatter(np.random.default_rng(1), NAMES, corners=False)
    without = {name: pose for name, pose in truth.items() if name != "robot-1"}
    full, missing = renderer.render(truth).image, renderer.render(without).image
    blank = np.full_like(full, 128)
    frames: list[np.ndarray | None] = (
        [full] * 3 + [blank] * 2 + [None] * 15 + [missing] * 10 + [full] * 3
    )
    bus, inbox, watch = MemoryBus(), queue.SimpleQueue(), queue.SimpleQueue()  # type: ignore[var-annotated]
    bus.transport().subscribe(keys.camera_poses("g"), watch)
    tracker = Tracker(Detector(CameraSetup(WIDTH, HEIGHT, markers_of(NAMES), lens=renderer.lens)))
    with caplog.at_level(logging.WARNING, "chaincatch.camera"):
        code = run_live(
            Frames(frames, inbox), tracker, bus.transport(), inbox, LiveSettings("g"), Clock()
        )
    assert code == 0
    poses = [
        decode(ObservedPoses, e.payload, "g")
        for e in iter(lambda: next_event(watch, 0), None)
        if isinstance(e, Received)
    ]
    assert [p.frame for p in poses] == list(range(18))  # every frame, and only frames
    seen_1 = [p.robots["robot-1"].seen for p in poses]
    assert seen_1 == [True] * 3 + [False] * 2 + [False] * 10 + [True] * 3
    assert all(p.robots["robot-0"].seen for p in poses[5:])  # the arena is back
    said = [r.getMessage() for r in caplog.records]
    hidden = "corner markers 0, 1, 2, 3 not seen: the last homography is used"
    assert said.count(hidden) == 1 and f"{hidden}: over" in said
    assert said.count("robot-1 not seen for 1 s or more") == 1
    assert "robot-1 not seen for 1 s or more: over" in said
    assert said.count("no frame from test-camera for 1 s: trying again") == 1
    assert "no frame from test-camera for 1 s: trying again: over" in said


# --- real processes over a real router ------------------------------------------------------


def robot_file(path: Path) -> Path:
    path.write_text(
        "".join(
            f'[robots.{n}]\ndriver = "grid"\naddress16 = "{i + 1:04x}"\nmarker = {m}\n'
            for i, (n, m) in enumerate(markers_of(NAMES).items())
        )
    )
    return path


def until(
    inbox: Inbox,
    done: Callable[[Received], bool],
    timeout: float,
    tick: Callable[[], None] = lambda: None,
) -> bool:
    """Read `inbox` until `done(sample)`, calling `tick` between reads; False at `timeout`."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        tick()
        event = next_event(inbox, 0.1)
        if isinstance(event, Received) and done(event):
            return True
    return False


def right_cells(poses: ObservedPoses, truth: dict[str, Truth]) -> bool:
    return all(
        poses.robots[n].seen and poses.robots[n].cell == (math.floor(t.x), math.floor(t.y))
        for n, t in truth.items()
    )


@pytest.mark.integration
def test_the_live_camera_films_the_true_poses_and_waits_for_a_recording(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    game = f"camera-{free_port()}"
    robots = robot_file(tmp_path / "robots.toml")
    arena = ["--robots", str(robots), "--width", str(WIDTH), "--height", str(HEIGHT)]
    net = ["--game", game, "--connect", endpoint]
    recording = tmp_path / "later.avi"
    truth = scatter(np.random.default_rng(7), NAMES, corners=False)
    truth_msg = encode(
        ObservedPoses(
            game, 0, 0.0, {n: RobotPose(True, t.x, t.y, t.heading, 1.0) for n, t in truth.items()}
        )
    )
    with ExitStack() as stack:
        stack.enter_context(
            running(chaincatch_argv("router", "--listen", endpoint), tmp_path / "router.log")
        )
        client = stack.enter_context(
            ZenohTransport.open(
                build_config(ZenohOptions(mode="client", connect=(endpoint,))), retry_for=10
            )
        )
        inbox: Inbox = queue.SimpleQueue()
        client.subscribe(keys.camera_poses(game), inbox)
        client.subscribe(keys.camera_image(game), inbox)
        synthetic = stack.enter_context(
            running(
                chaincatch_argv(
                    "camera",
                    "--source",
                    "synthetic",
                    *arena,
                    *net,
                    "--fps",
                    "20",
                    "--look",
                    "clean",
                ),
                tmp_path / "synthetic.log",
            )
        )
        waiting = stack.enter_context(
            running(
                chaincatch_argv("camera", "--source", str(recording), *arena, *net),
                tmp_path / "file.log",
            )
        )
        last_put = [0.0]

        def publish_truth() -> None:  # the emulated radio, ten times a second
            if time.monotonic() - last_put[0] > 0.1:
                client.publish(keys.emulator_truth(game), truth_msg)
                last_put[0] = time.monotonic()

        def poses_right(sample: Received) -> bool:
            return sample.key == keys.camera_poses(game) and right_cells(
                decode(ObservedPoses, sample.payload, game), truth
            )

        assert until(inbox, poses_right, 30, publish_truth), (
            tmp_path / "synthetic.log"
        ).read_text()

        def an_image(sample: Received) -> bool:
            if sample.key != keys.camera_image(game):
                return False
            jpeg = decode(CameraImage, sample.payload, game).jpeg
            return cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR) is not None

        assert until(inbox, an_image, 10, publish_truth)
        # the recording is not there yet: the second camera says so and goes on trying
        log = tmp_path / "file.log"
        wait_for(lambda: "trying again" in log.read_text(), "the second camera to try again", 15,
                 every=0.1, while_running=waiting)  # fmt: skip
        assert waiting.poll() is None
        renderer = Renderer(WIDTH, HEIGHT, markers_of(NAMES), CLEAN, seed=2)
        made = tmp_path / "making.avi"
        writer = cv2.VideoWriter(str(made), cv2.VideoWriter.fourcc(*"MJPG"), 10.0, CLEAN.size)
        for _ in range(5):
            writer.write(renderer.render(truth).image)
        writer.release()
        shutil.move(made, recording)
        assert waiting.wait(timeout=20) == 0  # read to its end, then done
        assert "the recording has ended" in (tmp_path / "file.log").read_text()
        assert synthetic.poll() is None
        synthetic.send_signal(2)
        assert synthetic.wait(timeout=10) == 0


def test_a_video_source_waits_for_its_file_reads_it_and_ends(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("chaincatch.camera.sources.REOPEN_S", 0.0)
    path = tmp_path / "late.avi"
    source = VideoSource(str(path))
    assert source.read() is None and not source.ended  # not there yet: asked again later
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"MJPG"), 5.0, (64, 48))
    for shade in (40, 120, 200):
        writer.write(np.full((48, 64, 3), shade, np.uint8))
    writer.release()
    frames = [source.read() for _ in range(3)]
    assert [round(float(f.mean()) / 40) for f in frames if f is not None] == [1, 3, 5]
    assert source.fps == 5.0
    assert source.read() is None and source.ended  # a file does not come back
    waits: list[float] = []
    monkeypatch.setattr("chaincatch.camera.sources.pause", waits.append)
    paced = VideoSource(str(path), pace=True)
    while paced.read() is not None:
        pass
    # frames 1 and 2 wait for their time (0.2 s and 0.4 s after frame 0), never longer
    assert waits and all(0 < wait <= 0.4 for wait in waits)
    assert VideoSource("0").is_file is False and VideoSource("rtsp://h/x").is_file is False
