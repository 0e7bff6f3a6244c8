"""`chaincatch agent --robot NAME`: one robot's agent process (see agent/node.py).

Connects to the game's Zenoh network (default: a coordinator or router on
tcp/127.0.0.1:7447), joins as NAME, plays until game over (with --stay: game after game,
until Ctrl-C). Exit code 0 on game over, SIGINT and SIGTERM; 1 when the coordinator was gone
for longer than --coordinator-grace; 3 when the seat was refused because the game was over
before this robot joined (without --stay).
"""

from __future__ import annotations

import argparse
import math
import queue

from chaincatch.agent.node import AgentSettings, run_agent
from chaincatch.checks import key_name, number
from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ConfigError
from chaincatch.node_options import add_node_options, setup_logging
from chaincatch.protocol.access import ROBOT, Part, config_file
from chaincatch.protocol.params import (
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    strategy_name_problem,
)
from chaincatch.protocol.transport import Inbox, ignore_signals, stop_on_signals
from chaincatch.protocol.zconfig import (
    ZenohOptions,
    add_zenoh_options,
    build_config,
    credential_of,
    options_from_args,
    use_one_thread,
)
from chaincatch.protocol.zenoh_transport import ZenohTransport


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "agent",
        help="one robot's agent process",
        description="Join a game as one robot and decide its moves from the shared state. "
        "Exit code 0 on game over or Ctrl-C; 1 when the coordinator stayed away for longer "
        "than --coordinator-grace; 3 when the game was over before this robot was seated.",
    )
    parser.add_argument(
        "--robot", required=True, type=key_name(), metavar="NAME", help="this robot's name"
    )
    add_node_options(parser)
    parser.add_argument(
        "--escapee",
        help="this robot's escapee strategy: a built-in name, an installed plugin, "
        "module:function or file.py:function (default: the game's)",
    )
    parser.add_argument(
        "--chain",
        help="this robot's chain strategy, named as --escapee (default: the game's)",
    )
    parser.add_argument(
        "--coordinator-grace",
        type=number(low=0),
        default=60.0,
        metavar="S",
        help="seconds to keep the seat and wait for a coordinator that left (restarted, or "
        "a router restarting) before exiting with 1 (default 60)",
    )
    parser.add_argument(
        "--stay",
        action="store_true",
        help="after game over, wait for the next game of the same --game and play it, game "
        "after game, until Ctrl-C (it waits for the router and the coordinator as long)",
    )
    add_zenoh_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    for role, name, builtins in (
        ("escapee", args.escapee, ESCAPEE_STRATEGIES),
        ("chain", args.chain, CHAIN_STRATEGIES),
    ):
        problem = name and strategy_name_problem(role, name, builtins)
        if problem:
            raise ConfigError(problem)
    settings = AgentSettings(
        args.game,
        args.robot,
        args.escapee,
        args.chain,
        args.join_timeout,
        coordinator_grace=args.coordinator_grace,
        stay=args.stay,
    )
    return main(settings, options_from_args(args))


def main(settings: AgentSettings, network: ZenohOptions) -> int:
    """Play one robot on the Zenoh network `network`; the exit code."""
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    use_one_thread()  # one link, two subscriptions: one thread for Zenoh's runtimes
    config = build_config(network.with_defaults(connect=[DEFAULT_ENDPOINT]))
    check_credential(credential_of(config), settings.name, network.config)
    wait = math.inf if settings.stay else settings.join_timeout
    with ZenohTransport.open(config, retry_for=wait, inbox=inbox) as transport:
        try:
            return run_agent(transport, inbox, settings)
        finally:
            ignore_signals()  # leaving now: closing the session must not be interrupted


def check_credential(credential: dict[str, str] | None, robot: str, path: str | None) -> None:
    """ConfigError for a credential of `chaincatch secure` that is not this robot's: its
    router would refuse every seat it asks for in silence, and the agent would blame the
    coordinator."""
    part = (credential or {}).get("part")
    if part is None or part == config_file(Part(ROBOT, robot)).removesuffix(".json5"):
        return
    other = part.removeprefix("robot-")
    whose, may = (
        (f"robot {other}'s", f"play only as {other}")
        if part.startswith("robot-")
        else (f"the {part}'s", "seat no robot")
    )
    raise ConfigError(
        f"{f'--config {path}' if path else 'the Zenoh config'} is {whose} credential, not "
        f"robot {robot}'s: its router lets it "
        f"{may}; give robot {robot} its own {config_file(Part(ROBOT, robot))} (from "
        "chaincatch secure), or --robot to match"
    )
