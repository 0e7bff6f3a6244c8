"""The live frame source: the coordinators' monitor feed over a `Transport` (Zenoh, or memory).

Every coordinator publishes its game's frames (msgpack dicts: the trace's header, step
and result lines, plus "game", "v", presence and decision times) on
``chaincatch/<game>/monitor`` and answers the game so far on
``chaincatch/<game>/monitor/history`` (protocol/keys.py, protocol/feed_history.py).
`LiveSource` subscribes to one game or to every game, asks the history of the games
already running (a monitor may start late: it still shows every catch so far), and
yields the frames in order. The frames of the feed that the history already held are
skipped. A payload that is not a frame is counted and skipped; the hub checks the rest.
`close()` ends `frames()` from any thread.

Game after game on one id: a header that differs from the game's (a coordinator's header
carries the time it started), or that comes after the result the feed brought, starts the
next game, and the hub then replaces the last one; the same header again (a history
answer and the feed both had it) is skipped.

The overhead camera's messages (``camera/poses``: `ObservedPoses`, ``camera/image``:
`CameraImage`) become ``poses`` and ``image`` frames of the games the source follows (the
JPEG in base64 text, as the page takes it); a camera of a game not followed is ignored.

Where robots play behind an XBee gateway, its link-health reports
(``chaincatch/<game>/gateway/health``, a `HealthReport` of protocol/messages.py) are merged into the game's next
step frames as ``link_health``, each robot's counters as the gateway last reported them.
"""

from __future__ import annotations

import base64
import logging
import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass

import msgpack

from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ChainCatchError
from chaincatch.monitor.frames import Frame
from chaincatch.protocol import keys
from chaincatch.protocol.feed_history import decode_history
from chaincatch.protocol.messages import (
    VERSION,
    CameraImage,
    HealthReport,
    MessageRejected,
    ObservedPoses,
    decode,
)
from chaincatch.protocol.transport import Inbox, Received, Stop, Transport, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

log = logging.getLogger("chaincatch.monitor")

ASK_TIMEOUT_S = 1.0
POLL_S = 0.5


@dataclass
class Followed:
    """What the source passed on of one game: its header, the last step the history held,
    and whether the feed brought its result."""

    header: Frame
    history_step: int = 0
    history_over: bool = False  # the history had the result
    over: bool = False


def camera_frame(kind: str, game: str, number: int, time: float, **content: object) -> Frame:
    return {"type": kind, "game": game, "frame": number, "time": time, **content}


def decode_frame(payload: bytes) -> Frame | None:
    """A monitor frame from its msgpack bytes, or None if it is not one of this version."""
    try:
        frame = msgpack.unpackb(payload, raw=False)
    except (ValueError, msgpack.UnpackException):
        return None
    if not isinstance(frame, dict) or frame.get("v", VERSION) != VERSION:
        return None
    frame.pop("v", None)
    return frame


class LiveSource:
    """The monitor frames of `game` (None: every game) seen on `transport`."""

    def __init__(
        self, transport: Transport, game: str | None = None, owns_transport: bool = False
    ) -> None:
        self.transport = transport
        self.game = keys.check_name(game, "game id") if game else None
        self.owns_transport = owns_transport
        self.rejected = 0
        self._inbox: Inbox = queue.SimpleQueue()
        self._games: dict[str, Followed] = {}
        self._health: dict[str, dict[str, object]] = {}  # game -> robot -> counters
        self._asked: set[str] = set()  # games whose history was asked (once a game)
        self._closing = threading.Lock()

    @property
    def feed_key(self) -> str:
        return keys.monitor(self.game) if self.game else f"{keys.ROOT}/*/monitor"

    @property
    def health_key(self) -> str:
        return keys.gateway_health(self.game) if self.game else f"{keys.ROOT}/*/gateway/health"

    @property
    def camera_keys(self) -> tuple[str, str]:
        if self.game:
            return keys.camera_poses(self.game), keys.camera_image(self.game)
        return f"{keys.ROOT}/*/camera/poses", f"{keys.ROOT}/*/camera/image"

    def history_key(self, game: str | None) -> str:
        return keys.monitor_history(game) if game else f"{keys.ROOT}/*/monitor/history"

    def frames(self) -> Iterator[Frame]:
        """Headers of the games already running, then every frame as it comes, until closed."""
        self.transport.subscribe(self.feed_key, self._inbox)
        self.transport.subscribe(self.health_key, self._inbox)
        for key in self.camera_keys:
            self.transport.subscribe(key, self._inbox)
        try:
            yield from self._asked_history(self.game)
            while True:
                event = next_event(self._inbox, POLL_S)
                if isinstance(event, Stop):
                    return
                if isinstance(event, Received) and event.key.endswith("/gateway/health"):
                    self._health_report(event.key, event.payload)
                elif isinstance(event, Received) and "/camera/" in event.key:
                    yield from self._camera(event.key, event.payload)
                elif isinstance(event, Received):
                    yield from self._received(event.payload)
        finally:
            self._close_transport()

    def close(self) -> None:
        """Stop the frames, and close the session it owns here and now, in the caller's
        thread: the frames may be read on a daemon thread, and a process that exits while a
        thread is inside a Zenoh session is aborted by its runtime (SIGABRT, seen on a
        loaded machine when the pump's own close outlasted the server's join)."""
        self._inbox.put(Stop("monitor closed"))
        self._close_transport()

    def _close_transport(self) -> None:
        if self.owns_transport:
            with self._closing:  # the pump's finally and close() may both come here
                self.transport.close()

    def _received(self, payload: bytes) -> Iterator[Frame]:
        frame = decode_frame(payload)
        if frame is None:
            self.rejected += 1
            log.warning(
                "monitor: a payload on the monitor feed is not a frame of version %d", VERSION
            )
            return
        game = frame.get("game")
        known = game in self._games or game in self._asked or frame.get("type") == "header"
        if isinstance(game, str) and not known:
            self._asked.add(game)
            yield from self._asked_history(game)  # a game that began before we listened
        if self._passes(frame):
            yield self._with_health(frame)

    def _passes(self, frame: Frame) -> bool:
        """Whether a frame of the feed is news (not what a history answer already gave)."""
        game, kind = frame.get("game"), frame.get("type")
        if not isinstance(game, str):
            return True  # the hub names what is wrong with it
        followed = self._games.get(game)
        if kind == "header":
            if followed is not None and not followed.over and followed.header == frame:
                return False  # the header again, while its game runs
            self._games[game] = Followed(frame)
            self._asked.discard(game)
            return True
        if followed is None:
            return True
        step = frame.get("step")
        if kind == "step" and isinstance(step, int) and step <= followed.history_step:
            return False  # the history had it
        if kind == "result" and followed.history_over:
            followed.history_over = False
            return False  # the history had it too
        followed.over = kind == "result"
        return True

    def _health_report(self, key: str, payload: bytes) -> None:
        game = key.split("/")[1] if key.count("/") >= 3 else ""
        try:
            report = decode(HealthReport, payload, game)
        except MessageRejected as exc:
            self.rejected += 1
            log.warning("monitor: a gateway health report was rejected: %s", exc)
            return
        self._health[game] = dict(report.robots)

    def _camera(self, key: str, payload: bytes) -> Iterator[Frame]:
        """A camera message of a followed game as a ``poses`` or ``image`` frame."""
        game = key.split("/")[1]
        if game not in self._games:
            return
        try:
            if key.endswith("/poses"):
                poses = decode(ObservedPoses, payload, game)
                robots = {name: vars(pose) for name, pose in poses.robots.items()}
                yield camera_frame("poses", game, poses.frame, poses.time, robots=robots)
            else:
                image = decode(CameraImage, payload, game)
                jpeg = base64.b64encode(image.jpeg).decode("ascii")
                yield camera_frame("image", game, image.frame, image.time, jpeg=jpeg)
        except MessageRejected as exc:
            self.rejected += 1
            log.warning("monitor: a camera message was rejected: %s", exc)

    def _with_health(self, frame: Frame) -> Frame:
        health = self._health.get(str(frame.get("game")))
        if health and frame.get("type") == "step" and "link_health" not in frame:
            frame["link_health"] = health
        return frame

    def _asked_history(self, game: str | None) -> Iterator[Frame]:
        """The game so far of every coordinator that answers (of `game`, or of every game)."""
        for payload in self.transport.ask(self.history_key(game), b"", ASK_TIMEOUT_S):
            frames = decode_history(payload)
            if frames == []:
                continue  # a coordinator whose game has not begun
            if frames is None or frames[0].get("type") != "header":
                self.rejected += 1
                log.warning("monitor: a history answer is not one of version %d", VERSION)
                continue
            name = frames[0].get("game")
            if not isinstance(name, str) or not self._passes(frames[0]):
                continue
            yield frames[0]
            for frame in frames[1:]:
                if frame.get("game") == name:
                    yield self._with_health(frame)
            steps = [f.get("step") for f in frames if f.get("type") == "step"]
            self._games[name].history_step = max(
                (step for step in steps if isinstance(step, int)), default=0
            )
            self._games[name].history_over = frames[-1].get("type") == "result"


def open_live_source(
    options: ZenohOptions, game: str | None, retry_for: float = 10.0
) -> LiveSource:
    """A LiveSource on its own Zenoh session (default: a client of tcp/127.0.0.1:7447)."""
    network = options.with_defaults(connect=[DEFAULT_ENDPOINT])
    transport = ZenohTransport.open(build_config(network), retry_for=retry_for)
    try:
        return LiveSource(transport, game, owns_transport=True)
    except ChainCatchError:
        transport.close()
        raise
