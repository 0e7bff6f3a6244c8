"""The emulated base station without I/O: serial timing, answers, faults, never a raise."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from chaincatch.gateway import xbee
from chaincatch.gateway.config import radio_config_from_dict
from chaincatch.gateway.drivers import GridMove, GridStart, encode_grid
from chaincatch.gateway.emulator import BITS_PER_BYTE, RESET_TIME_S, Faults, RadioNetwork

CONFIG = radio_config_from_dict(
    {
        "robots": {
            "fb": {"driver": "firebird", "address16": 1},
            "g1": {"driver": "grid", "address64": "0013A20040000002"},
        }
    }
)


def drain(net: RadioNetwork, until: float) -> list[xbee.AnyFrame]:
    return xbee.StreamDecoder().feed(net.to_host(until))


def test_a_status_takes_the_line_time_of_both_frames() -> None:
    net = RadioNetwork(CONFIG, baud=9600)
    tx = xbee.encode(xbee.TX16Request(1, 1, b"8"))
    net.from_host(tx, 0.0)
    status = xbee.encode(xbee.TXStatus(1, 0))
    echo = xbee.encode(xbee.RX16Packet(1, b"8", rssi=40))
    byte_s = BITS_PER_BYTE / 9600
    first_done = (len(tx) + len(echo)) * byte_s
    assert drain(net, first_done - 1e-6) == []
    frames = drain(net, (len(tx) + len(echo) + len(status)) * byte_s + 1e-9)
    assert frames == [xbee.RX16Packet(1, b"8", rssi=40), xbee.TXStatus(1, 0)]


def test_the_base_station_answers_at_commands() -> None:
    net = RadioNetwork(CONFIG, baud=115200)
    net.from_host(xbee.encode(xbee.ATCommand(5, "AP")), 0.0)
    net.from_host(xbee.encode(xbee.ATCommand(6, "XX")), 0.0)
    assert drain(net, 1.0) == [xbee.ATResponse(5, "AP", 0, b"\x02"), xbee.ATResponse(6, "XX", 2)]


def test_unknown_addresses_and_dead_robots_get_no_ack() -> None:
    net = RadioNetwork(CONFIG, Faults(dead=frozenset({"g1"})), baud=115200)
    net.from_host(xbee.encode(xbee.TX16Request(1, 77, b"x")), 0.0)
    net.from_host(xbee.encode(xbee.TX64Request(2, 0x0013A20040000002, b"x")), 0.0)
    net.from_host(xbee.encode(xbee.TX64Request(0, 0x0013A20040000002, b"x")), 0.0)  # no status
    assert drain(net, 1.0) == [xbee.TXStatus(1, xbee.TX_NO_ACK), xbee.TXStatus(2, xbee.TX_NO_ACK)]


def test_a_reset_loses_what_was_queued_is_deaf_then_says_so() -> None:
    net = RadioNetwork(CONFIG, Faults(latency_s=0.5), baud=115200)
    net.from_host(xbee.encode(xbee.TX16Request(1, 1, b"8")), 0.0)
    net.reset(0.01)
    net.from_host(xbee.encode(xbee.TX16Request(2, 1, b"5")), 0.02)  # while it reboots: lost
    assert drain(net, 5.0) == [xbee.ModemStatus(xbee.MODEM_HARDWARE_RESET)]
    assert net.stats.resets == 1 and net.next_output_at() is None
    assert RESET_TIME_S > 0.01


def test_zigbee_frames_get_zigbee_answers() -> None:
    cfg = radio_config_from_dict(
        {
            "radio": {"frames": "zigbee"},
            "robots": {"g1": {"driver": "grid", "address64": "0013A20040000002"}},
        }
    )
    net = RadioNetwork(cfg, Faults(split_replies=0.0), baud=115200)
    start = encode_grid(GridStart(1, 3, 4, "escapee"))
    net.from_host(xbee.encode(xbee.TransmitRequest(9, 0x0013A20040000002, start)), 0.0)
    frames = drain(net, 1.0)
    assert isinstance(frames[0], xbee.ReceivePacket) and frames[0].source64 == 0x0013A20040000002
    assert frames[1] == xbee.TransmitStatus(9, 0, xbee.UNKNOWN_16)


host_frames = st.lists(
    st.one_of(
        st.builds(
            xbee.TX16Request,
            st.integers(0, 255),
            st.sampled_from([1, 2, 77]),
            st.binary(max_size=40),
        ),
        st.builds(
            xbee.TX64Request,
            st.integers(0, 255),
            st.sampled_from([0x0013A20040000002, 5]),
            st.one_of(
                st.binary(max_size=30),
                st.just(encode_grid(GridStart(1, 3, 4, "chain"))),
                st.just(encode_grid(GridMove(1, 1, 1, 0))),
            ),
        ),
        st.builds(xbee.ATCommand, st.integers(0, 255), st.sampled_from(["AP", "MY", "ZZ"])),
    ),
    max_size=12,
)


@settings(max_examples=100, deadline=None)
@given(host_frames, st.binary(max_size=300), st.floats(0, 0.3))
def test_whatever_the_host_sends_the_network_never_raises(
    frames: list[xbee.AnyFrame], noise: bytes, loss: float
) -> None:
    net = RadioNetwork(
        CONFIG, Faults(loss=loss, corrupt=0.2, noise=0.2, tx_fail=0.2, seed=1), baud=115200
    )
    stream = noise + b"".join(xbee.encode(f) for f in frames)
    for i in range(0, len(stream), 7):
        net.from_host(stream[i : i + 7], i * 1e-4)
    decoder = xbee.StreamDecoder()
    decoder.feed(net.to_host(100.0))
    assert decoder.stats.frames + decoder.stats.dropped >= 0
