"""Benchmark of MCAP recordings beside the JSONL trace, in the same run: size and cost.

For 10 and 100 agents, one game is played once (simulate, in process) and its frames kept;
then the same frames are written again and again, alternately as the JSONL trace
(`--trace`: coordinator/trace.py) and as the MCAP file (`--mcap`: protocol/foxglove_frames.py,
foxglove-sdk's writer, zstd chunks). Prints each file's size and its writing cost per
cycle (median of the repeats), and the MCAP figures as ratios to the trace's, which is
the baseline. The game's own cost per cycle (deciding and judging, simulate) is printed
too, for scale. Machines are noisy: read the ratios.

    python bench/bench_mcap.py [--repeats 7] [--max-steps 600]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from chaincatch.coordinator.engine import play_game
from chaincatch.coordinator.trace import TraceWriter, header_line, step_line
from chaincatch.protocol.foxglove_frames import FixedTimeline, McapRecording
from chaincatch.protocol.params import make_params

RUNS = [10, 100]


def game_frames(agents: int, max_steps: int) -> tuple[list[dict[str, Any]], float]:
    """The game's frames (header, steps, result) and the game's own seconds per cycle."""
    frames: list[dict[str, Any]] = []
    params = make_params(agents=agents, seed=1, max_steps=max_steps)
    started = time.perf_counter()
    result, _ = play_game(
        params,
        on_start=lambda s: frames.append(header_line(s)),
        on_cycle=lambda c: frames.append(step_line(c)),
    )
    took = time.perf_counter() - started
    frames.append({"type": "result", **result})
    return frames, took / (len(frames) - 2)


def write_trace(frames: list[dict[str, Any]], path: Path) -> float:
    started = time.perf_counter()
    with TraceWriter(path) as trace:
        for frame in frames:
            trace.write(frame)
    return time.perf_counter() - started


def write_mcap(frames: list[dict[str, Any]], path: Path) -> float:
    started = time.perf_counter()
    with McapRecording(path, FixedTimeline()) as recording:
        for frame in frames:
            recording.frame(frame)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--max-steps", type=int, default=600)
    args = parser.parse_args()
    print(
        f"{'agents':>6} {'cycles':>6} | {'trace kB':>8} {'µs/cycle':>8} | "
        f"{'MCAP kB':>8} {'µs/cycle':>8} | {'size ×':>6} {'cost ×':>6} | {'game µs/cycle':>13}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for agents in RUNS:
            frames, game_s = game_frames(agents, args.max_steps)
            cycles = len(frames) - 2
            trace, mcap = Path(tmp) / "t.jsonl", Path(tmp) / "t.mcap"
            trace_s, mcap_s = [], []
            for _ in range(args.repeats):  # alternated, so that drift hits both alike
                trace_s.append(write_trace(frames, trace))
                mcap_s.append(write_mcap(frames, mcap))
            t_us = statistics.median(trace_s) / cycles * 1e6
            m_us = statistics.median(mcap_s) / cycles * 1e6
            t_kb, m_kb = trace.stat().st_size / 1024, mcap.stat().st_size / 1024
            print(
                f"{agents:>6} {cycles:>6} | {t_kb:>8.1f} {t_us:>8.1f} | {m_kb:>8.1f} "
                f"{m_us:>8.1f} | {m_kb / t_kb:>6.2f} {m_us / t_us:>6.1f} | {game_s * 1e6:>13.1f}"
            )


if __name__ == "__main__":
    main()
