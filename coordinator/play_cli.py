"""`chaincatch play`: one game, the coordinator here and one process per agent, over Zenoh.

The same game as `chaincatch simulate` for the same options and seed, cycle for cycle
(while no agent misses a deadline), with the same `--json` and `--trace`.
"""

from __future__ import annotations

import argparse
import queue
import sys
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass

from chaincatch.coordinator.node import Outcome
from chaincatch.coordinator.play import PlayOptions, play
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.simulate_cli import add_output_options, print_result, progress_bar
from chaincatch.coordinator.trace import TraceWriter
from chaincatch.protocol.state import GameState
from chaincatch.protocol.transport import Inbox, stop_on_signals

from chaincatch.options import add_game_options, game_from_args


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "play",
        help="one game: a coordinator and one process per agent over Zenoh on this machine",
        description="Play one game of Chain Catch with one OS process per agent, over Zenoh "
        "on 127.0.0.1 (nothing to set up), and print its result.",
    )
    add_game_options(parser)
    add_output_options(parser)
    add_timing_options(parser)
    parser.add_argument("--agent-logs", metavar="DIR",
                        help="keep each agent's log in DIR (default: a temporary directory)")
    parser.add_argument("--hardware", choices=("emulated",), default=None,
                        help="robots behind an XBee gateway: 'emulated' sends every move through "
                        "chaincatch gateway and an emulated radio (docs/robots.md)")
    parser.set_defaults(func=run)


def add_timing_options(parser: argparse.ArgumentParser) -> None:
    t = parser.add_argument_group("timing")
    t.add_argument("--deadline", type=float, default=10.0, metavar="S",
                   help="seconds a cycle waits for moves; a late move is a stay (default 10)")
    t.add_argument("--join-timeout", type=float, default=None, metavar="S",
                   help="seconds to wait for every robot to join (default 60 + 1 per agent)")


@dataclass
class Recording:
    """Where a game's start and cycles go: the trace file and the progress bar."""

    on_start: Callable[[GameState], None]
    on_cycle: Callable[[Cycle], None]
    trace: TraceWriter | None


@contextmanager
def recording(args: argparse.Namespace, total: int) -> Iterator[Recording]:
    """The trace (if `--trace`) and the progress bar (tqdm on a tty) of one game."""
    with ExitStack() as stack:
        trace = stack.enter_context(TraceWriter(args.trace)) if args.trace else None
        bar = stack.enter_context(progress_bar(total, args))

        def on_start(state: GameState) -> None:
            if trace:
                trace.header(state)

        def on_cycle(cycle: Cycle) -> None:
            if trace:
                trace.step(cycle)
            bar.update(1)

        yield Recording(on_start, on_cycle, trace)


def report(outcome: Outcome, recorded: Recording, as_json: bool) -> None:
    if recorded.trace:
        recorded.trace.result(outcome.result)
    if outcome.aborted:
        print(f"stopped at cycle {outcome.played}", file=sys.stderr)
    if outcome.rejected:
        print(f"rejected messages: {outcome.rejected}", file=sys.stderr)
    print_result(outcome.result, as_json)


def run(args: argparse.Namespace) -> int:
    params, placement = game_from_args(args)
    options = PlayOptions(join_timeout=args.join_timeout, deadline=args.deadline,
                          log_dir=args.agent_logs)
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    with recording(args, params.max_steps) as recorded:
        if args.hardware == "emulated":  # gateway/hardware_play.py: gateway and radio too
            from chaincatch.gateway.hardware_play import play_with_emulated_radio
            outcome, codes = play_with_emulated_radio(params, placement, options,
                                                      recorded.on_start, recorded.on_cycle, inbox)
        else:
            outcome, codes = play(params, placement, options, recorded.on_start,
                                  recorded.on_cycle, inbox)
        report(outcome, recorded, args.json)
    failed = {name: code for name, code in codes.items() if code != 0}
    if failed:
        print(f"chaincatch play: {len(failed)} agent(s) exited with an error: {failed}",
              file=sys.stderr)
        return 1
    return 0

