"""Where frames come from: OpenCV's VideoCapture (a device index, a video file, a stream
URL) or the synthetic renderer filming the emulated robots' true poses.

A source's `read()` gives the next frame, or None when it has none now (a camera
unplugged, a stream that stopped, no true poses yet); the live loop then warns and asks
again, and a camera source opens its device again, so a camera that comes back is used
again. `ended` says a video file has been read to its end (a file does not come back).
`taken_at` says when the frame read last was taken: a camera's or a file's frame when it
is read (None), a synthetic frame at the moment its true poses were taken, not when it was
drawn: on a loaded machine poses wait, and drawing takes a while.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import cv2
import numpy as np

from chaincatch.camera.synthetic import Look, Renderer, Truth
from chaincatch.closing import Closing
from chaincatch.protocol.clocks import ClockMatch
from chaincatch.protocol.messages import ObservedPoses

SYNTHETIC = "synthetic"
REOPEN_S = 1.0  # a camera that gives no frame is opened again this often
pause = time.sleep  # how a paced file waits (a test hears it)


def is_device(spec: str) -> bool:
    return spec.isdigit()


class VideoSource(Closing):
    """Frames from `cv2.VideoCapture`: device index `spec` ("0"), a file or a stream URL."""

    def __init__(self, spec: str, pace: bool = False) -> None:
        self.spec = spec
        self.pace = pace  # a file read at its own frame rate, as it was filmed (live mode)
        self._started = 0.0
        # a path, there or not yet: a file that is not there yet is waited for
        self.is_file = not is_device(spec) and "://" not in spec
        self.ended = False
        self.taken_at: float | None = None  # a frame is taken when it is read
        self._capture: cv2.VideoCapture | None = None
        self._opened_at = -REOPEN_S
        self.frames = 0

    @property
    def fps(self) -> float:
        if self._capture is None:
            return 0.0
        return float(self._capture.get(cv2.CAP_PROP_FPS) or 0.0)

    def _open(self) -> bool:
        now = time.monotonic()
        if now - self._opened_at < REOPEN_S:
            return False
        self._opened_at = now
        capture = cv2.VideoCapture(int(self.spec) if is_device(self.spec) else self.spec)
        if not capture.isOpened():
            capture.release()
            return False
        self._capture = capture
        return True

    def read(self) -> np.ndarray | None:
        if self.ended:
            return None
        if self._capture is None and not self._open():
            return None
        assert self._capture is not None
        ok, image = self._capture.read()
        if ok and image is not None:
            self._keep_pace()
            self.frames += 1
            return np.asarray(image)
        if self.is_file:
            self.ended = True
        self.close()  # a camera or stream: opened again on a later read
        return None

    def _keep_pace(self) -> None:
        if not (self.pace and self.is_file and self.fps > 0):
            return
        if self.frames == 0:
            self._started = time.monotonic()
        wait = self._started + self.frames / self.fps - time.monotonic()
        if wait > 0:
            pause(wait)

    def close(self) -> None:
        if self._capture is not None:
            self._capture.release()
            self._capture = None


def truth_of(poses: ObservedPoses) -> dict[str, Truth]:
    """The robots the emulated radio says are on the floor, as the renderer takes them."""
    return {
        name: Truth(pose.x, pose.y, pose.heading)
        for name, pose in poses.robots.items()
        if pose.seen
    }


class SyntheticSource(Closing):
    """Frames of the arena drawn from the latest true poses given to `feed`, at `fps`."""

    spec = f"{SYNTHETIC} (the true poses on emulator/truth)"
    is_file = False
    ended = False

    def __init__(
        self, width: int, height: int, markers: Mapping[str, int], look: Look, seed: int, fps: float
    ) -> None:
        self.renderer = Renderer(width, height, markers, look, seed)
        self.period = 1.0 / fps
        self._truth: dict[str, Truth] | None = None
        self._next = time.monotonic()
        self.fed_at: float | None = None
        self._radio = ClockMatch()  # the emulated radio's clock, set to ours
        self._truth_at = 0.0  # when the poses fed last were taken (our clock)
        self.taken_at: float | None = None  # when the poses of the last frame were taken

    def feed(self, poses: ObservedPoses) -> None:
        self._truth = truth_of(poses)
        self.fed_at = time.monotonic()
        self._truth_at = self._radio.heard(poses.time, self.fed_at)

    def read(self) -> np.ndarray | None:
        if self._truth is None:
            return None
        now = time.monotonic()
        if now < self._next:
            time.sleep(self._next - now)
        self._next = max(self._next + self.period, time.monotonic())
        self.taken_at = self._truth_at
        return self.renderer.render(self._truth).image

    def close(self) -> None:
        self._truth = None
