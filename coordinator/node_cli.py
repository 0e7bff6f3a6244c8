"""`chaincatch coordinator`: the coordinator of a game whose agents run elsewhere.

Takes the game options of `simulate`, the robots' names (`--robots`, default robot-0 ..
robot-(N-1), or the scenario's names), Zenoh endpoints (default: listen on
tcp/127.0.0.1:7447; with only `--connect`, a client of that router), and writes the same
`--json` and `--trace` as `simulate`.

With `--journal FILE` every finished cycle is on disk before the next state goes out, and
the same command line run again after a crash resumes the game from its last cycle
(coordinator/journal.py, coordinator/resume.py), its `--trace` and `--mcap` continued
when they are that game's. The journal of a finished game is refused, never resumed.
"""

from __future__ import annotations

import argparse
import queue
import sys
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

import zenoh

from chaincatch.checks import key_names, seconds
from chaincatch.coordinator.engine import Placement, random_start, start_game
from chaincatch.coordinator.game_cli import (
    add_timing_options,
    join_timeout_for,
    rate_from_args,
    recording,
    report,
)
from chaincatch.coordinator.hardware import HardwareSettings
from chaincatch.coordinator.journal import FinishedJournal, JournalFile
from chaincatch.coordinator.node import CoordinatorSettings, Outcome, Resumed, run_coordinator
from chaincatch.coordinator.options import add_game_options, add_memory_option, game_from_args
from chaincatch.coordinator.resume import (
    continue_trace,
    finish_trace,
    mcap_replay,
    owned_outputs,
    resume,
)
from chaincatch.coordinator.rules import Cycle
from chaincatch.coordinator.simulate_cli import add_output_options, check_outputs
from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ConfigError
from chaincatch.node_options import add_node_options, setup_logging
from chaincatch.protocol.keys import check_name
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import GameState
from chaincatch.protocol.transport import Inbox, ignore_signals, stop_on_signals
from chaincatch.protocol.zconfig import (
    add_zenoh_options,
    build_config,
    exposure_warning,
    options_from_args,
)
from chaincatch.protocol.zenoh_transport import ZenohTransport


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "coordinator",
        help="the coordinator of a game over several machines",
        description="Seat the robots, run the cycles, judge the catches; the agents run "
        "elsewhere (chaincatch agent --robot NAME).",
    )
    add_game_options(parser)
    add_memory_option(parser)
    parser.add_argument(
        "--robots",
        type=key_names(),
        metavar="NAMES",
        help="comma-separated robot names in id order (default robot-0, ...)",
    )
    add_node_options(parser, join_timeout=False)
    add_timing_options(parser)
    hw = parser.add_argument_group("robots")
    hw.add_argument(
        "--hardware",
        action="store_true",
        help="robots behind a `chaincatch gateway`: wait each cycle for their moves done",
    )
    hw.add_argument(
        "--hardware-timeout",
        type=seconds,
        default=10.0,
        metavar="S",
        help="seconds a cycle waits for the gateway's moves-done report (default 10)",
    )
    add_output_options(parser)
    crash = parser.add_argument_group("crashes")
    crash.add_argument(
        "--journal",
        metavar="FILE",
        help="append every finished cycle to FILE (fsynced, locked: one coordinator a "
        "journal); run the same command line again after a crash to resume the game from "
        "FILE, its --trace and --mcap continued; the journal of a finished game is refused "
        "(exit 2): give a new --journal and --game for the next game (docs/deploy.md)",
    )
    crash.add_argument(
        "--absent-limit",
        type=seconds,
        default=30.0,
        metavar="S",
        help="stop the game (exit 1) when no robot has answered for S seconds, or with "
        "--hardware the gateway has been gone that long (default 30)",
    )
    add_zenoh_options(parser)
    parser.set_defaults(func=run)


def with_names(params: Params, placement: Placement | None, robots: str | None) -> Placement | None:
    """The placement with the robots' names from `--robots` (if given)."""
    if not robots:
        return placement
    names = tuple(check_name(n.strip()) for n in robots.split(","))
    if len(names) != params.agents or len(set(names)) != len(names):
        raise ConfigError(
            f"--robots names {len(names)} distinct robots for a game of {params.agents} "
            "agents; give one name per agent (or --agents to match)"
        )
    base = placement or random_start(params)
    return Placement(base.cells, base.roles, names)


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    if not resuming(args):
        check_outputs(args)
    if args.robots and args.agents is None and not args.scenario:
        args.agents = len(args.robots.split(","))
    params, placement = game_from_args(args, "coordinator")
    start = start_game(params, with_names(params, placement, args.robots))
    settings = settings_from_args(args, params, start.names)
    config = config_from_args(args)
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    with ExitStack() as stack:
        try:
            journal, resumed, done = open_journal(stack, args, start)
        except FinishedJournal as over:
            return trace_finished(args, start, over)
        transport = stack.enter_context(
            ZenohTransport.open(config, retry_for=settings.join_timeout, inbox=inbox)
        )
        replay = mcap_replay(args.mcap, args.game, start, done)
        recorded = stack.enter_context(
            recording(args, params.max_steps, resumed is not None, replay)
        )
        print(waiting_line(args.game, params.agents, resumed), file=sys.stderr, flush=True)
        recorded.on_start(start)
        observe = recorded.trace.observe if recorded.trace else None
        settings = replace(
            settings, on_frame=recorded.on_frame, journal=journal, on_observed=observe
        )
        outcome = run_coordinator(
            transport, inbox, start, settings, on_cycle=recorded.on_cycle, resumed=resumed
        )
        ignore_signals()
        report(outcome, recorded, args.json)
    return closing_lines(outcome)


def open_journal(
    stack: ExitStack, args: argparse.Namespace, start: GameState
) -> tuple[JournalFile | None, Resumed | None, list[Cycle]]:
    """--journal's file, held open by `stack`; the game it takes up (None for a new one) and
    the cycles that game played, its outputs owned and its trace continued."""
    if not args.journal:
        return None, None, []
    journal = stack.enter_context(JournalFile.open(args.journal, args.game, start))
    resumed, done = resume(journal, start)
    if resuming(args):
        owned_outputs(args, args.game, start)
    if resumed is not None and args.trace:
        continue_trace(args.trace, start, done)
    return journal, resumed, done


def trace_finished(args: argparse.Namespace, start: GameState, over: FinishedJournal) -> int:
    """The game of the journal is over: its trace's missing result written (exit 0), the
    coordinator killed just before it had; else the refusal (a finished game is not
    resumed)."""
    if not args.trace or not finish_trace(args.trace, start, over.journal):
        raise over
    print(
        f"chaincatch coordinator: game {args.game} was over at cycle "
        f"{over.journal.last_step}; its trace {args.trace} lacked the result, written now "
        "from the journal",
        file=sys.stderr,
        flush=True,
    )
    return 0


def settings_from_args(
    args: argparse.Namespace, params: Params, names: tuple[str, ...]
) -> CoordinatorSettings:
    """How long the coordinator waits, and for what (robots: their moves done)."""
    hardware = (
        HardwareSettings(args.hardware_timeout, robots=frozenset(names)) if args.hardware else None
    )
    return CoordinatorSettings(
        args.game,
        join_timeout=join_timeout_for(params.agents, args.join_timeout),
        deadline=args.deadline,
        hardware=hardware,
        rate=rate_from_args(args),
        absent_limit=absent_limit(args.absent_limit),
    )


def config_from_args(args: argparse.Namespace) -> zenoh.Config:
    """The session's config (listening by default), with a warning when it is exposed."""
    network = options_from_args(args).with_defaults(listen=[DEFAULT_ENDPOINT])
    config = build_config(network)
    warning = exposure_warning(config, "coordinator")
    if warning:
        print(warning, file=sys.stderr, flush=True)
    return config


def closing_lines(outcome: Outcome) -> int:
    """The robots' line and the reason of a stopped game; the exit code."""
    if outcome.robots is not None:
        print(outcome.robots.line(), file=sys.stderr, flush=True)
    if outcome.reason:
        print(f"chaincatch coordinator: {outcome.reason}", file=sys.stderr, flush=True)
        return 1
    return 0


def resuming(args: argparse.Namespace) -> bool:
    """A --journal that holds a game: it goes on from it, its own --trace and --mcap
    continued (any other existing file needs --force)."""
    path = Path(args.journal) if args.journal else None
    return path is not None and path.is_file() and path.stat().st_size > 0


def absent_limit(seconds: float) -> float:
    if not seconds > 0:
        raise ConfigError(
            f"--absent-limit {seconds:g}: give the seconds without any robot's answer after "
            "which the game stops, more than 0"
        )
    return seconds


def waiting_line(game: str, agents: int, resumed: Resumed | None) -> str:
    if resumed is None:
        return f"chaincatch coordinator: game {game}, waiting for {agents} robots"
    return (
        f"chaincatch coordinator: game {game} resumed from its journal at cycle "
        f"{resumed.state.step}, waiting for {agents} robots"
    )
