"""The reopening serial port, with a fake opener and a fake clock: backoff, loss, no raise."""

from __future__ import annotations

import itertools

import pytest
import serial

from chaincatch.errors import TransportError
from chaincatch.gateway.port import ReopeningPort


class FakeSerial:
    def __init__(self, chunks: list[bytes | Exception]) -> None:
        self.chunks = chunks
        self.written = b""
        self.closed = False

    @property
    def in_waiting(self) -> int:
        return 0

    def read(self, size: int = 1) -> bytes:
        item = self.chunks.pop(0) if self.chunks else b""
        if isinstance(item, Exception):
            raise item
        return item

    def write(self, data: bytes) -> int:
        if self.closed:
            raise serial.SerialException("write to a closed port")
        self.written += data
        return len(data)

    def flush(self) -> None: ...

    def close(self) -> None:
        self.closed = True


class Clock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


def test_open_failures_back_off_exponentially_then_succeed() -> None:
    clock, attempts = Clock(), []
    ports = [FakeSerial([b"hi"])]

    def opener(url: str, **kwargs: object) -> FakeSerial:
        attempts.append(clock.now)
        if len(attempts) < 4:
            raise serial.SerialException(f"could not open port {url}")
        return ports[0]

    port = ReopeningPort(
        "/dev/ttyUSB9",
        opener=opener,
        clock=clock,
        sleep=clock.sleep,
        backoff_s=0.1,
        backoff_max_s=0.3,
    )
    for _ in range(200):
        if port.read():
            break
        clock.now += 0.01
    assert port.is_up and port.opens == 1
    gaps = [round(b - a, 2) for a, b in itertools.pairwise(attempts)]
    assert gaps[0] >= 0.1 and gaps[1] >= 0.2 and gaps[2] >= 0.3  # 0.1, 0.2, then capped 0.3
    assert "could not open" in port.last_error


def test_a_port_lost_mid_read_is_reported_down_and_reopened() -> None:
    clock = Clock()
    first = FakeSerial([b"ab", serial.SerialException("device disconnected")])
    second = FakeSerial([b"cd"])
    ports = [first, second]

    def opener(url: str, **kwargs: object) -> FakeSerial:
        return ports.pop(0)

    with ReopeningPort(
        "socket://127.0.0.1:9", opener=opener, clock=clock, sleep=clock.sleep, backoff_s=0.05
    ) as port:
        assert port.read() == b"ab"
        assert port.read() == b""
        assert not port.is_up and port.losses == 1 and first.closed
        assert not port.write(b"lost")  # still in its backoff: nothing written, no raise
        clock.now += 0.1
        assert port.read() == b"cd"
        assert port.write(b"xy") and second.written == b"xy"
        assert port.bytes_read == 4 and port.bytes_written == 2
    assert second.closed


def test_open_strict_raises_a_transport_error_that_says_what_to_check() -> None:
    def opener(url: str, **kwargs: object) -> FakeSerial:
        raise serial.SerialException("[Errno 2] No such file or directory")

    port = ReopeningPort("/dev/ttyUSB9", opener=opener)
    with pytest.raises(TransportError, match="check the device path"):
        port.open_strict()
