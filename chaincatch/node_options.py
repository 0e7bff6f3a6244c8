"""The command-line options and logging that every game process shares.

`chaincatch agent`, `coordinator` and `gateway` each take `--game`, `--verbose` and (but
the coordinator) `--join-timeout` from here, and log in one format.
"""

from __future__ import annotations

import argparse
import logging

from chaincatch.checks import key_name, seconds
from chaincatch.defaults import DEFAULT_GAME


def add_node_options(parser: argparse.ArgumentParser, join_timeout: bool = True) -> None:
    """Options every game process shares: the game id, the join timeout, the log level."""
    parser.add_argument(
        "--game",
        default=DEFAULT_GAME,
        type=key_name("game id"),
        metavar="ID",
        help=f"game id: the key namespace chaincatch/ID/ (default {DEFAULT_GAME})",
    )
    if join_timeout:
        parser.add_argument(
            "--join-timeout",
            type=seconds,
            default=60.0,
            metavar="S",
            help="seconds to wait for the coordinator's answer (default 60)",
        )
    parser.add_argument("--verbose", "-v", action="store_true", help="log what happens (INFO)")


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(name)s: %(message)s"
    )
