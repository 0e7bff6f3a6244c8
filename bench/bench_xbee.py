"""Benchmark of the XBee path: the frame codec, and one cycle's moves for 6 robots.

1. Frames encoded and decoded per second (API mode 2, a 0x01 TX with a grid MOVE, and the
   stream decoder on a long run of mixed frames).
2. The time one cycle's moves for 6 robots (grid firmware, instant moves) take from
   `send_moves` to the last "move done", through the real emulator on a real pty, at 9600
   and at 115200 baud. Beside it, computed in the same run from the bytes that cycle really
   put on the line, the serial line's own limit: 10 bits a byte, both directions at once
   (full duplex), so limit = max(bytes out, bytes in) x 10 / baud. Figures are printed as
   ratios to that limit (1.0 = the line itself is the bottleneck).
3. With `--game`: a whole game of 6 agents on a 20x20 arena through
   `play --hardware emulated` (coordinator, agents, `chaincatch gateway` and `emulate-radio`
   as processes, over Zenoh on 127.0.0.1) at 9600 and 115200 baud: the coordinator's mean
   wait per cycle for the moves-done report, beside the gateway-only cycle of part 2.

    .venv/bin/python bench/bench_xbee.py
    .venv/bin/python bench/bench_xbee.py --cycles 20
    .venv/bin/python bench/bench_xbee.py --game
"""

from __future__ import annotations

import argparse
import statistics
import time

from chaincatch.gateway import xbee
from chaincatch.gateway.config import RadioConfig, radio_config_from_dict
from chaincatch.gateway.drivers import GridMove, encode_grid
from chaincatch.gateway.emulator import BITS_PER_BYTE, Emulator, PtyEndpoint, RadioNetwork
from chaincatch.gateway.gateway import Gateway

ROBOTS = 6
MOVES = [(1, 0), (0, 1), (-1, 0), (0, -1)]


def sample_frames() -> list[xbee.AnyFrame]:
    move = encode_grid(GridMove(3, 0x7E11, 1, -1))
    return [
        xbee.TX16Request(7, 0x0003, move),
        xbee.TXStatus(7, 0),
        xbee.RX16Packet(0x0003, move, rssi=40),
        xbee.TransmitRequest(0x7D, 0x0013A20040A1B27E, move),
        xbee.TransmitStatus(0x7D, 0),
        xbee.ReceivePacket(0x0013A20040A1B27E, move),
    ]


def codec_rates(n: int) -> tuple[float, float, float]:
    """(encodes/s, one-shot decodes/s, stream-decoded frames/s) in API mode 2."""
    frames = sample_frames() * (n // 6)
    start = time.perf_counter()
    raws = [xbee.encode(f) for f in frames]
    encode_rate = len(frames) / (time.perf_counter() - start)
    start = time.perf_counter()
    for raw in raws:
        xbee.decode(raw)
    decode_rate = len(raws) / (time.perf_counter() - start)
    stream = b"".join(raws)
    decoder = xbee.StreamDecoder()
    start = time.perf_counter()
    for i in range(0, len(stream), 64):  # as a serial port delivers it: in reads of 64 bytes
        decoder.feed(stream[i : i + 64])
    stream_rate = decoder.stats.frames / (time.perf_counter() - start)
    assert decoder.stats.frames == len(frames)
    return encode_rate, decode_rate, stream_rate


def six_grid_robots(baud: int) -> RadioConfig:
    robots = {f"robot-{i}": {"driver": "grid", "address16": i + 1} for i in range(ROBOTS)}
    return radio_config_from_dict({"radio": {"baud": baud}, "robots": robots})


def cycle_times(baud: int, cycles: int) -> list[tuple[float, float]]:
    """Per cycle: (measured seconds, line-limit seconds for the bytes it exchanged)."""
    cfg = six_grid_robots(baud)
    names = [r.name for r in cfg.robots]
    out: list[tuple[float, float]] = []
    with Emulator(RadioNetwork(cfg, baud=baud), PtyEndpoint()) as emulator:
        emulator.start_thread(max_s=600)
        with Gateway.open(emulator.url, cfg, baud=baud) as gateway:
            gateway.start_game([(n, i, 10 + 5 * i, 10, "escapee") for i, n in enumerate(names)])
            gateway.wait_cycle(0, timeout_s=30)
            for cycle in range(1, cycles + 1):
                port = gateway.port
                written, read = port.bytes_written, port.bytes_read
                start = time.perf_counter()
                gateway.send_moves(cycle, {n: MOVES[cycle % 4] for n in names})
                results = gateway.wait_cycle(cycle, timeout_s=30)
                took = time.perf_counter() - start
                assert len(results) == ROBOTS, results
                line_bytes = max(port.bytes_written - written, port.bytes_read - read)
                out.append((took, line_bytes * BITS_PER_BYTE / baud))
    return out


def hardware_game(baud: int, seed: int = 3) -> tuple[int, float, float]:
    """A whole hardware game: (cycles, mean barrier wait per cycle in s, wall time in s)."""
    from chaincatch.deploy.hardware_play import HardwareOptions, play_with_emulated_radio
    from chaincatch.protocol.params import make_params

    params = make_params(agents=ROBOTS, width=20, height=20, seed=seed)
    start = time.perf_counter()
    outcome, codes = play_with_emulated_radio(
        params, hardware=HardwareOptions(baud=baud, barrier_timeout=30)
    )
    wall = time.perf_counter() - start
    assert all(code == 0 for code in codes.values()), codes
    stats = outcome.robots
    assert stats is not None
    assert stats.reported == stats.cycles == outcome.played and stats.missed == 0, stats
    return outcome.played, stats.wait_s / stats.cycles, wall


def main(cycles: int = 10, frames: int = 60_000, game: bool = False) -> None:
    enc, dec, stream = codec_rates(frames)
    print(
        f"codec (API mode 2): encode {enc:,.0f} frames/s, decode {dec:,.0f} frames/s, "
        f"stream decoder {stream:,.0f} frames/s"
    )
    print(f"one cycle, {ROBOTS} robots (grid firmware), through the emulated radio on a pty:")
    print(
        f"{'baud':>7} {'measured ms':>12} {'line limit ms':>14} {'ratio':>6}  (median of "
        f"{cycles} cycles; limit = max(bytes out, bytes in) x 10 / baud)"
    )
    for baud in (9600, 115200):
        times = cycle_times(baud, cycles)
        measured = statistics.median(t for t, _ in times)
        limit = statistics.median(b for _, b in times)
        print(f"{baud:>7} {measured * 1e3:>12.1f} {limit * 1e3:>14.1f} {measured / limit:>6.2f}")
    if game:
        print(
            f"a whole game, {ROBOTS} agents on 20x20, play --hardware emulated (processes, "
            "Zenoh on 127.0.0.1):"
        )
        print(f"{'baud':>7} {'cycles':>7} {'mean wait ms':>13} {'wall s':>7}")
        for baud in (9600, 115200):
            played, wait, wall = hardware_game(baud)
            print(f"{baud:>7} {played:>7} {wait * 1e3:>13.1f} {wall:>7.1f}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=10)
    parser.add_argument("--frames", type=int, default=60_000)
    parser.add_argument(
        "--game", action="store_true", help="also time whole hardware games (processes, Zenoh)"
    )
    args = parser.parse_args()
    main(args.cycles, args.frames, args.game)
