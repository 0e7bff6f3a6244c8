"""`chaincatch launch FILE`: start this host's part of a deployment (deployment.py).

Runs, as child processes, the gateway (and an emulated radio for it), the coordinator and
the agents that the deployment file puts on this host (`--host`, default this machine's
hostname), and waits for them.

Game after game: on the coordinator's host each run plays the next game (its number read
from the files on disk, `GameFiles.next_game`), with its own trace, journal and result, and
ends when its game's processes have ended (the emulated radio, if any, is stopped then).
The agents run with `--stay`: a robot host is started once and plays every game until
Ctrl-C. The router outlives the game: it runs detached from the launch that started it
(its pid in FILE's stem.router.pid, its log in stem.router.log, beside FILE), every later
launch uses it, and `launch FILE --stop` stops it.

SIGINT or SIGTERM stops every child with SIGINT (SIGKILL after a grace period), never the
router. Exit code 0 when every child exited with 0. `--dry-run` prints the command lines
instead (and exits 2 if a credential the host needs is missing).
"""

from __future__ import annotations

import argparse
import fcntl
import io
import json
import os
import queue
import shlex
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import IO, Any

from chaincatch.deploy import processes
from chaincatch.deploy.deployment import (
    EMULATOR_URL,
    NO_ZENOH,
    SERVICES,
    STAY,
    Deployment,
    GameFiles,
    Process,
    for_game,
    load_deployment,
    secured_config,
)
from chaincatch.deploy.robot_host import HostLines, relay
from chaincatch.errors import ConfigError, TransportError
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
    parser.add_argument(
        "--stop",
        action="store_true",
        help="stop the router that a launch of FILE left running on this host, and exit",
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    deployment = load_deployment(args.file)
    router = RouterService.of(args.file)
    if args.stop:
        return router.stop()
    host = args.host or socket.gethostname()
    mine = deployment.on(host)
    if not mine:
        raise ConfigError(
            f"the deployment puts nothing on host {host!r}; its hosts are "
            f"{', '.join(deployment.hosts())} (give --host)"
        )
    coordinating = any(p.role == "coordinator" for p in mine)
    number = this_game(deployment, mine)
    mine = [with_files(p, deployment.files, number) for p in mine]
    if coordinating:  # the next launch here starts this host's agents again
        mine = [one_game(p) for p in mine]
    if args.dry_run:
        for process in mine:
            print(shlex.join(command(process)))
    if deployment.security is not None:
        check_credentials(mine, deployment.security, args.file)
    if args.dry_run:
        return 0
    with ExitStack() as held:
        if coordinating:
            held.enter_context(one_game_at_a_time(args.file, deployment.game))
        inbox: Inbox = queue.SimpleQueue()
        stop_on_signals(inbox)
        say(host_line(deployment, mine, number))
        return launch(mine, inbox, Game(deployment, number), router, host)


@contextmanager
def one_game_at_a_time(file: str, game: str) -> Iterator[None]:
    """A lock beside the deployment file while its game is played here: a second launch
    of the coordinator's host would play the same game id at once, on the same journal."""
    path = Path(file)
    lock = path.with_name(f"{path.stem}.game.lock")
    with lock.open("a") as held:
        try:
            fcntl.flock(held.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise ConfigError(
                f"game {game} of {file} is being played by another launch on this host; "
                "wait for its end (or Ctrl-C it), then launch the next game"
            ) from None
        yield


def this_game(deployment: Deployment, mine: list[Process]) -> int | None:
    """The number of the game this host plays now (its coordinator's host only)."""
    if deployment.files is None or not any(p.role == "coordinator" for p in mine):
        return None
    return deployment.files.next_game()


def with_files(process: Process, files: GameFiles | None, number: int | None) -> Process:
    if process.role != "coordinator" or files is None or number is None:
        return process
    return for_game(process, files, number)


def one_game(process: Process) -> Process:
    """An agent that leaves at game over (one beside its coordinator: the game's launch
    is its launch)."""
    if process.role != "agent":
        return process
    return replace(process, argv=tuple(a for a in process.argv if a != STAY))


def say(line: str) -> None:
    print(f"chaincatch launch: {line}", file=sys.stderr, flush=True)


def host_line(deployment: Deployment, mine: list[Process], number: int | None) -> str:
    """What this host is about to run, for the person who started it."""
    agents = [p.name for p in mine if p.role == "agent"]
    parts = [p.name for p in mine if p.role not in ("agent", *SERVICES)]
    done = []
    if parts:
        which = f" #{number}" if number is not None else ""
        done.append(f"game {deployment.game}{which}: {', '.join(parts)}")
    if agents:
        how = "for this game" if parts else "seated game after game (Ctrl-C stops them)"
        done.append(f"agents {', '.join(agents)} of game {deployment.game}, {how}")
    return "; ".join(done) or "the router"


def check_credentials(processes: list[Process], security: Path, file: str) -> None:
    """ConfigError naming the first secured config this host lacks, and how to make it."""
    for process in processes:
        config = secured_config(process, security)
        if process.role in NO_ZENOH or config.is_file():
            continue
        if process.role == "agent":  # a robot host's files come from the base station
            raise ConfigError(
                f"{config} is missing: run 'chaincatch secure {file}' on the base station "
                f"and copy {config.name} into {security} on this host (docs/security.md)"
            )
        raise ConfigError(
            f"{config} is missing: run 'chaincatch secure {file}' here (it writes {security})"
        )


def command(process: Process) -> list[str]:
    return processes.chaincatch_argv(*process.argv)


START_ORDER = {"emulator": 0}  # then the rest, in the file's order
URL_TIMEOUT = 30.0  # seconds for the emulated radio to print its URL


@dataclass(frozen=True)
class Game:
    """The game a launch plays: its deployment and number (None: no files, no number)."""

    deployment: Deployment
    number: int | None

    def result_file(self) -> Path | None:
        files = self.deployment.files
        return Path(files.result_of(self.number)) if files and self.number else None


@contextmanager
def children(
    mine: list[Process], game: Game, said: queue.SimpleQueue[str] | None = None
) -> Iterator[dict[str, processes.Process]]:
    """The processes started (the emulated radio before the gateway, which opens its URL;
    the coordinator's stdout, its result, into the game's result file; with `said`, the
    agents' stderr lines into it); all stopped on exit."""
    started: dict[str, processes.Process] = {}
    url = EMULATOR_URL
    with ExitStack() as files:
        try:
            for process in sorted(mine, key=lambda p: START_ORDER.get(p.role, 1)):
                argv = [url if arg == EMULATOR_URL else arg for arg in command(process)]
                stdout: int | IO[bytes] | None = None
                if process.role == "emulator":
                    stdout = subprocess.PIPE
                elif process.role == "coordinator" and game.result_file() is not None:
                    stdout = files.enter_context(open(str(game.result_file()), "wb"))
                relayed = said is not None and process.role == "agent"
                errors = subprocess.PIPE if relayed else None
                started[process.name] = proc = processes.spawn(argv, stdout=stdout, stderr=errors)
                if said is not None and proc.stderr is not None:
                    text = io.TextIOWrapper(proc.stderr, errors="replace")
                    relay(process.name, text, said)
                if process.role == "emulator":
                    url = processes.read_line(proc, URL_TIMEOUT, "emulate-radio")
            yield started
        finally:
            processes.stop_all(started.values(), GRACE)
            for proc in started.values():
                if proc.stdout is not None:
                    proc.stdout.close()


def launch(
    mine: list[Process], inbox: Inbox, game: Game, router: RouterService, host: str = "here"
) -> int:
    """Run `mine` until the game's ones end (or a Stop); 0 if all exited with 0. The router,
    if it is this host's, is started detached first (or the running one is used). A robot
    host's agents speak through one `HostLines`: one line per game for the host."""
    for process in mine:
        if process.role == "router":
            router.ensure(process)
    rest = [p for p in mine if p.role != "router"]
    if not rest:
        return 0
    roles = {p.name: p.role for p in mine}
    agents = tuple(p.name for p in rest if p.role == "agent")
    robot_host = bool(agents) and "coordinator" not in roles.values()
    said: queue.SimpleQueue[str] = queue.SimpleQueue()
    fold = HostLines(host, agents)
    with children(rest, game, said if robot_host else None) as started:
        playing = [name for name in started if roles[name] not in SERVICES]
        while True:
            stopped = isinstance(next_event(inbox, 0.2), Stop)
            tell(fold, said)
            if stopped:
                break
            if playing and all(started[name].poll() is not None for name in playing):
                break
    tell(fold, said)
    codes = {name: proc.returncode for name, proc in started.items()}
    failed = {name: code for name, code in codes.items() if code != 0}
    for name, code in sorted(failed.items()):
        say(f"{name} exited with {code}")
    if "coordinator" in started:
        report_game(game, router)
    return 1 if failed else 0


def tell(fold: HostLines, said: queue.SimpleQueue[str]) -> None:
    """Print what the agents said since the last time, folded for the host."""
    while True:
        try:
            line = said.get_nowait()
        except queue.Empty:
            return
        for out in fold.feed(line):
            print(out, file=sys.stderr, flush=True)


def game_over_line(which: str, result: dict[str, Any], path: Path) -> str:
    """'game lab #2 over: finished in 64 cycles, 5 catch(es); result in FILE'. A game
    stopped early says the cycle it stopped at (its `steps`, Tc, is max_steps: docs/rules.md §4) and
    that the next launch goes on with it."""
    catches = f"{len(result.get('catches', []))} catch(es)"
    if result.get("stopped"):
        return (
            f"game {which} stopped at cycle {result.get('cycles', '?')}, {catches}; result in "
            f"{path}; the same launch goes on with it"
        )
    how = "finished" if result.get("finished") else "not finished"
    return f"game {which} over: {how} in {result.get('steps')} cycles, {catches}; result in {path}"


def report_game(game: Game, router: RouterService) -> None:
    """The game's end in one line (and its result on stdout for [coordinator] json)."""
    path = game.result_file()
    which = f"{game.deployment.game} #{game.number}" if game.number else game.deployment.game
    try:
        result = json.loads(path.read_text(encoding="utf-8")) if path else None
    except (OSError, ValueError):
        result = None
    if path is None:
        pass  # no files: the coordinator said it all (its --json on stdout, if asked)
    elif not isinstance(result, dict):
        say(f"game {which} ended without a result (it goes on at the next launch)")
    else:
        say(game_over_line(which, result, path))
        if game.deployment.show_result:
            print(json.dumps(result), flush=True)
    if router.running() is not None:
        say(
            "the router stays up for the next game: run the same launch again to play it, "
            f"'chaincatch launch {router.file} --stop' to stop the router"
        )


# --- the router, which outlives the games ---------------------------------------------------

ROUTER_UP_TIMEOUT = 30.0  # seconds for a router to say it listens
SAY_EVERY = 5.0


def started_at(pid: int) -> str:
    """When process `pid` started, in clock ticks since boot (/proc/PID/stat, field 22)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    return stat.rsplit(")", 1)[1].split()[19]


@dataclass(frozen=True)
class RouterService:
    """The router of a deployment on this host: detached, found again by its pid file."""

    file: str  # the deployment file
    pid_file: Path
    log_file: Path

    @classmethod
    def of(cls, file: str) -> RouterService:
        path = Path(file)
        return cls(file, path.with_name(f"{path.stem}.router.pid"),
                   path.with_name(f"{path.stem}.router.log"))  # fmt: skip

    def running(self) -> int | None:
        """The pid of this deployment's router, if it runs: the pid file's process, started
        when the file says (a pid used again by another process is not it)."""
        try:
            pid, started = self.pid_file.read_text().split()
            if started != started_at(int(pid)):
                return None
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except (OSError, ValueError):
            return None
        return int(pid) if b"router" in cmdline and b"chaincatch" in cmdline else None

    def ensure(self, process: Process) -> None:
        """Start the router detached (its own session: a Ctrl-C here does not reach it),
        unless it runs; wait until it listens, saying so."""
        pid = self.running()
        if pid is not None:
            say(f"the router of {self.file} is up (pid {pid}): this game uses it")
            return
        with self.log_file.open("wb") as log:
            proc = subprocess.Popen(
                command(process),
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=log,
                start_new_session=True,
            )
        self.pid_file.write_text(f"{proc.pid} {started_at(proc.pid)}\n")
        self.wait_listening(proc)
        say(f"router started (pid {proc.pid}, log {self.log_file}); it outlives the game")

    def wait_listening(self, proc: processes.Process) -> None:
        def still_waiting(seconds: float) -> None:
            say(f"waiting for the router to listen: {seconds:.0f} of {ROUTER_UP_TIMEOUT:g} s")

        if processes.wait_ready(
            proc, self.log_file, "listening on", ROUTER_UP_TIMEOUT, still_waiting, SAY_EVERY
        ):
            return
        tail = self.log_file.read_text(errors="replace").strip().splitlines()[-1:]
        processes.stop(proc)
        self.pid_file.unlink(missing_ok=True)
        raise TransportError(
            f"the router did not start ({' '.join(tail) or 'no output'}); see {self.log_file}"
        )

    def stop(self) -> int:
        """`launch FILE --stop`: SIGINT the router, SIGKILL it after GRACE s; exit code 0."""
        pid = self.running()
        if pid is None:
            say(f"no router of {self.file} runs on this host")
            self.pid_file.unlink(missing_ok=True)
            return 0
        os.kill(pid, signal.SIGINT)
        deadline = time.monotonic() + GRACE
        while Path(f"/proc/{pid}").exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        if Path(f"/proc/{pid}").exists():
            os.kill(pid, signal.SIGKILL)
        self.pid_file.unlink(missing_ok=True)
        say(f"router stopped (pid {pid})")
        return 0
