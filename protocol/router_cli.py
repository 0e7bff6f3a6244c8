"""`chaincatch router`: a Zenoh router in this process (zenoh-python's router mode, no zenohd).

For games over several machines: the coordinator and every agent connect to it as
clients. It runs until SIGINT or SIGTERM (exit code 0).
"""

from __future__ import annotations

import argparse
import queue
import sys

from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.protocol.transport import (
    Inbox,
    Stop,
    ignore_signals,
    next_event,
    stop_on_signals,
)
from chaincatch.protocol.zconfig import (
    ZenohOptions,
    add_zenoh_options,
    build_config,
    exposure_warning,
    listen_endpoints,
    options_from_args,
)
from chaincatch.protocol.zenoh_transport import ZenohTransport


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "router",
        help="a Zenoh router for games over several machines",
        description="Run a Zenoh router (no zenohd needed). Give --listen tcp/0.0.0.0:7447 "
        "to let other machines in (the default only listens on 127.0.0.1).",
    )
    add_zenoh_options(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    return main(options_from_args(args))


def main(network: ZenohOptions, inbox: Inbox | None = None) -> int:
    """Route until a Stop arrives in `inbox` (SIGINT or SIGTERM when None)."""
    if inbox is None:
        inbox = queue.SimpleQueue()
        stop_on_signals(inbox)
    options = network.with_defaults(listen=[DEFAULT_ENDPOINT], mode="router")
    config = build_config(options)
    warning = exposure_warning(config, "router")
    if warning:
        print(warning, file=sys.stderr, flush=True)
    with ZenohTransport.open(config):
        print(
            f"chaincatch router: listening on {', '.join(listen_endpoints(config))}",
            file=sys.stderr,
            flush=True,
        )
        while not isinstance(next_event(inbox, 1.0), Stop):
            continue
        ignore_signals()
    return 0
