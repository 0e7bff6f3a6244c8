"""`chaincatch gateway --port URL --robots FILE`: the XBee gateway of one game.

Opens the base-station radio at URL (a device path, a pty, ``socket://127.0.0.1:PORT``:
anything `serial.serial_for_url` opens) with the robots of FILE, joins the game's Zenoh
network with the project's one config builder (default: a client of tcp/127.0.0.1:7447,
where `chaincatch coordinator` listens), and follows game `--game` (gateway/bridge.py):
each robot gets its start and every cycle's move; the moves-done report and the link health
go out on `chaincatch/<game>/gateway/done` and `.../gateway/health` (docs/robots.md). With
an overhead camera on `chaincatch/<game>/camera/poses`, robots seen off their cell are brought
back (gateway/strays.py).
Exit code 0 on game over, SIGINT and SIGTERM.
"""

from __future__ import annotations

import argparse
import queue
import sys

from chaincatch.checks import integer, number
from chaincatch.defaults import DEFAULT_ENDPOINT
from chaincatch.errors import ConfigError
from chaincatch.gateway.bridge import BridgeSettings, run_bridge
from chaincatch.gateway.config import load_radio_config
from chaincatch.gateway.gateway import Gateway
from chaincatch.gateway.strays import LoopSettings
from chaincatch.node_options import add_node_options, setup_logging
from chaincatch.protocol.transport import Inbox, ignore_signals, stop_on_signals
from chaincatch.protocol.zconfig import (
    ZenohOptions,
    add_zenoh_options,
    build_config,
    options_from_args,
)
from chaincatch.protocol.zenoh_transport import ZenohTransport


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser(
        "gateway",
        help="the XBee gateway: the game's moves to the robots' radio",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="the base station's serial port: /dev/ttyUSB0, a pty, socket://HOST:PORT",
    )
    p.add_argument("--robots", required=True, metavar="FILE", help="robot config file (TOML)")
    p.add_argument(
        "--baud",
        type=integer(1, 10_000_000),
        default=None,
        help="serial speed (default: the file's)",
    )
    p.add_argument(
        "--api-mode",
        type=integer(),
        choices=(1, 2),
        default=2,
        help="the base station's ATAP (default 2, escaped)",
    )
    p.add_argument(
        "--check-ap",
        action="store_true",
        help="ask the base station for ATAP first and refuse a wrong API mode",
    )
    p.add_argument(
        "--drain",
        type=number(low=0),
        default=10.0,
        metavar="S",
        help="after game over: seconds the robots may take to finish (default 10)",
    )
    camera = p.add_argument_group(
        "camera", "bringing strays back with the overhead camera's poses (docs/robots.md)"
    )
    camera.add_argument(
        "--camera-stale",
        type=number(low=0.01),
        default=LoopSettings.stale_s,
        metavar="S",
        help="no frame for this long: the camera has stopped (default %(default)g)",
    )
    camera.add_argument(
        "--camera-lag",
        type=number(low=0),
        default=LoopSettings.lag_s,
        metavar="S",
        help="a frame this soon after a move may still show the robot moving (default %(default)g)",
    )
    camera.add_argument(
        "--camera-look",
        type=number(low=0),
        default=LoopSettings.look_s,
        metavar="S",
        help="a cycle's moves wait at most this for a frame of the robots at rest "
        "(default %(default)g)",
    )
    camera.add_argument(
        "--stray-give-up",
        type=integer(1, 1000),
        default=LoopSettings.give_up,
        metavar="N",
        help="a robot still off its cell after N cycles has its move reported failed "
        "(default %(default)d)",
    )
    add_node_options(p)
    add_zenoh_options(p)
    p.set_defaults(func=run)


def check_api_mode(gw: Gateway, api_mode: int) -> None:
    answer = gw.at_command("AP")
    if answer is None:
        raise ConfigError(
            f"the radio on {gw.port.url} did not answer ATAP: check the port, "
            "the baud (--baud) and that the module is in API mode"
        )
    if answer.value != bytes([api_mode]):
        raise ConfigError(
            f"the base station is in API mode {answer.value.hex() or '?'}, not "
            f"{api_mode}: set ATAP {api_mode} with XCTU (or pass --api-mode)"
        )


def main(
    port: str,
    robots: str,
    settings: BridgeSettings,
    network: ZenohOptions,
    *,
    baud: int | None = None,
    api_mode: int = 2,
    check_ap: bool = False,
) -> int:
    """Run the gateway of game `settings.game` for the robots of file `robots` on `port`."""
    config = load_radio_config(robots)
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    zconfig = build_config(network.with_defaults(connect=[DEFAULT_ENDPOINT]))
    with (
        Gateway.open(port, config, baud=baud, escaped=api_mode == 2) as gw,
        ZenohTransport.open(zconfig, retry_for=settings.join_timeout, inbox=inbox) as transport,
    ):
        if check_ap:
            check_api_mode(gw, api_mode)
        print(
            f"chaincatch gateway: game {settings.game}, {len(config.robots)} robot(s) on {port}",
            file=sys.stderr,
            flush=True,
        )
        try:
            return run_bridge(transport, inbox, gw, settings)
        finally:
            ignore_signals()  # leaving now: closing the session must not be interrupted


def run(args: argparse.Namespace) -> int:
    setup_logging(args.verbose)
    loop = LoopSettings(
        stale_s=args.camera_stale,
        lag_s=args.camera_lag,
        look_s=args.camera_look,
        give_up=args.stray_give_up,
    )
    settings = BridgeSettings(
        args.game, join_timeout=args.join_timeout, drain_s=args.drain, loop=loop
    )
    return main(
        args.port,
        args.robots,
        settings,
        options_from_args(args),
        baud=args.baud,
        api_mode=args.api_mode,
        check_ap=args.check_ap,
    )
