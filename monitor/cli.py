"""`chaincatch monitor`: the live view of the games on a Zenoh network (web page or terminal).

`run` builds the frame source from the Zenoh options (the one config builder,
protocol/zconfig.py: `--connect ENDPOINT`, default tcp/127.0.0.1:7447, the coordinator's
default) and `monitor` serves or draws it. Any frame source will do (sources.py): the
tests pass an in-memory one.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from typing import TextIO

from chaincatch.monitor.replay_cli import add_page_options
from chaincatch.monitor.server import MonitorServer, serve_until_stopped
from chaincatch.monitor.sources import FrameSource
from chaincatch.monitor.terminal import follow
from chaincatch.protocol.zconfig import add_zenoh_options, options_from_args


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "monitor",
        help="watch live games in a web page on 127.0.0.1 (or in the terminal)",
        description="Follow the games on a Zenoh network: the arena, the chain, the timeline "
        "of catches, each robot's presence and timings, in a page served on 127.0.0.1. "
        "Default: a client of tcp/127.0.0.1:7447 (where `chaincatch coordinator` listens); "
        "for `chaincatch play`, --connect the endpoint it prints.",
    )
    parser.add_argument(
        "--game",
        metavar="ID",
        default=None,
        help="follow only this game (default: every game, the newest shown)",
    )
    parser.add_argument(
        "--terminal",
        action="store_true",
        help="draw the arena in this terminal instead of serving a page",
    )
    add_page_options(parser)
    add_zenoh_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from chaincatch.monitor.zenoh_live import open_live_source  # Zenoh only when it runs

    source = open_live_source(options_from_args(args), args.game)
    return monitor(
        source,
        port=args.port,
        terminal=args.terminal,
        game=args.game,
        open_browser=args.open_browser,
    )


def monitor(
    source: FrameSource,
    port: int = 0,
    terminal: bool = False,
    game: str | None = None,
    open_browser: bool = False,
    out: TextIO = sys.stdout,
    stop: threading.Event | None = None,
) -> int:
    """Serve (or draw in the terminal) the games of `source` until stopped."""
    if terminal:
        return _terminal(source, game, out)
    server = MonitorServer(source=source, port=port)
    return serve_until_stopped(
        server, lambda url: f"chaincatch monitor: {url}  (Ctrl-C to stop)", out, open_browser, stop
    )


def _terminal(source: FrameSource, game: str | None, out: TextIO) -> int:
    try:
        with contextlib.suppress(KeyboardInterrupt):  # Ctrl-C ends the view: not an error
            follow(source.frames(), out, game=game, ansi=out.isatty())
    finally:
        close = getattr(source, "close", None)
        if callable(close):
            close()
    return 0
