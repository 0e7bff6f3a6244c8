"""`chaincatch export TRACE --mcap FILE`: a recorded game (a `--trace` file) as an MCAP file.

The trace is checked line by line as `replay` checks it (replay.py), then every line goes
through the channels of a live recording (protocol/foxglove_frames.py) on a fixed timeline:
cycle k at k x 0.1 s, so Foxglove plays it at 10 cycles a second.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from chaincatch.checks import new_file
from chaincatch.errors import ConfigError
from chaincatch.monitor.replay import ReplaySource, read_trace
from chaincatch.protocol.foxglove_frames import FixedTimeline, McapRecording


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "export",
        help="convert a recorded game (a --trace file) to MCAP for Foxglove",
        description="Write a recorded game (the JSON Lines --trace file of simulate, play or "
        "coordinator) as an MCAP file that Foxglove opens (docs/monitor.md).",
    )
    parser.add_argument("trace", metavar="TRACE", help="the trace file (JSON Lines)")
    parser.add_argument(
        "--mcap",
        metavar="FILE",
        required=True,
        help="the MCAP file to write (needs the foxglove extra)",
    )
    parser.add_argument("--force", action="store_true", help="replace the MCAP file if it exists")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if Path(args.trace).resolve() != Path(args.mcap).resolve():
        new_file(args.mcap, "--mcap", args.force)
    cycles = export_mcap(args.trace, args.mcap)
    print(f"chaincatch export: {cycles} cycles written to {args.mcap}", file=sys.stderr)
    return 0


def export_mcap(trace_path: str | Path, mcap_path: str | Path) -> int:
    """Write the trace at `trace_path` as MCAP; the number of cycles written."""
    if Path(trace_path).resolve() == Path(mcap_path).resolve():
        raise ConfigError(f"--mcap {mcap_path} is the trace itself; give another file name")
    trace = read_trace(trace_path)
    game = Path(trace_path).stem or "replay"
    with McapRecording(mcap_path, FixedTimeline()) as recording:
        for frame in ReplaySource(trace, game).frames():
            recording.frame(frame)
    return len(trace.steps)
