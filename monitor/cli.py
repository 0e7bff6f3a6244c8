"""`chaincatch monitor`: the live view of the games on a Zenoh network (web page or terminal).

The structure is the frame-source seam (sources.py): `open_live_source` returns the
source, `monitor` serves or draws it. The Zenoh source is
`chaincatch.monitor.zenoh_live.LiveSource(connect=ENDPOINT, game=ID)` with a `frames()`
iterator and a `close()`; until that module exists the page is served with no game and
says it is waiting.
"""

from __future__ import annotations

import argparse
import sys
import threading
import webbrowser
from typing import TextIO

from chaincatch.monitor.replay_cli import add_page_options
from chaincatch.monitor.server import MonitorServer, wait_for_stop
from chaincatch.monitor.sources import FrameSource, IdleSource
from chaincatch.monitor.terminal import follow

LIVE_MODULE = "chaincatch.monitor.zenoh_live"


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "monitor",
        help="watch live games in a web page on 127.0.0.1 (or in the terminal)",
        description="Follow the games on a Zenoh network: the arena, the chain, the timeline "
        "of catches, each robot's presence and timings, in a page served on 127.0.0.1.",
    )
    parser.add_argument("--connect", metavar="ENDPOINT", default=None,
                        help="Zenoh endpoint of the game's router, e.g. tcp/127.0.0.1:7447")
    parser.add_argument("--game", metavar="ID", default=None,
                        help="the game to follow first (default: the newest)")
    parser.add_argument("--terminal", action="store_true",
                        help="draw the arena in this terminal instead of serving a page")
    add_page_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    source = open_live_source(args.connect, args.game)
    return monitor(source, port=args.port, terminal=args.terminal, game=args.game,
                   open_browser=args.open_browser)


def open_live_source(connect: str | None, game: str | None) -> FrameSource:
    """The Zenoh live source; an idle one (no game) while it is not built."""
    try:
        module = __import__(LIVE_MODULE, fromlist=["LiveSource"])
    except ModuleNotFoundError as exc:
        if exc.name != LIVE_MODULE:
            raise
        print("chaincatch monitor: the Zenoh live feed is not wired yet; serving no game "
              "(use `chaincatch replay TRACE` for a recorded one)", file=sys.stderr)
        return IdleSource()
    source: FrameSource = module.LiveSource(connect=connect, game=game)
    return source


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
    with MonitorServer(source=source, port=port) as server:
        print(f"chaincatch monitor: {server.url}  (Ctrl-C to stop)", file=out, flush=True)
        if open_browser:
            webbrowser.open(server.url)
        wait_for_stop(stop)
    return 0


def _terminal(source: FrameSource, game: str | None, out: TextIO) -> int:
    try:
        follow(source.frames(), out, game=game, ansi=out.isatty())
    except KeyboardInterrupt:
        pass
    finally:
        close = getattr(source, "close", None)
        if callable(close):
            close()
    return 0
