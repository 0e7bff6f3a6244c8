"""`chaincatch launch FILE`: start this host's part of a deployment (deployment.py).

Runs, as child processes, the router, the gateway (and an emulated radio for it), the
coordinator and the agents that the deployment file puts on this host (`--host`, default
this machine's hostname), and waits for them. When the game's processes of this host have
ended, the router and the emulated radio (if any) are stopped too.
SIGINT or SIGTERM stops every child with SIGINT (SIGKILL after a grace period). Exit code
0 when every child exited with 0. `--dry-run` prints the command lines instead.
"""

from __future__ import annotations

import argparse
import queue
import shlex
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from chaincatch.deploy import processes
from chaincatch.deploy.deployment import (
    EMULATOR_URL,
    NO_ZENOH,
    SERVICES,
    Process,
    load_deployment,
    secured_config,
)
from chaincatch.errors import ConfigError
from chaincatch.protocol.transport import Inbox, Stop, next_event, stop_on_signals

GRACE = 15.0  # seconds between SIGINT and SIGKILL


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = sub.add_parser(
        "launch",
        help="start this host's part of a deployment file",
        description="Start the router, gateway, coordinator and agents that a deployment "
        "file (TOML) puts on this host, and wait for them.",
    )
    parser.add_argument("file", metavar="FILE", help="the deployment file (see deploy/lab.toml)")
    parser.add_argument(
        "--host",
        default=None,
        help="which host of the file this is (default: this machine's hostname)",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    deployment = load_deployment(args.file)
    host = args.host or socket.gethostname()
    mine = deployment.on(host)
    if not mine:
        raise ConfigError(
            f"the deployment puts nothing on host {host!r}; its hosts are "
            f"{', '.join(deployment.hosts())} (give --host)"
        )
    if deployment.security is not None and not args.dry_run:
        check_credentials(mine, deployment.security, args.file)
    if args.dry_run:
        for process in mine:
            print(shlex.join(command(process)))
        return 0
    inbox: Inbox = queue.SimpleQueue()
    stop_on_signals(inbox)
    return launch(mine, inbox)


def check_credentials(processes: list[Process], security: Path, file: str) -> None:
    """ConfigError naming the first secured config this host lacks, and how to make it."""
    for process in processes:
        config = secured_config(process, security)
        if process.role not in NO_ZENOH and not config.is_file():
            raise ConfigError(
                f"{config} is missing: run 'chaincatch secure {file}' on the base station "
                f"and copy {config.name} into {security} on this host"
            )


def command(process: Process) -> list[str]:
    return processes.chaincatch_argv(*process.argv)


START_ORDER = {"router": 0, "emulator": 1}  # then the rest, in the file's order
URL_TIMEOUT = 30.0  # seconds for the emulated radio to print its URL


@contextmanager
def children(mine: list[Process]) -> Iterator[dict[str, processes.Process]]:
    """The processes started (router first, so the others find it; the emulated radio
    before the gateway, which opens its URL); all stopped on exit."""
    started: dict[str, processes.Process] = {}
    url = EMULATOR_URL
    try:
        for process in sorted(mine, key=lambda p: START_ORDER.get(p.role, 2)):
            argv = [url if arg == EMULATOR_URL else arg for arg in command(process)]
            pipe = subprocess.PIPE if process.role == "emulator" else None
            started[process.name] = proc = processes.spawn(argv, stdout=pipe)
            if process.role == "router":
                time.sleep(1.0)  # a router session takes about 0.5 s to open
            elif process.role == "emulator":
                url = processes.read_line(proc, URL_TIMEOUT, "emulate-radio")
        yield started
    finally:
        processes.stop_all(started.values(), GRACE)
        for proc in started.values():
            if proc.stdout is not None:
                proc.stdout.close()


def launch(processes: list[Process], inbox: Inbox) -> int:
    """Run `processes` until the game's ones end (or a Stop); 0 if all exited with 0."""
    roles = {p.name: p.role for p in processes}
    with children(processes) as started:
        game = [name for name in started if roles[name] not in SERVICES]
        while True:
            if isinstance(next_event(inbox, 0.2), Stop):
                break
            if game and all(started[name].poll() is not None for name in game):
                break
    codes = {name: proc.returncode for name, proc in started.items()}
    failed = {name: code for name, code in codes.items() if code != 0}
    for name, code in sorted(failed.items()):
        print(f"chaincatch launch: {name} exited with {code}", file=sys.stderr)
    return 1 if failed else 0
