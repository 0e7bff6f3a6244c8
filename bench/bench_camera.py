"""Benchmark: the camera's frames per second per core and its frame-to-published-poses time.

Frames of 30 robots at 1280 x 720 are rendered (camera/synthetic.py, clean and rough:
noise, blur, uneven light), then each is timed, as the thread's CPU time on one core
(OpenCV held to one thread, as `chaincatch camera` runs):

- baseline: OpenCV's bare `ArucoDetector.detectMarkers` on the same grey frame, default
  parameters: the least any ArUco camera must spend;
- see: the camera's `Detector.see` (markers with their confidence, sub-pixel corners,
  undistorted, the homography, every robot's pose);
- frame to poses: `see` then the ObservedPoses encoded and published over a real Zenoh
  session on loopback, until a second session has received and decoded it (wall time,
  median), once the two sessions have found each other.

Each is printed with its ratio to the baseline of the same run. Goal: 30 frames a second
for 30 robots on one core.

    .venv/bin/python bench/bench_camera.py [--robots 30] [--frames 40]
"""

from __future__ import annotations

import argparse
import queue
import sys
import time
from collections.abc import Callable

import cv2
import numpy as np

from chaincatch.camera.detect import CameraSetup, Detector
from chaincatch.camera.synthetic import CLEAN, ROUGH, Look, Renderer, Truth
from chaincatch.deploy.processes import free_port
from chaincatch.protocol import keys
from chaincatch.protocol.messages import ObservedPoses, decode, encode
from chaincatch.protocol.transport import Inbox, Received
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

WIDTH, HEIGHT = 16, 9
GAME = "bench-camera"


def scene(robots: int, seed: int) -> dict[str, Truth]:
    rng = np.random.default_rng(seed)
    corners = {0, WIDTH - 1, WIDTH * (HEIGHT - 1), WIDTH * HEIGHT - 1}
    cells = rng.choice(
        [c for c in range(WIDTH * HEIGHT) if c not in corners], robots, replace=False
    )
    return {
        f"robot-{i}": Truth(c % WIDTH + 0.5, c // WIDTH + 0.5, float(rng.uniform(0, 360)))
        for i, c in enumerate(int(c) for c in cells)
    }


def cpu_ms(step: Callable[[], object], calls: int) -> float:
    """The median thread CPU time of `step`, in milliseconds."""
    step()
    times = []
    for _ in range(calls):
        started = time.thread_time_ns()
        step()
        times.append(time.thread_time_ns() - started)
    return float(np.median(times)) / 1e6


def frame_to_poses_ms(detector: Detector, frames: list[np.ndarray], calls: int) -> float:
    """Median wall time from a frame in hand to its poses received by another session."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    listener = build_config(ZenohOptions(mode="peer", listen=(endpoint,)))
    talker = build_config(ZenohOptions(mode="peer", connect=(endpoint,)))
    inbox: Inbox = queue.SimpleQueue()
    key = keys.camera_poses(GAME)
    with (
        ZenohTransport.open(listener) as receiver,
        ZenohTransport.open(talker, retry_for=5) as camera,
    ):
        receiver.subscribe(key, inbox)
        routed(camera, inbox, key)
        times = []
        for i in range(1, calls + 1):
            started = time.perf_counter()
            seen = detector.see(frames[i % len(frames)])
            camera.publish(key, encode(ObservedPoses(GAME, i, 0.0, seen.poses)))
            received(inbox, i)
            times.append(time.perf_counter() - started)
    return float(np.median(times)) * 1000


def routed(camera: ZenohTransport, inbox: Inbox, key: str, timeout: float = 20.0) -> None:
    """Publish frame 0 until the subscriber has one: the sessions have found each other."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        camera.publish(key, encode(ObservedPoses(GAME, 0, 0.0, {})))
        try:
            inbox.get(timeout=0.1)
            return
        except queue.Empty:
            continue
    raise SystemExit("bench_camera: the two Zenoh sessions did not connect")


def received(inbox: Inbox, frame: int) -> None:
    """Wait for frame `frame`'s poses (a late frame 0 of `routed` is passed over)."""
    while True:
        event = inbox.get(timeout=10)
        if (
            isinstance(event, Received)
            and decode(ObservedPoses, event.payload, GAME).frame == frame
        ):
            return


def measure(look: Look, robots: int, frames: int) -> dict[str, float]:
    truths = [scene(robots, seed) for seed in range(4)]
    markers = {name: 4 + i for i, name in enumerate(truths[0])}
    renderer = Renderer(WIDTH, HEIGHT, markers, look, seed=1)
    images = [renderer.render(truth).image for truth in truths]
    grays = [cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) for image in images]
    bare = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50))
    detector = Detector(CameraSetup(WIDTH, HEIGHT, markers, lens=renderer.lens))
    counter = iter(range(1 << 30))
    seen = sum(p.seen for p in detector.see(images[0]).poses.values())
    return {
        "found": seen,
        "baseline": cpu_ms(lambda: bare.detectMarkers(grays[next(counter) % 4]), frames),
        "see": cpu_ms(lambda: detector.see(images[next(counter) % 4]), frames),
        "latency": frame_to_poses_ms(detector, images, frames),
    }


def main(robots: int, frames: int) -> int:
    cv2.setNumThreads(1)
    print(f"{robots} robots, 1280 x 720, one core (OpenCV on one thread), median of {frames}")
    print(
        f"{'frames':<7} {'found':>5} {'baseline ms':>12} {'see ms':>8} {'see fps':>8} {'ratio':>6} {'frame->poses ms':>16} {'ratio':>6}"
    )
    for name, look in (("clean", CLEAN), ("rough", ROUGH)):
        m = measure(look, robots, frames)
        print(
            f"{name:<7} {int(m['found']):>5} {m['baseline']:12.2f} {m['see']:8.2f} "
            f"{1000 / m['see']:8.1f} {m['see'] / m['baseline']:5.2f}x {m['latency']:16.2f} "
            f"{m['latency'] / m['baseline']:5.2f}x",
            flush=True,
        )
    print(
        "baseline: bare detectMarkers (thread CPU); see: the camera's detector (thread CPU), "
        "fps = 1000 / see ms; frame->poses: see + encode + publish until received (wall); "
        "ratios against the baseline of the same run. Goal: 30 fps for 30 robots on one core."
    )
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=30)
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    sys.exit(main(args.robots, args.frames))
