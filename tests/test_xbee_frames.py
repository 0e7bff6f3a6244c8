"""Round trips of every XBee API frame type in API modes 1 and 2, known vectors, validation."""

from __future__ import annotations

import pytest

from chaincatch.errors import ProtocolError
from chaincatch.gateway import xbee
from chaincatch.gateway.xbee import (
    ATCommand,
    ATResponse,
    ModemStatus,
    ReceivePacket,
    RX16Packet,
    RX64Packet,
    TransmitRequest,
    TransmitStatus,
    TX16Request,
    TX64Request,
    TXStatus,
    decode,
    decode_frame_data,
    encode,
)

ADDR64 = 0x0013A20040A1B27E  # ends in 7E: escaped in mode 2
SPECIAL = bytes((0x7E, 0x7D, 0x11, 0x13))

FRAMES: list[xbee.Frame] = [
    TransmitRequest(1, ADDR64, b"\x01\x02hello", 0xFFFE),
    TransmitRequest(255, xbee.BROADCAST_64, SPECIAL * 4, 0x1311, radius=3, options=0x08),
    TransmitRequest(0, 0, b""),
    TransmitStatus(0x7D, xbee.TX_SUCCESS, 0x7D33, retries=2, discovery=1),
    TransmitStatus(9, xbee.TX_NETWORK_ACK_FAILURE),
    ReceivePacket(ADDR64, b"\xc1\x82" + SPECIAL, 0x0011, options=0x01),
    ReceivePacket(1, b""),
    ATCommand(0x11, "AP", b"\x02"),
    ATCommand(1, "MY"),
    ATResponse(0x13, "MY", 0, b"\x00\x01"),
    ATResponse(2, "ZZ", 2),
    ModemStatus(xbee.MODEM_HARDWARE_RESET),
    ModemStatus(0x7E),
    TX64Request(3, ADDR64, b"5"),
    TX64Request(4, 1, bytes(100)),
    TX16Request(5, 0x7E7D, b"8", options=0x01),
    TX16Request(0, 0xFFFF, SPECIAL * 25),
    RX64Packet(ADDR64, b"2", rssi=0x28, options=0x02),
    RX16Packet(0x0001, b"\x7e\x7e", rssi=0x7D),
    RX16Packet(0x1313, b""),
    TXStatus(0x7E, xbee.TX_NO_ACK),
    TXStatus(1, xbee.TX_SUCCESS),
]


@pytest.mark.parametrize("escaped", [True, False], ids=["api2", "api1"])
@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{type(f).__name__}")
def test_round_trip(frame: xbee.AnyFrame, escaped: bool) -> None:
    raw = encode(frame, escaped)
    assert raw[0] == xbee.START
    assert decode(raw, escaped) == frame
    assert decode_frame_data(frame.frame_data()) == frame


def test_every_frame_type_spec_names_is_in_the_table() -> None:
    spec_types = {0x10, 0x8B, 0x90, 0x08, 0x88, 0x8A, 0x00, 0x01, 0x80, 0x81, 0x89}
    assert set(xbee.FRAME_CLASSES) == spec_types
    assert {f.FRAME_TYPE for f in FRAMES} == spec_types


@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: f"{type(f).__name__}")
def test_mode_2_never_shows_a_special_byte_after_the_start(frame: xbee.AnyFrame) -> None:
    raw = encode(frame, escaped=True)
    assert not set(raw[1:]) & {0x7E, 0x11, 0x13}
    unescaped = encode(frame, escaped=False)
    length = int.from_bytes(unescaped[1:3], "big")
    assert length == len(frame.frame_data()) == len(unescaped) - 4
    assert (sum(unescaped[3:]) & 0xFF) == 0xFF  # frame data plus checksum sum to FF


def test_known_vectors_from_digi_guides() -> None:
    # AT command NI, frame id 1 (Digi's XBee API frame examples).
    assert encode(ATCommand(1, "NI"), escaped=False) == bytes.fromhex("7E000408014E495F")
    # Escaping: the byte 11 in the data goes as 7D 31, length and checksum over raw bytes.
    assert xbee.envelope(bytes((0x23, 0x11)), escaped=True) == bytes.fromhex("7E0002237D31CB")
    assert xbee.envelope(bytes((0x23, 0x11)), escaped=False) == bytes.fromhex("7E00022311CB")


@pytest.mark.parametrize(
    "make",
    [
        lambda: TransmitRequest(256, 1, b""),
        lambda: TransmitRequest(-1, 1, b""),
        lambda: TransmitRequest(1, 2**64, b""),
        lambda: TransmitRequest(1, 1, bytes(256)),
        lambda: TX64Request(1, 1, bytes(101)),
        lambda: TX16Request(1, 1, bytes(101)),
        lambda: TX16Request(1, 0x10000, b""),
        lambda: ATCommand(1, "A"),
        lambda: ATCommand(1, "AP!"),
        lambda: ModemStatus(256),
        lambda: TXStatus(1, 300),
    ],
)
def test_bad_fields_are_refused_with_a_protocol_error(make: object) -> None:
    with pytest.raises(ProtocolError):
        make()  # type: ignore[operator]


def test_series_1_payload_limit_is_100_bytes() -> None:
    assert len(TX16Request(1, 1, bytes(100)).data) == 100
    with pytest.raises(ProtocolError, match="at most 100"):
        TX16Request(1, 1, bytes(101))


@pytest.mark.parametrize(
    "data",
    [
        b"",
        b"\x42",  # unknown type
        bytes((0x8B, 1, 0, 0)),  # transmit status too short
        bytes((0x8B, 1, 0, 0, 0, 0, 0, 0)),  # ... too long
        bytes((0x89, 1)),
        bytes((0x8A,)),
        bytes((0x10, 1, 0)),
        bytes((0x08, 1, 0x41)),
        bytes((0x88, 1, 0xFF, 0xFE, 0)),  # command not ASCII
        bytes((0x81, 0, 1)),
    ],
)
def test_bad_frame_data_raises_protocol_error(data: bytes) -> None:
    with pytest.raises(ProtocolError):
        decode_frame_data(data)


def test_decode_rejects_bad_checksum_trailing_bytes_and_partial_frames() -> None:
    raw = encode(TXStatus(1, 0))
    with pytest.raises(ProtocolError):
        decode(raw[:-1] + bytes(((raw[-1] + 1) & 0xFF,)))
    with pytest.raises(ProtocolError):
        decode(raw + b"\x00")
    with pytest.raises(ProtocolError):
        decode(raw[:-1])
    with pytest.raises(ProtocolError):
        decode(raw + raw)


def test_frames_are_immutable() -> None:
    frame = TXStatus(1, 0)
    with pytest.raises(AttributeError):
        frame.status = 1  # type: ignore[misc]
