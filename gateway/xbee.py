"""The XBee API frame codec: the base-station radio's serial protocol (docs/robots.md).

A frame on the serial line is ``7E | length (2 bytes, big endian) | frame data | checksum``:
the frame data starts with the frame-type byte, the length counts the frame data and the
checksum is ``0xFF - (sum of frame data & 0xFF)``. In API mode 2 (escaped, AP=2) every byte
after the start byte that is 7E, 7D, 11 or 13 is sent as ``7D, byte ^ 0x20``; length and
checksum are computed over the unescaped bytes. API mode 1 (AP=1) sends them as they are.

Every frame type the gateway meets (docs/robots.md) is an immutable value with one encode
(`frame_data`) and one decode (`from_frame_data`, validating); `encode`/`decode` add and
check the envelope, and `StreamDecoder` cuts frames out of a byte stream that may hold
noise, reads split at any byte, wrong lengths and bad checksums: those are dropped and
counted, never raised.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import ClassVar, Protocol, Self

from chaincatch.errors import ProtocolError

START, ESCAPE, XON, XOFF = 0x7E, 0x7D, 0x11, 0x13
ESCAPED_BYTES = frozenset((START, ESCAPE, XON, XOFF))
ESCAPE_XOR = 0x20

MAX_SERIES1_PAYLOAD = 100  # 802.15.4 (Series 1) modules refuse longer RF data
MAX_TRANSMIT_PAYLOAD = 255  # 0x10: the module's ATNP says how much it really takes
MAX_FRAME_DATA = 300  # longer lengths are taken for corruption, so a bad length stalls little

BROADCAST_64 = 0x000000000000FFFF
UNKNOWN_16 = 0xFFFE
UNKNOWN_64 = 0xFFFFFFFFFFFFFFFF  # 0x10 to a robot known by its 16-bit address only

# Transmit status (0x8B delivery status, 0x89 status) values the gateway acts on.
TX_SUCCESS = 0x00
TX_NO_ACK = 0x01
TX_CCA_FAILURE = 0x02
TX_PURGED = 0x03
TX_NETWORK_ACK_FAILURE = 0x21
TX_STATUS_NAMES = {
    0x00: "success",
    0x01: "no-ack",
    0x02: "cca-failure",
    0x03: "purged",
    0x21: "network-ack-failure",
    0x22: "not-joined",
    0x24: "address-not-found",
    0x25: "route-not-found",
    0x74: "payload-too-large",
}

# Modem status values (0x8A).
MODEM_HARDWARE_RESET = 0x00
MODEM_WATCHDOG_RESET = 0x01
MODEM_RESETS = frozenset((MODEM_HARDWARE_RESET, MODEM_WATCHDOG_RESET))


def tx_status_name(status: int) -> str:
    return TX_STATUS_NAMES.get(status, f"status-0x{status:02x}")


# --- field checks -----------------------------------------------------------------------


def _check_range(name: str, value: int, low: int, high: int) -> None:
    if not low <= value <= high:
        raise ProtocolError(f"{name} {value} is out of range: use {low}..{high}")


def _check_frame_id(frame_id: int) -> None:
    _check_range("frame id", frame_id, 0, 255)  # 0 asks the module for no status frame


def _check_payload(data: bytes, limit: int) -> None:
    if len(data) > limit:
        raise ProtocolError(
            f"payload of {len(data)} bytes is too long for this frame: send at most {limit}"
        )


def _need(data: bytes, size: int, what: str) -> None:
    if len(data) < size:
        raise ProtocolError(
            f"{what} frame needs at least {size} bytes of frame data, got {len(data)}"
        )


def _exact(data: bytes, size: int, what: str) -> None:
    if len(data) != size:
        raise ProtocolError(f"{what} frame has {size} bytes of frame data, got {len(data)}")


# --- the frames ---------------------------------------------------------------------------


class Frame(Protocol):
    """What every frame value offers: its type byte, one encode and one decode."""

    FRAME_TYPE: ClassVar[int]

    def frame_data(self) -> bytes: ...

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self: ...


@dataclass(frozen=True)
class TransmitRequest:
    """0x10: send RF data to a 64-bit (and, if known, 16-bit) address."""

    frame_id: int
    dest64: int
    data: bytes
    dest16: int = UNKNOWN_16
    radius: int = 0
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x10

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_range("64-bit address", self.dest64, 0, 2**64 - 1)
        _check_range("16-bit address", self.dest16, 0, 0xFFFF)
        _check_range("broadcast radius", self.radius, 0, 255)
        _check_range("transmit options", self.options, 0, 255)
        _check_payload(self.data, MAX_TRANSMIT_PAYLOAD)

    def frame_data(self) -> bytes:
        head = struct.pack(
            ">BBQHBB",
            self.FRAME_TYPE,
            self.frame_id,
            self.dest64,
            self.dest16,
            self.radius,
            self.options,
        )
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 14, "transmit request")
        _, frame_id, dest64, dest16, radius, options = struct.unpack_from(">BBQHBB", data)
        return cls(frame_id, dest64, bytes(data[14:]), dest16, radius, options)


@dataclass(frozen=True)
class TransmitStatus:
    """0x8B: the radio's answer to a 0x10 (delivered over the air, not "move done")."""

    frame_id: int
    status: int
    dest16: int = UNKNOWN_16
    retries: int = 0
    discovery: int = 0
    FRAME_TYPE: ClassVar[int] = 0x8B

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_range("16-bit address", self.dest16, 0, 0xFFFF)
        for name, value in (
            ("status", self.status),
            ("retry count", self.retries),
            ("discovery status", self.discovery),
        ):
            _check_range(name, value, 0, 255)

    def frame_data(self) -> bytes:
        return struct.pack(
            ">BBHBBB",
            self.FRAME_TYPE,
            self.frame_id,
            self.dest16,
            self.retries,
            self.status,
            self.discovery,
        )

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _exact(data, 7, "transmit status")
        _, frame_id, dest16, retries, status, discovery = struct.unpack(">BBHBBB", data)
        return cls(frame_id, status, dest16, retries, discovery)


@dataclass(frozen=True)
class ReceivePacket:
    """0x90: RF data that arrived from a 64-bit/16-bit source."""

    source64: int
    data: bytes
    source16: int = UNKNOWN_16
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x90

    def __post_init__(self) -> None:
        _check_range("64-bit address", self.source64, 0, 2**64 - 1)
        _check_range("16-bit address", self.source16, 0, 0xFFFF)
        _check_range("receive options", self.options, 0, 255)

    def frame_data(self) -> bytes:
        head = struct.pack(">BQHB", self.FRAME_TYPE, self.source64, self.source16, self.options)
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 12, "receive packet")
        _, source64, source16, options = struct.unpack_from(">BQHB", data)
        return cls(source64, bytes(data[12:]), source16, options)


def _check_at_command(command: str) -> None:
    if len(command) != 2 or not command.isascii() or not command.isprintable():
        raise ProtocolError(
            f"AT command {command!r} must be two printable ASCII letters, e.g. 'AP'"
        )


@dataclass(frozen=True)
class ATCommand:
    """0x08: read (no parameter) or set a local AT parameter, e.g. AP, MY, ID."""

    frame_id: int
    command: str
    parameter: bytes = b""
    FRAME_TYPE: ClassVar[int] = 0x08

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_at_command(self.command)

    def frame_data(self) -> bytes:
        return bytes((self.FRAME_TYPE, self.frame_id)) + self.command.encode() + self.parameter

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 4, "AT command")
        return cls(data[1], data[2:4].decode("ascii", "replace"), bytes(data[4:]))


@dataclass(frozen=True)
class ATResponse:
    """0x88: the answer to an AT command (status 0 = OK), with the value read, if any."""

    frame_id: int
    command: str
    status: int = 0
    value: bytes = b""
    FRAME_TYPE: ClassVar[int] = 0x88

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_at_command(self.command)
        _check_range("AT status", self.status, 0, 255)

    def frame_data(self) -> bytes:
        head = bytes((self.FRAME_TYPE, self.frame_id)) + self.command.encode()
        return head + bytes((self.status,)) + self.value

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 5, "AT response")
        return cls(data[1], data[2:4].decode("ascii", "replace"), data[4], bytes(data[5:]))


@dataclass(frozen=True)
class ModemStatus:
    """0x8A: the module reports a reset (0 hardware, 1 watchdog), association and so on."""

    status: int
    FRAME_TYPE: ClassVar[int] = 0x8A

    def __post_init__(self) -> None:
        _check_range("modem status", self.status, 0, 255)

    @property
    def is_reset(self) -> bool:
        return self.status in MODEM_RESETS

    def frame_data(self) -> bytes:
        return bytes((self.FRAME_TYPE, self.status))

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _exact(data, 2, "modem status")
        return cls(data[1])


@dataclass(frozen=True)
class TX64Request:
    """0x00 (802.15.4 / Series 1): send at most 100 bytes to a 64-bit address."""

    frame_id: int
    dest64: int
    data: bytes
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x00

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_range("64-bit address", self.dest64, 0, 2**64 - 1)
        _check_range("transmit options", self.options, 0, 255)
        _check_payload(self.data, MAX_SERIES1_PAYLOAD)

    def frame_data(self) -> bytes:
        head = struct.pack(">BBQB", self.FRAME_TYPE, self.frame_id, self.dest64, self.options)
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 11, "TX (64-bit)")
        _, frame_id, dest64, options = struct.unpack_from(">BBQB", data)
        return cls(frame_id, dest64, bytes(data[11:]), options)


@dataclass(frozen=True)
class TX16Request:
    """0x01 (802.15.4 / Series 1): send at most 100 bytes to a 16-bit address (ATMY)."""

    frame_id: int
    dest16: int
    data: bytes
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x01

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_range("16-bit address", self.dest16, 0, 0xFFFF)
        _check_range("transmit options", self.options, 0, 255)
        _check_payload(self.data, MAX_SERIES1_PAYLOAD)

    def frame_data(self) -> bytes:
        head = struct.pack(">BBHB", self.FRAME_TYPE, self.frame_id, self.dest16, self.options)
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 5, "TX (16-bit)")
        _, frame_id, dest16, options = struct.unpack_from(">BBHB", data)
        return cls(frame_id, dest16, bytes(data[5:]), options)


@dataclass(frozen=True)
class RX64Packet:
    """0x80 (802.15.4): RF data from a 64-bit source, with the signal strength (-dBm)."""

    source64: int
    data: bytes
    rssi: int = 0
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x80

    def __post_init__(self) -> None:
        _check_range("64-bit address", self.source64, 0, 2**64 - 1)
        _check_range("RSSI", self.rssi, 0, 255)
        _check_range("receive options", self.options, 0, 255)

    def frame_data(self) -> bytes:
        head = struct.pack(">BQBB", self.FRAME_TYPE, self.source64, self.rssi, self.options)
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 11, "RX (64-bit)")
        _, source64, rssi, options = struct.unpack_from(">BQBB", data)
        return cls(source64, bytes(data[11:]), rssi, options)


@dataclass(frozen=True)
class RX16Packet:
    """0x81 (802.15.4): RF data from a 16-bit source, with the signal strength (-dBm)."""

    source16: int
    data: bytes
    rssi: int = 0
    options: int = 0
    FRAME_TYPE: ClassVar[int] = 0x81

    def __post_init__(self) -> None:
        _check_range("16-bit address", self.source16, 0, 0xFFFF)
        _check_range("RSSI", self.rssi, 0, 255)
        _check_range("receive options", self.options, 0, 255)

    def frame_data(self) -> bytes:
        head = struct.pack(">BHBB", self.FRAME_TYPE, self.source16, self.rssi, self.options)
        return head + self.data

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _need(data, 5, "RX (16-bit)")
        _, source16, rssi, options = struct.unpack_from(">BHBB", data)
        return cls(source16, bytes(data[5:]), rssi, options)


@dataclass(frozen=True)
class TXStatus:
    """0x89 (802.15.4): the answer to a 0x00/0x01 (0 success, 1 no ACK, 2 CCA, 3 purged)."""

    frame_id: int
    status: int
    FRAME_TYPE: ClassVar[int] = 0x89

    def __post_init__(self) -> None:
        _check_frame_id(self.frame_id)
        _check_range("status", self.status, 0, 255)

    def frame_data(self) -> bytes:
        return bytes((self.FRAME_TYPE, self.frame_id, self.status))

    @classmethod
    def from_frame_data(cls, data: bytes) -> Self:
        _exact(data, 3, "TX status")
        return cls(data[1], data[2])


AnyFrame = (
    TransmitRequest
    | TransmitStatus
    | ReceivePacket
    | ATCommand
    | ATResponse
    | ModemStatus
    | TX64Request
    | TX16Request
    | RX64Packet
    | RX16Packet
    | TXStatus
)
FRAME_CLASSES: dict[int, type[AnyFrame]] = {
    cls.FRAME_TYPE: cls
    for cls in (
        TransmitRequest,
        TransmitStatus,
        ReceivePacket,
        ATCommand,
        ATResponse,
        ModemStatus,
        TX64Request,
        TX16Request,
        RX64Packet,
        RX16Packet,
        TXStatus,
    )
}


def decode_frame_data(data: bytes) -> AnyFrame:
    """The frame value of `data` (frame type byte first); ProtocolError if it is not one."""
    if not data:
        raise ProtocolError("empty frame data: a frame has at least its type byte")
    cls = FRAME_CLASSES.get(data[0])
    if cls is None:
        raise ProtocolError(f"unknown frame type 0x{data[0]:02x}")
    return cls.from_frame_data(bytes(data))


# --- the envelope --------------------------------------------------------------------------


def checksum(frame_data: bytes) -> int:
    return 0xFF - (sum(frame_data) & 0xFF)


def escape(raw: bytes) -> bytes:
    """API mode 2: every special byte becomes 7D, byte ^ 0x20."""
    out = bytearray()
    for byte in raw:
        if byte in ESCAPED_BYTES:
            out += bytes((ESCAPE, byte ^ ESCAPE_XOR))
        else:
            out.append(byte)
    return bytes(out)


def envelope(frame_data: bytes, escaped: bool = True) -> bytes:
    """Start byte, length, `frame_data` and checksum; escaped after the start byte in mode 2."""
    if not 0 < len(frame_data) <= 0xFFFF:
        raise ProtocolError(f"frame data of {len(frame_data)} bytes cannot be framed")
    body = struct.pack(">H", len(frame_data)) + frame_data + bytes((checksum(frame_data),))
    return bytes((START,)) + (escape(body) if escaped else body)


def encode(frame: AnyFrame, escaped: bool = True) -> bytes:
    """The bytes of `frame` on the serial line, in API mode 2 (`escaped`) or 1."""
    return envelope(frame.frame_data(), escaped)


def decode(raw: bytes, escaped: bool = True) -> AnyFrame:
    """The one frame that `raw` holds, exactly; ProtocolError says what is wrong with it."""
    decoder = StreamDecoder(escaped)
    frames = decoder.feed(raw)
    stats = decoder.stats
    if len(frames) == 1 and stats.dropped == stats.noise_bytes == decoder.pending == 0:
        return frames[0]
    raise ProtocolError(f"expected exactly one well-formed frame, got {len(frames)} ({stats})")


# --- the streaming decoder ------------------------------------------------------------------


@dataclass(frozen=True)
class DecoderStats:
    """What a `StreamDecoder` has seen: frames decoded and everything it dropped."""

    frames: int = 0
    noise_bytes: int = 0  # bytes skipped while hunting for a start byte
    bad_checksum: int = 0
    bad_length: int = 0  # a length of 0 or > MAX_FRAME_DATA, or a frame cut by a new start
    invalid: int = 0  # a sound envelope whose frame data is not a frame we know

    @property
    def dropped(self) -> int:
        return self.bad_checksum + self.bad_length + self.invalid


_NEED_MORE, _OK, _BAD_CHECKSUM, _BAD_LENGTH, _CUT = range(5)


@dataclass
class StreamDecoder:
    """Feed it bytes as they come; it returns the frames completed so far. Never raises.

    In mode 2 a raw 7E always starts a frame, so a frame cut short (a wrong length, a lost
    byte) ends at the next start byte. In mode 1 a 7E may be data, so after a bad frame the
    hunt starts again one byte after its start byte.
    """

    escaped: bool = True
    _buffer: bytearray = field(default_factory=bytearray, repr=False)
    _counts: dict[str, int] = field(
        default_factory=lambda: dict.fromkeys(
            ("frames", "noise_bytes", "bad_checksum", "bad_length", "invalid"), 0
        )
    )

    @property
    def stats(self) -> DecoderStats:
        return DecoderStats(**self._counts)

    @property
    def pending(self) -> int:
        """Bytes held back, waiting for the rest of a frame."""
        return len(self._buffer)

    def feed(self, chunk: bytes) -> list[AnyFrame]:
        self._buffer += chunk
        frames: list[AnyFrame] = []
        pos = 0
        while True:
            start = self._buffer.find(START, pos)
            if start < 0:
                self._counts["noise_bytes"] += len(self._buffer) - pos
                pos = len(self._buffer)
                break
            self._counts["noise_bytes"] += start - pos
            outcome, end, data = self._scan(start)
            if outcome == _NEED_MORE:
                pos = start
                break
            pos = self._settle(outcome, start, end, data, frames)
        del self._buffer[:pos]
        return frames

    def _settle(
        self, outcome: int, start: int, end: int, data: bytes, frames: list[AnyFrame]
    ) -> int:
        """Count the outcome of one scanned frame; the position where the hunt goes on."""
        if outcome == _OK:
            try:
                frames.append(decode_frame_data(data))
                self._counts["frames"] += 1
            except ProtocolError:
                self._counts["invalid"] += 1
            return end
        if outcome == _CUT:
            self._counts["bad_length"] += 1
            return end
        self._counts["bad_length" if outcome == _BAD_LENGTH else "bad_checksum"] += 1
        return end if self.escaped and outcome == _BAD_CHECKSUM else start + 1

    def _scan(self, start: int) -> tuple[int, int, bytes]:
        """Unescape the frame that starts at `start`: (outcome, end position, frame data)."""
        buf, out = self._buffer, bytearray()
        i, need = start + 1, 3
        while len(out) < need:
            if i >= len(buf):
                return _NEED_MORE, i, b""
            byte = buf[i]
            if self.escaped and byte == START:
                return _CUT, i, b""
            if self.escaped and byte == ESCAPE:
                if i + 1 >= len(buf):
                    return _NEED_MORE, i, b""
                if buf[i + 1] == START:
                    return _CUT, i + 1, b""
                byte = buf[i + 1] ^ ESCAPE_XOR
                i += 1
            i += 1
            out.append(byte)
            if len(out) == 2:
                length = (out[0] << 8) | out[1]
                if not 0 < length <= MAX_FRAME_DATA:
                    return _BAD_LENGTH, i, b""
                need = length + 3
        data = bytes(out[2:-1])
        if checksum(data) != out[-1]:
            return _BAD_CHECKSUM, i, b""
        return _OK, i, data
