"""A minimal foxglove.websocket.v1 client (on `websockets`), for the Foxglove live tests.

It speaks the protocol as the Foxglove app does: it offers the subprotocol
`foxglove.websocket.v1` and its successor `foxglove.sdk.v1` (the only name foxglove-sdk
0.30's server accepts; the same messages), checks the server info, collects the channel
advertisements, subscribes by topic and decodes message-data frames (op 0x01:
subscription id, u32; receive time, u64 ns; the payload), JSON payloads as JSON.
"""

from __future__ import annotations

import json
import struct
import time
from contextlib import ExitStack
from dataclasses import dataclass, field
from typing import Any

from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ("foxglove.websocket.v1", "foxglove.sdk.v1")
MESSAGE_DATA = 0x01


@dataclass
class FoxgloveClient:
    """One connection: `server_info`, `channels` by topic, and `messages` of subscriptions."""

    url: str
    ws: ClientConnection = field(init=False)
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)
    subscribed: dict[int, str] = field(default_factory=dict)  # subscription id -> topic
    messages: list[tuple[str, int, bytes]] = field(default_factory=list)
    _stack: ExitStack = field(default_factory=ExitStack)

    def __post_init__(self) -> None:
        offered: Any = list(SUBPROTOCOLS)
        self.ws = self._stack.enter_context(
            connect(self.url, subprotocols=offered, open_timeout=10)
        )
        assert self.ws.subprotocol in SUBPROTOCOLS

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> FoxgloveClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def receive(self, timeout: float) -> None:
        """Handle what the server sends for up to `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            self._handle(frame)

    def wait_for(self, done: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not done():
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            self.receive(min(left, 0.2))
        return True

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sub = len(self.subscribed) + 1
            self.subscribed[sub] = topic
            subs.append({"id": sub, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def on(self, topic: str) -> list[Any]:
        """The decoded messages of `topic` (JSON as objects, others as bytes)."""
        encoding = self.channels[topic]["encoding"]
        return [
            json.loads(p) if encoding == "json" else p for t, _, p in self.messages if t == topic
        ]

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            if message.get("op") == "serverInfo":
                self.server_info = message
            elif message.get("op") == "advertise":
                for channel in message["channels"]:
                    self.channels[channel["topic"]] = channel
            return
        if frame[0] == MESSAGE_DATA:
            sub, stamp = struct.unpack_from("<IQ", frame, 1)
            self.messages.append((self.subscribed[sub], stamp, bytes(frame[13:])))
