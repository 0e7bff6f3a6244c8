"""The transport seam over a real Zenoh session (see transport.py for the seam itself).

Callbacks only put an event in the node's inbox (zenoh's docs forbid Zenoh calls and
blocking inside callbacks); the node's loop does the rest, replies to queries included.
Publishers are declared once per key, reliable, with congestion control BLOCK (a dropped
state or move would change the game) and express (no batching delay).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import zenoh

from chaincatch.closing import Closing
from chaincatch.protocol.session_errors import connect_endpoints, session_error
from chaincatch.protocol.transport import Asked, Inbox, Presence, Received, Stop, next_event
from chaincatch.stopping import Stopped
from chaincatch.waiting import Waiting

log = logging.getLogger("chaincatch.zenoh")
SAY_EVERY = 5.0  # seconds between two "waiting for the router" lines
RETRY_EVERY = 0.2  # seconds between two tries to open the session


def waiting_line(config: zenoh.Config, waited: float, limit: float) -> str:
    """'waiting for the router at tcp/...: 15 of 60 s' (or '15 s' without a limit)."""
    endpoints = connect_endpoints(config)
    where = f" at {', '.join(map(str, endpoints))}" if endpoints else ""
    of = (
        f"{waited:.0f} of {limit:.0f} s"
        if math.isfinite(limit)
        else f"{waited:.0f} s, until Ctrl-C"
    )
    return f"waiting for the router{where}: {of}"


class ZenohTransport(Closing):
    """A Zenoh session as a `Transport`; a context manager (the session closes on exit)."""

    def __init__(self, session: zenoh.Session) -> None:
        self.session = session
        self._publishers: dict[str, Any] = {}
        self._keep: list[Any] = []  # subscribers, queryables, tokens: alive while we are

    @classmethod
    def open(
        cls, config: zenoh.Config, retry_for: float = 0.0, inbox: Inbox | None = None
    ) -> ZenohTransport:
        """Open a session; retry for `retry_for` seconds (math.inf: until stopped) while its
        router is not up yet, saying every SAY_EVERY seconds what it waits for. A Stop in
        `inbox` meanwhile (the node's Ctrl-C) raises Stopped: the wait is not a hang."""
        waiting = Waiting(time.monotonic(), SAY_EVERY, retry_for)
        while True:
            try:
                return cls(zenoh.open(config))
            except zenoh.ZError as exc:
                now = time.monotonic()
                if waiting.over(now):
                    raise session_error(config, exc) from None
                if (seconds := waiting.due(now)) is not None:
                    log.warning("%s", waiting_line(config, seconds, retry_for))
                pause(inbox, RETRY_EVERY)

    def close(self) -> None:
        if self.session.is_closed():
            return
        for entity in reversed(self._keep):
            entity.undeclare()
        self._keep.clear()
        for publisher in self._publishers.values():
            publisher.undeclare()
        self._publishers.clear()
        self.session.close()

    def publish(self, key: str, payload: bytes) -> None:
        publisher = self._publishers.get(key)
        if publisher is None:
            publisher = self.session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                express=True,
            )
            self._publishers[key] = publisher
        publisher.put(payload)

    def subscribe(self, key_expr: str, inbox: Inbox) -> None:
        def on_sample(sample: zenoh.Sample) -> None:
            inbox.put(Received(str(sample.key_expr), sample.payload.to_bytes()))

        self._keep.append(self.session.declare_subscriber(key_expr, on_sample))

    def serve(self, key_expr: str, inbox: Inbox) -> None:
        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            inbox.put(Asked(str(query.key_expr), payload, _answerer(query)))

        self._keep.append(self.session.declare_queryable(key_expr, on_query))

    def ask(self, key: str, payload: bytes, timeout: float) -> list[bytes]:
        replies = self.session.get(key, payload=payload, timeout=timeout)
        return [reply.ok.payload.to_bytes() for reply in replies if reply.ok is not None]

    def announce(self, key: str) -> None:
        self._keep.append(self.session.liveliness().declare_token(key))

    def watch(self, key_expr: str, inbox: Inbox) -> None:
        def on_change(sample: zenoh.Sample) -> None:
            inbox.put(Presence(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

        self._keep.append(
            self.session.liveliness().declare_subscriber(key_expr, on_change, history=True)
        )


def _answerer(query: zenoh.Query) -> Any:
    """Reply to `query` from the node's loop, once, and finish it."""

    def answer(payload: bytes | None) -> None:
        try:
            if payload is not None:
                query.reply(query.key_expr, payload)
        finally:
            query.drop()

    return answer


def pause(inbox: Inbox | None, seconds: float) -> None:
    """`seconds` between two tries, cut short by a Stop in `inbox` (raised as Stopped)."""
    if inbox is None:
        time.sleep(seconds)
        return
    event = next_event(inbox, seconds)
    if isinstance(event, Stop):
        raise Stopped(f"{event.reason} while waiting for the router")
