"""A minimal server-sent-events client for the monitor's stream (tests, benchmark, scripts).

`EventStream(url)` opens ``/events`` over a plain socket (so a test can make it a slow
reader with a tiny receive buffer) and `events()` yields ``(kind, frame)`` pairs, the
frame decoded from JSON. Every read has a timeout: a stream that goes quiet raises
`TimeoutError` instead of hanging.
"""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from typing import Any
from urllib.parse import urlsplit


class EventStream:
    """One connection to the monitor's event stream; a context manager."""

    def __init__(self, url: str, timeout: float = 10.0, receive_buffer: int | None = None) -> None:
        parts = urlsplit(url)
        self.host, self.port = parts.hostname or "127.0.0.1", parts.port or 80
        self.target = (parts.path or "/") + (f"?{parts.query}" if parts.query else "")
        self.timeout = timeout
        self.receive_buffer = receive_buffer
        self._socket: socket.socket | None = None
        self._file: Any = None

    def __enter__(self) -> EventStream:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if self.receive_buffer:  # before connect, so the window stays small
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.receive_buffer)
        sock.settimeout(self.timeout)
        sock.connect((self.host, self.port))
        request = (
            f"GET {self.target} HTTP/1.1\r\nHost: {self.host}\r\nAccept: text/event-stream\r\n\r\n"
        )
        sock.sendall(request.encode())
        self._socket, self._file = sock, sock.makefile("rb")
        self._read_head()
        return self

    def _read_head(self) -> None:
        status = self._file.readline().decode()
        if " 200 " not in status:
            raise ConnectionError(f"the monitor answered {status.strip()!r}")
        while self._file.readline() not in (b"\r\n", b"\n", b""):
            pass

    def events(self) -> Iterator[tuple[str, dict[str, Any]]]:
        """(kind, frame) per event, until the server closes the stream."""
        kind, data = "message", b""
        for raw in self._file:
            line = raw.rstrip(b"\r\n")
            if not line:
                if data:
                    yield kind, json.loads(data)
                kind, data = "message", b""
            elif line.startswith(b"event: "):
                kind = line[7:].decode()
            elif line.startswith(b"data: "):
                data += line[6:]

    def __exit__(self, *exc: object) -> None:
        if self._file is not None:
            self._file.close()
        if self._socket is not None:
            self._socket.close()
