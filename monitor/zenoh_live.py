"""The live frame source: the coordinators' monitor feed over a `Transport` (Zenoh, or memory).

Every coordinator publishes its game's frames (msgpack dicts: the trace's header, step
and result lines, plus "game", "v", presence and decision times) on
``chaincatch/<game>/monitor`` and answers the header again on
``chaincatch/<game>/monitor/header`` (protocol/keys.py). `LiveSource` subscribes to one
game or to every game, asks the headers of the games already running (a monitor may start
late), and yields the frames in order. A payload that is not a frame is counted and
skipped; the hub checks the rest. `close()` ends `frames()` from any thread.

Where robots play behind an XBee gateway, its link-health reports
(``chaincatch/<game>/gateway/health``, a `HealthReport` of protocol/messages.py) are merged into the game's next
step frames as ``link_health``, each robot's counters as the gateway last reported them.
"""

from __future__ import annotations

import logging
import queue
from collections.abc import Iterator

import msgpack

from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ChainCatchError
from chaincatch.monitor.frames import Frame
from chaincatch.protocol import keys
from chaincatch.protocol.messages import VERSION, HealthReport, MessageRejected, decode
from chaincatch.protocol.transport import Inbox, Received, Stop, Transport, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

log = logging.getLogger("chaincatch.monitor")

ASK_TIMEOUT_S = 1.0
POLL_S = 0.5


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
        self._headers: dict[str, Frame] = {}
        self._health: dict[str, dict[str, object]] = {}  # game -> robot -> counters
        self._asked: set[str] = set()  # games whose header was asked (once each)

    @property
    def feed_key(self) -> str:
        return keys.monitor(self.game) if self.game else f"{keys.ROOT}/*/monitor"

    @property
    def health_key(self) -> str:
        return keys.gateway_health(self.game) if self.game else f"{keys.ROOT}/*/gateway/health"

    def header_key(self, game: str | None) -> str:
        return keys.monitor_header(game) if game else f"{keys.ROOT}/*/monitor/header"

    def frames(self) -> Iterator[Frame]:
        """Headers of the games already running, then every frame as it comes, until closed."""
        self.transport.subscribe(self.feed_key, self._inbox)
        self.transport.subscribe(self.health_key, self._inbox)
        try:
            yield from self._asked_headers(self.game)
            while True:
                event = next_event(self._inbox, POLL_S)
                if isinstance(event, Stop):
                    return
                if isinstance(event, Received) and event.key.endswith("/gateway/health"):
                    self._health_report(event.key, event.payload)
                elif isinstance(event, Received):
                    yield from self._received(event.payload)
        finally:
            if self.owns_transport:
                self.transport.close()

    def close(self) -> None:
        self._inbox.put(Stop("monitor closed"))

    def _received(self, payload: bytes) -> Iterator[Frame]:
        frame = decode_frame(payload)
        if frame is None:
            self.rejected += 1
            log.warning(
                "monitor: a payload on the monitor feed is not a frame of version %d", VERSION
            )
            return
        game = frame.get("game")
        if frame.get("type") == "header" and isinstance(game, str):
            if self._headers.get(game) == frame:
                return  # already had it from the header query
            self._headers[game] = frame
        elif isinstance(game, str) and game not in self._headers and game not in self._asked:
            self._asked.add(game)
            yield from self._asked_headers(game)  # a game that began before we listened
        yield self._with_health(frame)

    def _health_report(self, key: str, payload: bytes) -> None:
        game = key.split("/")[1] if key.count("/") >= 3 else ""
        try:
            report = decode(HealthReport, payload, game)
        except MessageRejected as exc:
            self.rejected += 1
            log.warning("monitor: a gateway health report was rejected: %s", exc)
            return
        self._health[game] = dict(report.robots)

    def _with_health(self, frame: Frame) -> Frame:
        health = self._health.get(str(frame.get("game")))
        if health and frame.get("type") == "step" and "link_health" not in frame:
            frame["link_health"] = health
        return frame

    def _asked_headers(self, game: str | None) -> Iterator[Frame]:
        for payload in self.transport.ask(self.header_key(game), b"", ASK_TIMEOUT_S):
            frame = decode_frame(payload)
            name = frame.get("game") if frame else None
            if frame is None or not isinstance(name, str) or name in self._headers:
                continue
            self._headers[name] = frame
            yield frame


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
