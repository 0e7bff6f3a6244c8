"""The streaming decoder under noise, split reads, bad lengths and checksums (Hypothesis)."""

from __future__ import annotations

import itertools
import struct

from hypothesis import assume, given, settings
from hypothesis import strategies as st

from chaincatch.gateway import xbee
from chaincatch.gateway.xbee import StreamDecoder, encode

frame_ids = st.integers(0, 255)
addr64 = st.integers(0, 2**64 - 1)
addr16 = st.integers(0, 0xFFFF)
byte = st.integers(0, 255)
payload = st.binary(max_size=100)

frames = st.one_of(
    st.builds(xbee.TransmitRequest, frame_ids, addr64, payload, addr16, byte, byte),
    st.builds(xbee.TransmitStatus, frame_ids, byte, addr16, byte, byte),
    st.builds(xbee.ReceivePacket, addr64, payload, addr16, byte),
    st.builds(xbee.ATCommand, frame_ids, st.sampled_from(["AP", "MY", "ID", "BD"]), payload),
    st.builds(xbee.ATResponse, frame_ids, st.sampled_from(["AP", "MY"]), byte, payload),
    st.builds(xbee.ModemStatus, byte),
    st.builds(xbee.TX64Request, frame_ids, addr64, payload, byte),
    st.builds(xbee.TX16Request, frame_ids, addr16, payload, byte),
    st.builds(xbee.RX64Packet, addr64, payload, byte, byte),
    st.builds(xbee.RX16Packet, addr16, payload, byte, byte),
    st.builds(xbee.TXStatus, frame_ids, byte),
)
modes = st.booleans()
quiet_noise = st.binary(max_size=12).map(lambda b: b.replace(b"\x7e", b""))


def feed_in_pieces(decoder: StreamDecoder, stream: bytes, cuts: list[int]) -> list[xbee.AnyFrame]:
    out: list[xbee.AnyFrame] = []
    points = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    for a, b in itertools.pairwise(points):
        out += decoder.feed(stream[a:b])
    return out


def with_checksum(raw_unescaped: bytes, escaped: bool) -> bytes:
    body = raw_unescaped[1:]
    return bytes((xbee.START,)) + (xbee.escape(body) if escaped else body)


@settings(max_examples=150, deadline=None)
@given(st.lists(frames, max_size=8), modes, st.lists(st.integers(0, 10_000), max_size=30))
def test_split_at_any_byte_gives_the_same_frames(
    items: list[xbee.AnyFrame], escaped: bool, cuts: list[int]
) -> None:
    stream = b"".join(encode(f, escaped) for f in items)
    decoder = StreamDecoder(escaped)
    assert feed_in_pieces(decoder, stream, cuts) == items
    assert decoder.stats == xbee.DecoderStats(frames=len(items))
    assert decoder.pending == 0


@settings(max_examples=40, deadline=None)
@given(frames, modes)
def test_every_single_split_point(frame: xbee.AnyFrame, escaped: bool) -> None:
    raw = encode(frame, escaped)
    for cut in range(len(raw) + 1):
        decoder = StreamDecoder(escaped)
        assert decoder.feed(raw[:cut]) + decoder.feed(raw[cut:]) == [frame]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(quiet_noise, frames), max_size=8), modes, quiet_noise)
def test_noise_between_frames_is_counted_and_skipped(
    items: list[tuple[bytes, xbee.AnyFrame]], escaped: bool, tail: bytes
) -> None:
    stream = b"".join(noise + encode(f, escaped) for noise, f in items) + tail
    decoder = StreamDecoder(escaped)
    assert decoder.feed(stream) == [f for _, f in items]
    assert decoder.stats.noise_bytes == sum(len(n) for n, _ in items) + len(tail)
    assert decoder.stats.dropped == 0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=2000), modes, st.lists(st.integers(0, 5000), max_size=20))
def test_random_bytes_never_raise(stream: bytes, escaped: bool, cuts: list[int]) -> None:
    decoder = StreamDecoder(escaped)
    decoded = feed_in_pieces(decoder, stream, cuts)
    stats = decoder.stats
    assert stats.frames == len(decoded)
    assert decoder.pending <= xbee.MAX_FRAME_DATA * 2 + 8


def corrupt_checksum(frame: xbee.AnyFrame, escaped: bool, delta: int) -> bytes:
    raw = bytearray(encode(frame, escaped=False))
    raw[-1] = (raw[-1] + delta) & 0xFF
    return with_checksum(bytes(raw), escaped)


def corrupt_length(frame: xbee.AnyFrame, escaped: bool, length: int) -> bytes:
    raw = bytearray(encode(frame, escaped=False))
    raw[1:3] = struct.pack(">H", length)
    return with_checksum(bytes(raw), escaped)


def coincidental(raw: bytes, length: int) -> bool:
    """Whether a wrong length lands on a byte that happens to be a right checksum.

    `raw` is the unescaped damaged frame followed by what comes after it on the line.
    """
    data = raw[3 : 3 + length]
    return len(raw) >= length + 4 and xbee.checksum(data) == raw[3 + length]


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            frames,
            st.sampled_from(["ok", "checksum", "length"]),
            st.integers(1, 255),
            st.integers(0, 400),
        ),
        min_size=1,
        max_size=8,
    ),
    modes,
)
def test_bad_checksums_and_lengths_are_dropped_and_counted(
    items: list[tuple[xbee.AnyFrame, str, int, int]], escaped: bool
) -> None:
    segments, good = [], []
    for frame, damage, delta, length in items:
        if damage == "ok":
            segments.append(encode(frame, escaped))
            good.append(frame)
        elif damage == "checksum":
            segments.append(corrupt_checksum(frame, escaped, delta))
        else:
            assume(length != len(frame.frame_data()))
            segments.append(corrupt_length(frame, escaped, length))
    if not escaped:  # in mode 1 a 7E inside a (damaged) frame may look like a start byte
        assume(all(xbee.START not in segment[1:] for segment in segments))
    sentinel = xbee.ModemStatus(0x02)
    padding = bytes(xbee.MAX_FRAME_DATA + 4) if not escaped else b""
    tail = padding + encode(sentinel, escaped)
    for i, (frame, damage, _, length) in enumerate(items):
        own = corrupt_length(frame, False, length)
        after = b"" if escaped else b"".join(segments[i + 1 :]) + tail
        assume(damage != "length" or not coincidental(own + after, length))
    decoder = StreamDecoder(escaped)
    decoded = decoder.feed(b"".join(segments) + tail)
    assert decoded == [*good, sentinel]
    damaged = sum(1 for _, damage, _, _ in items if damage != "ok")
    assert decoder.stats.bad_checksum + decoder.stats.bad_length == damaged
    assert decoder.stats.invalid == 0


def test_a_frame_cut_short_by_a_new_start_byte_is_counted_in_mode_2() -> None:
    first = encode(xbee.TXStatus(1, 0))
    second = encode(xbee.TXStatus(2, 0))
    decoder = StreamDecoder(escaped=True)
    assert decoder.feed(first[:4] + second) == [xbee.TXStatus(2, 0)]
    assert decoder.stats.bad_length == 1


def test_a_sound_envelope_around_an_unknown_frame_is_counted_invalid() -> None:
    decoder = StreamDecoder()
    assert decoder.feed(xbee.envelope(b"\x42\x01\x02") + encode(xbee.TXStatus(3, 0))) == [
        xbee.TXStatus(3, 0)
    ]
    assert decoder.stats.invalid == 1
