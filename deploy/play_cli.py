"""`chaincatch play`: one game, the coordinator here and one process per agent, over Zenoh.

The same game as `chaincatch simulate` for the same options and seed, cycle for cycle
(while no agent misses a deadline), with the same `--json` and `--trace`; `--mcap` records
the coordinator's monitor frames (presence and decision times included) at wall time.
"""

from __future__ import annotations

import argparse
import queue
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from functools import partial

from chaincatch.agent import plugins
from chaincatch.checks import PORT, number, out_dir
from chaincatch.coordinator.game_cli import (
    add_timing_options,
    rate_from_args,
    recording,
    report,
)
from chaincatch.coordinator.node import Outcome
from chaincatch.coordinator.options import add_game_options, add_memory_option, game_from_args
from chaincatch.coordinator.simulate_cli import add_output_options, check_outputs
from chaincatch.deploy.play import AgentProcesses, NetworkFactory, PlayOptions, fine, play
from chaincatch.errors import ConfigError
from chaincatch.protocol.transport import Inbox, Stop, next_event, stop_on_signals
from chaincatch.protocol.zconfig import ZenohOptions


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "play",
        help="one game: a coordinator and one process per agent over Zenoh on this machine",
        description="Play one game of Chain Catch with one OS process per agent, over Zenoh "
        "on 127.0.0.1 (nothing to set up), and print its result.",
    )
    add_game_options(parser)
    add_memory_option(parser)
    add_output_options(parser)
    add_timing_options(parser)
    parser.add_argument(
        "--agent-logs",
        metavar="DIR",
        help="keep each agent's log in DIR (with --hardware: the gateway's, the radio's, "
        "the camera's and the robot file too; default: a temporary directory)",
    )
    parser.add_argument(
        "--monitor",
        action="store_true",
        help="serve the live monitor page on 127.0.0.1 while the game runs, and "
        "after it until Ctrl-C",
    )
    parser.add_argument(
        "--monitor-port",
        type=PORT,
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
    parser.add_argument(
        "--listen",
        metavar="ENDPOINT",
        help="the coordinator listens on ENDPOINT, e.g. tcp/127.0.0.1:7447, where "
        "`chaincatch monitor --connect ENDPOINT` follows the game (default: a free port of "
        "127.0.0.1, printed)",
    )
    parser.add_argument(
        "--firmware",
        metavar="ELF",
        default=None,
        help="with --hardware emulated: the grid robots run this firmware in simavr "
        "(firmware/build/gridbot.elf; make -C firmware all sim)",
    )
    parser.add_argument(
        "--drift",
        type=number(low=0),
        default=None,
        metavar="F",
        help="with --hardware emulated: the robots are stock Fire Birds whose true speed "
        "and turn rate are off their calibration by F/2 to F (e.g. 0.2; 0: exact), drawn "
        "from --seed; the radio says where each truly ends",
    )
    parser.add_argument(
        "--camera",
        choices=("synthetic",),
        default=None,
        help="with --hardware emulated: 'synthetic' runs chaincatch camera --source "
        "synthetic, filming the radio's true poses; the gateway brings strays back and the "
        "trace records where the camera saw the robots (docs/camera.md)",
    )
    parser.add_argument(
        "--secure",
        action="store_true",
        help="play over TLS with throwaway credentials, every message through a router's "
        "access rules (deny by default), as a secured lab does (docs/security.md)",
    )
    parser.set_defaults(func=run)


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

    def attach(game: str, endpoint: str, agents: AgentProcesses) -> None:
        network = agents.network  # under --secure: the read-only monitor's credential
        options = network.options_of("monitor") if network else ZenohOptions(connect=(endpoint,))
        source = open_live_source(options, game)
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


def secure_network() -> NetworkFactory:
    """`--secure`: the network of deploy/secure_play.py (the gateway and the monitor page
    join it with their own credentials)."""
    from chaincatch.deploy.secure_play import secure_network  # needs the 'secure' extra

    return secure_network


def pace(args: argparse.Namespace) -> float:
    """play's rate: --rate, else 10 cycles/s with --monitor (its point is to be watched),
    else as fast as possible; robots behind a gateway set their own pace."""
    return rate_from_args(args, watched=args.monitor and not args.hardware)


def run(args: argparse.Namespace) -> int:
    check_outputs(args)
    if args.agent_logs:
        out_dir(args.agent_logs, "--agent-logs")
    params, placement = game_from_args(args, "play")
    check_hardware_options(args)
    plugins.require(params.escapee, params.chain)  # every agent of play runs here: fail now
    options = play_options(args)
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    with (
        recording(args, params.max_steps) as recorded,
        live_monitor(args.monitor, args.monitor_port) as on_ready,
    ):
        observe = recorded.trace.observe if recorded.trace else None
        options = replace(options, on_frame=recorded.on_frame, on_observed=observe)
        outcome, codes = game_runner(args, params.seed)(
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
    return exit_code(codes, outcome.aborted)


def check_hardware_options(args: argparse.Namespace) -> None:
    """The emulated radio's options without it: refused."""
    for given, name in ((args.firmware, "--firmware"), (args.drift, "--drift"),
                        (args.camera, "--camera")):  # fmt: skip
        if given is not None and args.hardware != "emulated":
            raise ConfigError(f"{name} is for the emulated radio's robots: add --hardware emulated")


def play_options(args: argparse.Namespace) -> PlayOptions:
    options = PlayOptions(
        join_timeout=args.join_timeout,
        deadline=args.deadline,
        log_dir=args.agent_logs,
        rate=pace(args),
        listen=args.listen,
    )
    if args.secure and args.listen:
        raise ConfigError("--listen is for a plain game; --secure plays through its own router")
    if args.secure:
        options = replace(options, network=secure_network())
    return options


def game_runner(
    args: argparse.Namespace, seed: int
) -> Callable[..., tuple[Outcome, dict[str, int]]]:
    """`play`, or with `--hardware emulated` the same game with a gateway and an emulated
    radio too (deploy/hardware_play.py, imported only then)."""
    if args.hardware != "emulated":
        return play
    from chaincatch.deploy.hardware_play import hardware_options, play_with_emulated_radio

    hardware = hardware_options(args.firmware, args.drift, args.camera, seed)
    return partial(play_with_emulated_radio, hardware=replace(hardware, log_dir=args.agent_logs))


def exit_code(codes: dict[str, int], stopped: bool = False) -> int:
    """1 when any process of the game (agents, gateway, radio emulator) exited with an error
    (`fine`: an agent refused because play was stopped before it was seated is none)."""
    failed = {name: code for name, code in codes.items() if not fine(code, stopped)}
    if failed:
        print(
            f"chaincatch play: {len(failed)} process(es) exited with an error: {failed}",
            file=sys.stderr,
        )
        return 1
    return 0
