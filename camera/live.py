"""The camera's loops: frames in, poses out.

`offline` reads a source to its end and gives one JSON line a frame (no Zenoh).
`run_live` publishes every frame's `ObservedPoses` on `camera/poses` and, a few times a
second, the frame with its detections drawn (`CameraImage` on `camera/image`). A camera
that gives no frame, or a frame without the arena, is a warning (once, when it starts,
and once when it is over), never the end: the loop goes on asking, and a lost arena is
stood in for by the last homography for `STALE_S`. The one loop reads the node's inbox
between frames: a Stop (SIGINT, SIGTERM) ends it; the true poses of the emulated radio
feed a synthetic source.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from chaincatch.camera.detect import CameraSetup, Detector, Sighting
from chaincatch.camera.draw import drawn, jpeg_of
from chaincatch.camera.sources import SyntheticSource
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CameraImage,
    MessageRejected,
    ObservedPoses,
    RobotPose,
    decode,
    encode,
)
from chaincatch.protocol.transport import Inbox, Received, Stop, Transport, next_event

log = logging.getLogger("chaincatch.camera")
STALE_S = 2.0  # the last homography stands in this long for corners not seen
IDLE_S = 0.05  # between two asks of a source that had no frame
NO_FRAME_S = 1.0  # no frame for this long: the camera is said to have stopped


class Source(Protocol):
    spec: str
    is_file: bool
    ended: bool

    @property
    def taken_at(self) -> float | None:
        """When the frame read last was taken (on `time.monotonic`); None: when it was read."""
        ...

    def read(self) -> np.ndarray | None: ...

    def close(self) -> None: ...


@dataclass
class Tracker:
    """The detector and the one thing it keeps between frames: the last good homography."""

    detector: Detector
    last: np.ndarray | None = None
    last_at: float = -math.inf

    def see(self, image: np.ndarray, now: float) -> Sighting:
        fallback = self.last if now - self.last_at <= STALE_S else None
        seen = self.detector.see(image, fallback)
        if seen.checked:  # this frame's own, or confirmed by the corners it saw
            self.last, self.last_at = seen.homography, now
        return seen


def json_line(frame: int, t: float, poses: dict[str, RobotPose]) -> str:
    """One frame in the offline format (docs/camera.md): unseen robots have nulls."""
    robots: dict[str, Any] = {}
    for name, pose in poses.items():
        if pose.seen:
            robots[name] = {
                "seen": True,
                "x": round(pose.x, 4),
                "y": round(pose.y, 4),
                "cell": list(pose.cell),
                "heading": round(pose.heading, 2),
            }
        else:
            robots[name] = {"seen": False, "x": None, "y": None, "cell": None, "heading": None}
    return json.dumps({"frame": frame, "t": round(t, 6), "robots": robots}, separators=(",", ":"))


def offline(source: Source, tracker: Tracker) -> Iterator[str]:
    """Every frame of `source` as a JSON line, until the source ends (or stops); a frame's
    time is its number over the recording's frame rate."""
    frame = 0
    misses = 0
    while not source.ended and misses * IDLE_S < NO_FRAME_S * 5:
        image = source.read()
        if image is None:
            misses += 1
            if not source.is_file:
                time.sleep(IDLE_S)
            continue
        misses = 0
        fps = float(getattr(source, "fps", 0.0))
        t = frame / fps if fps > 0 else 0.0
        seen = tracker.see(image, t)
        yield json_line(frame, t, seen.poses)
        frame += 1


class Warnings:
    """Each trouble said once when it starts and once when it is over, not every frame."""

    def __init__(self) -> None:
        self.now: dict[str, str] = {}

    def update(self, kind: str, problem: str | None) -> None:
        before = self.now.get(kind)
        if problem and problem != before:
            log.warning("%s", problem)
            self.now[kind] = problem
        elif not problem and before:
            log.warning("%s: over", before)
            del self.now[kind]


class Unseen:
    """When each robot was last seen; the robots not seen for `NO_FRAME_S`, as a warning."""

    def __init__(self) -> None:
        self.seen_at: dict[str, float] = {}

    def update(self, poses: dict[str, RobotPose], now: float) -> str | None:
        for name, pose in poses.items():
            if pose.seen or name not in self.seen_at:
                self.seen_at[name] = now
        lost = [name for name, at in self.seen_at.items() if now - at >= NO_FRAME_S]
        return f"{', '.join(lost)} not seen for {NO_FRAME_S:g} s or more" if lost else None


@dataclass(frozen=True)
class LiveSettings:
    game: str
    image_period: float = 0.25  # seconds between two published images
    max_frames: int | None = None  # for a test: stop after this many frames


@dataclass
class Publisher:
    """Every frame's poses on camera/poses; an image on camera/image every `period` s."""

    transport: Transport
    game: str
    period: float
    image_at: float = -math.inf

    def publish(
        self,
        frame: int,
        t: float,
        now: float,
        image: np.ndarray,
        seen: Sighting,
        setup: CameraSetup,
    ) -> None:
        poses = ObservedPoses(self.game, frame, t, seen.poses)
        self.transport.publish(keys.camera_poses(self.game), encode(poses))
        if now - self.image_at >= self.period:
            jpeg = jpeg_of(drawn(image, setup, seen))
            shown = CameraImage(self.game, frame, t, jpeg)
            self.transport.publish(keys.camera_image(self.game), encode(shown))
            self.image_at = now


def run_live(
    source: Source,
    tracker: Tracker,
    transport: Transport,
    inbox: Inbox,
    settings: LiveSettings,
    clock: Callable[[], float] = time.monotonic,
) -> int:
    """Publish the poses of every frame until a Stop (or a recording's end); exit code 0."""
    game = settings.game
    if isinstance(source, SyntheticSource):
        transport.subscribe(keys.emulator_truth(game), inbox)
    publisher = Publisher(transport, game, settings.image_period)
    warnings, unseen = Warnings(), Unseen()
    start = clock()
    frame, last_frame_at = 0, start
    while settings.max_frames is None or frame < settings.max_frames:
        if _stopped(inbox, source, game):
            return 0
        image, now = source.read(), clock()
        if image is None:
            if source.ended:
                log.warning("%s: the recording has ended", source.spec)
                return 0
            if now - last_frame_at >= NO_FRAME_S:
                said = f"no frame from {source.spec} for {NO_FRAME_S:g} s: trying again"
                warnings.update("source", said)
            _wait(inbox, source, game)
            continue
        warnings.update("source", None)
        last_frame_at = now
        seen = tracker.see(image, now)
        warnings.update("arena", "; ".join(seen.problems) or None)
        warnings.update("robots", unseen.update(seen.poses, now))
        publisher.publish(
            frame, taken_at(source, now) - start, now, image, seen, tracker.detector.setup
        )
        frame += 1
    return 0


def taken_at(source: Source, now: float) -> float:
    """When the frame read at `now` was taken, as its source says (a synthetic frame: when
    its true poses were, by which the gateway tells a frame of a robot at rest), or else
    when it was read."""
    return now if source.taken_at is None else min(now, source.taken_at)


def _stopped(inbox: Inbox, source: Source, game: str) -> bool:
    """Read the inbox without waiting: True on a Stop; true poses go to the source."""
    while (event := next_event(inbox, 0)) is not None:
        if _handle(event, source, game):
            return True
    return False


def _wait(inbox: Inbox, source: Source, game: str) -> None:
    """Wait a little for an event (so a Stop is not kept waiting), and handle it."""
    event = next_event(inbox, IDLE_S)
    if event is not None and _handle(event, source, game):
        inbox.put(event)  # seen again at the loop's top


def _handle(event: object, source: Source, game: str) -> bool:
    if isinstance(event, Stop):
        return True
    if isinstance(event, Received) and isinstance(source, SyntheticSource):
        try:
            source.feed(decode(ObservedPoses, event.payload, game))
        except MessageRejected as exc:
            log.warning("true poses rejected: %s", exc)
    return False
