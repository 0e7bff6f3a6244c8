"""`chaincatch monitor`: the live view of the games on a Zenoh network (page, terminal, Foxglove).

`run` builds the frame source from the Zenoh options (the one config builder,
protocol/zconfig.py: `--connect ENDPOINT`, default tcp/127.0.0.1:7447, the coordinator's
default) and `monitor` serves or draws it. Any frame source will do (sources.py): the
tests pass an in-memory one. `--foxglove` serves the same games to the Foxglove app too
(foxglove_live.py), beside the page or the terminal view, or alone (`--no-page`).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from typing import TextIO

from chaincatch.checks import PORT
from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ConfigError
from chaincatch.monitor.foxglove_live import DEFAULT_PORT, FoxgloveFeed, FoxgloveServer
from chaincatch.monitor.replay_cli import add_page_options, viewers_from_args
from chaincatch.monitor.server import MonitorServer, Viewers, serve_until_stopped
from chaincatch.monitor.sources import FrameSource
from chaincatch.monitor.terminal import follow
from chaincatch.protocol.zconfig import ZenohOptions, add_zenoh_options, options_from_args
from chaincatch.stopping import set_on_signals


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "monitor",
        help="watch live games in a web page on 127.0.0.1 (or in the terminal)",
        description="Follow the games on a Zenoh network: the arena, the chain, the timeline "
        "of catches, each robot's presence and timings, in a page served on 127.0.0.1. "
        f"Default: a client of {DEFAULT_ENDPOINT} (where `chaincatch coordinator` listens); "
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
    add_foxglove_options(parser)
    add_zenoh_options(parser)
    parser.set_defaults(func=run)


def add_foxglove_options(parser: argparse.ArgumentParser) -> None:
    fox = parser.add_argument_group("Foxglove")
    fox.add_argument(
        "--foxglove",
        action="store_true",
        help="also serve the games to the Foxglove app (its WebSocket protocol, v1; "
        "docs/monitor.md; needs the foxglove extra)",
    )
    fox.add_argument(
        "--foxglove-port",
        type=PORT,
        default=DEFAULT_PORT,
        metavar="PORT",
        help=f"port of the Foxglove WebSocket server (default {DEFAULT_PORT}; 0: any free port)",
    )
    fox.add_argument(
        "--foxglove-host",
        default="127.0.0.1",
        metavar="HOST",
        help="address the Foxglove server binds to (default 127.0.0.1: this machine only)",
    )
    fox.add_argument(
        "--no-page",
        action="store_true",
        help="with --foxglove: serve Foxglove only, no page",
    )


def check_foxglove_options(args: argparse.Namespace) -> None:
    if args.no_page and not args.foxglove:
        raise ConfigError("--no-page needs --foxglove (otherwise nothing would show the games)")
    if args.no_page and args.terminal:
        raise ConfigError("--no-page and --terminal exclude each other; give one of them")


def run(args: argparse.Namespace) -> int:
    from chaincatch.monitor.zenoh_live import open_live_source  # Zenoh only when it runs

    check_foxglove_options(args)
    network = options_from_args(args)
    args.game = watched_game(network, args.game)
    source: FrameSource = open_live_source(network, args.game)
    foxglove = None
    try:
        if args.foxglove:
            foxglove = FoxgloveServer(args.foxglove_host, args.foxglove_port)
            source = FoxgloveFeed(source, foxglove.channels, args.game)
            print(
                f"chaincatch monitor: Foxglove on {foxglove.url}  (in Foxglove: Open "
                "connection, Foxglove WebSocket)",
                flush=True,
            )
        return monitor(
            source,
            port=args.port,
            terminal=args.terminal,
            game=args.game,
            open_browser=args.open_browser,
            page=not args.no_page,
            viewers=viewers_from_args(args),
        )
    finally:
        if foxglove is not None:
            foxglove.stop()
        close = getattr(source, "close", None)
        if callable(close):
            close()


def watched_game(network: ZenohOptions, game: str | None) -> str | None:
    """`--game`, else the game a secured lab's credential names (`--config` of `chaincatch
    secure`); ConfigError for a credential that names none: its router denies every game's
    feed (`chaincatch/*/monitor`) to a monitor, which would then wait in silence."""
    if game is not None or network.config is None:
        return game
    from chaincatch.protocol.zconfig import build_config, credential_of, has_client_certificate

    config = build_config(network)
    named = (credential_of(config) or {}).get("game")
    if named:
        return named
    if has_client_certificate(config):
        raise ConfigError(
            f"--config {network.config} is a secured lab's credential: its router lets a "
            "monitor watch its own game only, not every game's feed; give --game ID"
        )
    return None


def monitor(
    source: FrameSource,
    port: int = 0,
    terminal: bool = False,
    game: str | None = None,
    open_browser: bool = False,
    out: TextIO = sys.stdout,
    stop: threading.Event | None = None,
    page: bool = True,
    viewers: Viewers | None = None,
) -> int:
    """Serve (or draw in the terminal) the games of `source` until stopped.

    With `page=False` the frames are only read (a `FoxgloveFeed` shows them elsewhere).
    """
    if terminal:
        return _terminal(source, game, out)
    if not page:
        return _read_only(source, out, stop)
    server = MonitorServer(source=source, port=port, viewers=viewers)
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


def _read_only(source: FrameSource, out: TextIO, stop: threading.Event | None) -> int:
    """Read `source` on a thread until it ends, Ctrl-C or SIGTERM; exit 0."""
    stop = stop or threading.Event()

    def drain() -> None:
        for _ in source.frames():
            if stop.is_set():
                return

    reader = threading.Thread(target=drain, name="monitor-feed", daemon=True)
    with set_on_signals(stop):  # SIGINT sets `stop` too: no KeyboardInterrupt comes
        reader.start()
        print("chaincatch monitor: no page; Ctrl-C to stop", file=out, flush=True)
        while not stop.wait(0.5):
            pass
    close = getattr(source, "close", None)
    if callable(close):
        close()
    reader.join(timeout=5.0)
    return 0
