"""`chaincatch replay TRACE`: a recorded game in the monitor page (or the terminal view).

The page gets the whole trace once (compact, replay.py) and plays, pauses, changes speed
and seeks to any cycle on its own; the server only serves it. With `--terminal` the trace
is played in the shell at `--speed` cycles per second.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from pathlib import Path
from typing import TextIO

from chaincatch.checks import PORT, integer, number, seconds
from chaincatch.monitor.replay import ReplaySource, compact_trace, read_trace
from chaincatch.monitor.server import (
    IDLE_S,
    MAX_VIEWERS,
    MonitorServer,
    Viewers,
    serve_until_stopped,
)
from chaincatch.monitor.sources import paced
from chaincatch.monitor.terminal import follow

MAX_VIEWERS_LIMIT = 10_000  # a thread each


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "replay",
        help="show a recorded game (a --trace file) in the monitor page",
        description="Serve a recorded game (the JSON Lines --trace file of simulate or play) "
        "in the monitor page on 127.0.0.1, with play, pause, speed and a slider to any cycle.",
    )
    parser.add_argument("trace", metavar="TRACE", help="the trace file (JSON Lines)")
    add_page_options(parser)
    parser.add_argument("--terminal", action="store_true", help="play it in this terminal instead")
    parser.add_argument(
        "--speed",
        type=number(low=0),
        default=25.0,
        help="--terminal: cycles per second (default 25; 0: as fast as possible)",
    )
    parser.set_defaults(func=run)


def add_page_options(parser: argparse.ArgumentParser) -> None:
    """--port and --open/--no-browser, shared with `chaincatch monitor`."""
    parser.add_argument(
        "--port",
        type=PORT,
        default=0,
        help="port on 127.0.0.1 for the page (default 0: any free port)",
    )
    browser = parser.add_mutually_exclusive_group()
    browser.add_argument(
        "--open",
        dest="open_browser",
        action="store_true",
        help="open the page in the default web browser",
    )
    browser.add_argument(
        "--no-browser",
        dest="open_browser",
        action="store_false",
        help="only print the page's URL (the default)",
    )
    parser.set_defaults(open_browser=False)
    parser.add_argument(
        "--max-viewers",
        type=integer(1, MAX_VIEWERS_LIMIT),
        default=MAX_VIEWERS,
        metavar="N",
        help=f"viewers served at once; one more is answered 503 (default {MAX_VIEWERS})",
    )
    parser.add_argument(
        "--allow-host",
        metavar="NAME",
        action="append",
        default=[],
        help="a host name the page may be reached by, besides localhost and IP addresses "
        "(repeatable; any other Host header is refused, against DNS rebinding)",
    )
    parser.add_argument(
        "--idle-timeout",
        type=seconds,
        default=IDLE_S,
        metavar="S",
        help=f"close a connection that sends no whole request in S seconds (default {IDLE_S:g})",
    )


def viewers_from_args(args: argparse.Namespace) -> Viewers:
    return Viewers(args.max_viewers, tuple(args.allow_host), args.idle_timeout)


def run(args: argparse.Namespace) -> int:
    return replay(
        args.trace,
        port=args.port,
        open_browser=args.open_browser,
        terminal=args.terminal,
        speed=args.speed,
        viewers=viewers_from_args(args),
    )


def replay(
    trace_path: str | Path,
    port: int = 0,
    open_browser: bool = False,
    terminal: bool = False,
    speed: float = 25.0,
    out: TextIO = sys.stdout,
    stop: threading.Event | None = None,
    viewers: Viewers | None = None,
) -> int:
    """Show one trace until stopped; a broken trace raises TraceError (exit code 2)."""
    trace = read_trace(trace_path)
    game = Path(trace_path).stem or "replay"
    if terminal:
        with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C ends a replay: not an error
            follow(paced(ReplaySource(trace, game).frames(), speed), out, ansi=out.isatty())
        return 0
    server = MonitorServer(replay=compact_trace(trace, game), port=port, viewers=viewers)
    return serve_until_stopped(
        server,
        lambda url: (
            f"chaincatch replay: {url}  ({trace.last_step} cycles of {game}; Ctrl-C to stop)"
        ),
        out,
        open_browser,
        stop,
    )
