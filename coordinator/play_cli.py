"""`chaincatch play`: one game, the coordinator here and one process per agent, over Zenoh.

The same game as `chaincatch simulate` for the same options and seed, cycle for cycle
(while no agent misses a deadline), with the same `--json` and `--trace`; `--mcap` records
the coordinator's monitor frames (presence and decision times included) at wall time.
"""

from __future__ import annotations

import argparse
import math
import queue
import sys
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace

from chaincatch.coordinator.node import FrameSink, Outcome
from chaincatch.coordinator.options import add_game_options, game_from_args
from chaincatch.coordinator.play import PlayOptions, play
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.simulate_cli import (
    add_output_options,
    open_trace,
    print_result,
    progress_bar,
)
from chaincatch.coordinator.trace import TraceWriter
from chaincatch.errors import ConfigError
from chaincatch.protocol.foxglove_frames import McapRecording
from chaincatch.protocol.state import GameState
from chaincatch.protocol.transport import Inbox, Stop, next_event, stop_on_signals
from chaincatch.protocol.zconfig import ZenohOptions

WATCHED_RATE = 10.0  # cycles a second of `play --monitor`: a game a person can follow


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "play",
        help="one game: a coordinator and one process per agent over Zenoh on this machine",
        description="Play one game of Chain Catch with one OS process per agent, over Zenoh "
        "on 127.0.0.1 (nothing to set up), and print its result.",
    )
    add_game_options(parser)
    add_output_options(parser)
    add_timing_options(parser)
    parser.add_argument(
        "--agent-logs",
        metavar="DIR",
        help="keep each agent's log in DIR (default: a temporary directory)",
    )
    parser.add_argument(
        "--monitor",
        action="store_true",
        help="serve the live monitor page on 127.0.0.1 while the game runs, and "
        "after it until Ctrl-C",
    )
    parser.add_argument(
        "--monitor-port",
        type=int,
        default=0,
        metavar="PORT",
        help="port of the monitor page (default 0: any free port)",
    )
    parser.add_argument(
        "--hardware",
        choices=("emulated",),
        default=None,
        help="robots behind an XBee gateway: 'emulated' sends every move through "
        "chaincatch gateway and an emulated radio (docs/robots.md)",
    )
    parser.set_defaults(func=run)


def add_timing_options(parser: argparse.ArgumentParser) -> None:
    t = parser.add_argument_group("timing")
    t.add_argument(
        "--deadline",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds a cycle waits for moves; a late move is a stay (default 10)",
    )
    t.add_argument(
        "--join-timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds to wait for every robot to join (default 60 + 1 per agent)",
    )
    t.add_argument(
        "--rate",
        type=float,
        default=None,
        metavar="HZ",
        help="at most HZ cycles a second: a cycle takes at least 1/HZ s (0: as fast as "
        f"possible; default 0, and {WATCHED_RATE:g} for play --monitor so that it can be "
        "watched, unless robots behind a gateway set the pace); the game and its trace "
        "do not change",
    )


def rate_from_args(args: argparse.Namespace, watched: bool = False) -> float:
    """--rate, checked; unset: WATCHED_RATE for a game someone watches, else 0 (no limit)."""
    if args.rate is None:
        return WATCHED_RATE if watched else 0.0
    if not math.isfinite(args.rate) or args.rate < 0:
        raise ConfigError(
            f"--rate {args.rate:g} is not a rate: give cycles per second >= 0 "
            "(0: as fast as possible)"
        )
    return float(args.rate)


@dataclass
class Recording:
    """Where a game's start, cycles and monitor frames go: trace, MCAP file, progress bar."""

    on_start: Callable[[GameState], None]
    on_cycle: Callable[[Cycle], None]
    trace: TraceWriter | None
    on_frame: FrameSink | None = None  # the MCAP recording (`--mcap`), fed monitor frames


@contextmanager
def recording(args: argparse.Namespace, total: int) -> Iterator[Recording]:
    """The trace (`--trace`), MCAP file (`--mcap`) and progress bar (tqdm on a tty)."""
    with ExitStack() as stack:
        trace = open_trace(stack, args)
        mcap = stack.enter_context(McapRecording(args.mcap)) if args.mcap else None
        bar = stack.enter_context(progress_bar(total, args))

        def on_start(state: GameState) -> None:
            if trace:
                trace.header(state)

        def on_cycle(cycle: Cycle) -> None:
            if trace:
                trace.step(cycle)
            bar.update(1)

        yield Recording(on_start, on_cycle, trace, mcap.frame if mcap else None)


def report(outcome: Outcome, recorded: Recording, as_json: bool) -> None:
    if recorded.trace:
        recorded.trace.result(outcome.result)
    if outcome.aborted:
        print(f"stopped at cycle {outcome.played}", file=sys.stderr)
    if outcome.rejected:
        print(f"rejected messages: {outcome.rejected}", file=sys.stderr)
    print_result(outcome.result, as_json)


@contextmanager
def live_monitor(wanted: bool, port: int) -> Iterator[Callable[..., None] | None]:
    """`--monitor`: a hook for play's `on_ready` that serves the game's monitor page.

    The page reads the coordinator's monitor feed (chaincatch/<game>/monitor) through its
    own client session; it is stopped when this context ends.
    """
    if not wanted:
        yield None
        return
    from chaincatch.monitor.server import MonitorServer
    from chaincatch.monitor.zenoh_live import open_live_source

    servers: list[MonitorServer] = []

    def attach(game: str, endpoint: str, *_: object) -> None:
        source = open_live_source(ZenohOptions(connect=(endpoint,)), game)
        servers.append(MonitorServer(source=source, port=port).start())
        print(f"chaincatch play: monitor on {servers[-1].url}", file=sys.stderr, flush=True)

    try:
        yield attach
    finally:
        for server in servers:
            server.stop()


def keep_monitor_open(inbox: Inbox) -> None:
    print(
        "chaincatch play: game over; the monitor stays open until Ctrl-C",
        file=sys.stderr,
        flush=True,
    )
    while not isinstance(next_event(inbox, 1.0), Stop):
        continue


def run(args: argparse.Namespace) -> int:
    params, placement = game_from_args(args)
    options = PlayOptions(
        join_timeout=args.join_timeout,
        deadline=args.deadline,
        log_dir=args.agent_logs,
        rate=rate_from_args(args, watched=args.monitor and not args.hardware),
    )
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    with (
        recording(args, params.max_steps) as recorded,
        live_monitor(args.monitor, args.monitor_port) as on_ready,
    ):
        options = replace(options, on_frame=recorded.on_frame)
        if args.hardware == "emulated":  # gateway/hardware_play.py: gateway and radio too
            from chaincatch.gateway.hardware_play import play_with_emulated_radio

            outcome, codes = play_with_emulated_radio(
                params,
                placement,
                options,
                recorded.on_start,
                recorded.on_cycle,
                inbox,
                on_ready=on_ready,
            )
        else:
            outcome, codes = play(
                params,
                placement,
                options,
                recorded.on_start,
                recorded.on_cycle,
                inbox,
                on_ready=on_ready,
            )
        report(outcome, recorded, args.json)
        if on_ready is not None and not outcome.aborted:
            keep_monitor_open(inbox)
    failed = {name: code for name, code in codes.items() if code != 0}
    if failed:
        print(
            f"chaincatch play: {len(failed)} agent(s) exited with an error: {failed}",
            file=sys.stderr,
        )
        return 1
    return 0
