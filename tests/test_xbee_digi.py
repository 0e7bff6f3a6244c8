"""Interop with digi-xbee, Digi's own library: it parses the frames we build, we parse its."""

from __future__ import annotations

from typing import Any

import pytest

digi_packets = pytest.importorskip("digi.xbee.packets.common")
from digi.xbee.models.address import XBee16BitAddress, XBee64BitAddress  # noqa: E402
from digi.xbee.models.mode import OperatingMode  # noqa: E402
from digi.xbee.models.status import (  # noqa: E402
    ATCommandStatus,
    DiscoveryStatus,
    ModemStatus,
    TransmitStatus,
)
from digi.xbee.packets import common, raw  # noqa: E402
from digi.xbee.packets.base import XBeePacket  # noqa: E402
from digi.xbee.packets.factory import build_frame  # noqa: E402

from chaincatch.gateway import xbee  # noqa: E402

A64 = 0x0013A20040A1B27E
SPECIAL = bytes((0x7E, 0x7D, 0x11, 0x13))


def a64(value: int) -> XBee64BitAddress:
    return XBee64BitAddress(bytearray(value.to_bytes(8, "big")))


def a16(value: int) -> XBee16BitAddress:
    return XBee16BitAddress(bytearray(value.to_bytes(2, "big")))


def to_digi(frame: xbee.AnyFrame, mode: OperatingMode) -> Any:
    """The same frame built with digi-xbee's own constructors, field by field."""
    m = {"op_mode": mode}
    match frame:
        case xbee.TransmitRequest():
            return common.TransmitPacket(
                frame.frame_id,
                a64(frame.dest64),
                a16(frame.dest16),
                frame.radius,
                frame.options,
                bytearray(frame.data),
                **m,
            )
        case xbee.TransmitStatus():
            return common.TransmitStatusPacket(
                frame.frame_id,
                a16(frame.dest16),
                frame.retries,
                TransmitStatus.get(frame.status),
                DiscoveryStatus.get(frame.discovery),
                **m,
            )
        case xbee.ReceivePacket():
            return common.ReceivePacket(
                a64(frame.source64), a16(frame.source16), frame.options, bytearray(frame.data), **m
            )
        case xbee.ATCommand():
            return common.ATCommPacket(
                frame.frame_id, frame.command, bytearray(frame.parameter) or None, **m
            )
        case xbee.ATResponse():
            return common.ATCommResponsePacket(
                frame.frame_id,
                frame.command,
                ATCommandStatus.get(frame.status),
                bytearray(frame.value) or None,
                **m,
            )
        case xbee.ModemStatus():
            return common.ModemStatusPacket(ModemStatus.get(frame.status), **m)
        case xbee.TX64Request():
            return raw.TX64Packet(
                frame.frame_id, a64(frame.dest64), frame.options, bytearray(frame.data), **m
            )
        case xbee.TX16Request():
            return raw.TX16Packet(
                frame.frame_id, a16(frame.dest16), frame.options, bytearray(frame.data), **m
            )
        case xbee.RX64Packet():
            return raw.RX64Packet(
                a64(frame.source64), frame.rssi, frame.options, bytearray(frame.data), **m
            )
        case xbee.RX16Packet():
            return raw.RX16Packet(
                a16(frame.source16), frame.rssi, frame.options, bytearray(frame.data), **m
            )
        case xbee.TXStatus():
            return raw.TXStatusPacket(frame.frame_id, TransmitStatus.get(frame.status), **m)
    raise AssertionError(f"no digi-xbee twin for {frame!r}")


# Status codes are ones Digi's enums know; every type, special bytes in every field.
FRAMES: list[xbee.Frame] = [
    xbee.TransmitRequest(1, A64, b"move" + SPECIAL, 0xFFFE),
    xbee.TransmitRequest(0x7E, xbee.BROADCAST_64, SPECIAL * 10, 0x1311, radius=2, options=0x01),
    xbee.TransmitStatus(0x7D, 0x00, 0x7D33, retries=1, discovery=0x00),
    xbee.TransmitStatus(2, 0x21, 0xFFFE, retries=3, discovery=0x02),
    xbee.ReceivePacket(A64, b"\xc1\x82" + SPECIAL, 0x0011, options=0x01),
    xbee.ATCommand(0x11, "AP", b"\x02"),
    xbee.ATCommand(1, "MY"),
    xbee.ATResponse(0x13, "MY", 0, b"\x00\x01"),
    xbee.ATResponse(4, "ZZ", 2),
    xbee.ModemStatus(0x00),
    xbee.ModemStatus(0x01),
    xbee.ModemStatus(0x06),
    xbee.TX64Request(3, A64, b"5"),
    xbee.TX64Request(4, 1, bytes(range(100))),
    xbee.TX16Request(5, 0x7E7D, b"8", options=0x01),
    xbee.RX64Packet(A64, b"2" + SPECIAL, rssi=0x28, options=0x02),
    xbee.RX16Packet(0x0001, b"\x7e\x7e", rssi=0x7D),
    xbee.TXStatus(0x7E, 0x01),
    xbee.TXStatus(1, 0x00),
    xbee.TXStatus(2, 0x02),
]
HOST_ONLY = {0x00, 0x01}  # digi-xbee's factory never reads TX requests from a port
MODES = [(True, OperatingMode.ESCAPED_API_MODE), (False, OperatingMode.API_MODE)]


def test_the_table_covers_every_frame_type() -> None:
    assert {f.FRAME_TYPE for f in FRAMES} == set(xbee.FRAME_CLASSES)


@pytest.mark.parametrize(("escaped", "mode"), MODES, ids=["api2", "api1"])
@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: type(f).__name__)
def test_digi_parses_the_frames_we_build(
    frame: xbee.AnyFrame, escaped: bool, mode: OperatingMode
) -> None:
    ours = xbee.encode(frame, escaped)
    twin = to_digi(frame, mode)
    # digi-xbee unescapes while it reads the port, then parses the unescaped frame.
    unescaped = bytearray(ours[:1]) + XBeePacket.unescape_data(ours[1:]) if escaped else ours
    parsed = type(twin).create_packet(bytearray(unescaped), mode)
    if frame.FRAME_TYPE not in HOST_ONLY:
        assert type(build_frame(bytearray(unescaped), mode)) is type(twin)
    assert bytes(parsed.get_frame_spec_data()) == frame.frame_data()
    assert bytes(parsed.output(escaped=escaped)) == ours
    assert parsed == twin


@pytest.mark.parametrize(("escaped", "mode"), MODES, ids=["api2", "api1"])
@pytest.mark.parametrize("frame", FRAMES, ids=lambda f: type(f).__name__)
def test_we_parse_the_frames_digi_builds(
    frame: xbee.AnyFrame, escaped: bool, mode: OperatingMode
) -> None:
    theirs = bytes(to_digi(frame, mode).output(escaped=escaped))
    assert xbee.decode(theirs, escaped) == frame
    decoder = xbee.StreamDecoder(escaped)
    assert decoder.feed(theirs[:3]) + decoder.feed(theirs[3:]) == [frame]


def test_digi_checksum_and_escaping_agree_on_every_special_byte() -> None:
    for value in sorted(xbee.ESCAPED_BYTES):
        frame = xbee.TX16Request(value, value << 8 | value, bytes((value,)) * 3, options=value)
        twin = to_digi(frame, OperatingMode.ESCAPED_API_MODE)
        assert bytes(twin.output(escaped=True)) == xbee.encode(frame, escaped=True)
        assert twin.get_checksum() == xbee.checksum(frame.frame_data())


@pytest.mark.timeout(30)
def test_digi_as_the_host_talks_to_our_emulated_base_station_over_a_real_pty() -> None:
    """digi-xbee's own serial reader and writer, API mode 2, against our emulator on a pty."""
    from digi.xbee.serial import XBeeSerialPort

    from chaincatch.gateway.config import radio_config_from_dict
    from chaincatch.gateway.drivers import GridStart, GridStarted, decode_grid, encode_grid
    from chaincatch.gateway.emulator import Emulator, Faults, PtyEndpoint, RadioNetwork

    cfg = radio_config_from_dict({"robots": {"g": {"driver": "grid", "address16": "7E11"}}})
    network = RadioNetwork(cfg, Faults(split_replies=0.0), baud=115200)
    mode = OperatingMode.ESCAPED_API_MODE
    with Emulator(network, PtyEndpoint()) as emulator:
        emulator.start_thread(max_s=20)
        port = XBeeSerialPort(115200, emulator.url, timeout=0.2)
        port.open()
        try:
            start = encode_grid(GridStart(4, 7, 126, "catcher"))  # 126 = 7E: escaped
            port.write_frame(
                raw.TX16Packet(0x13, a16(0x7E11), 0, bytearray(start), op_mode=mode).output(
                    escaped=True
                )
            )
            got = []
            for _ in range(20):
                frame = port.wait_for_frame(mode)
                if frame is not None:
                    got.append(build_frame(frame, mode))
                if len(got) == 2:
                    break
        finally:
            port.close()
    rx, status = sorted(got, key=lambda p: type(p).__name__)
    assert isinstance(rx, raw.RX16Packet) and bytes(rx.x16bit_source_addr.address) == b"\x7e\x11"
    assert decode_grid(bytes(rx.rf_data)) == GridStarted(4, 7, 126)
    assert isinstance(status, raw.TXStatusPacket) and status.frame_id == 0x13
    assert status.transmit_status == TransmitStatus.SUCCESS
