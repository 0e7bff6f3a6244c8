"""`chaincatch play` as a function: the coordinator here, one OS process per agent, over Zenoh.

Nothing to set up: the coordinator opens a peer session listening on a free port of
127.0.0.1 (multicast scouting off), and every agent process is a Zenoh client of that one
endpoint (clients see the coordinator's data, peers behind it would not: docs/deploy.md; and
no agent opens links to the others). Agents start in parallel; the join timeout grows with
their number, since 100 Python processes take a while to import numpy and Zenoh on two
cores.

Hooks: `PlayOptions.hardware` makes the coordinator wait each cycle for the XBee gateway's
"every move done" (`--hardware emulated`); `on_ready(game, endpoint, agents)`
runs once the agents are started (`--monitor` serves the monitor page from there; the
gateway and a monitor join with `agents.network.options_of(part)`: their own credential
under `--secure`), and the coordinator's endpoint is printed so that `chaincatch monitor --connect` can follow too.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import sys
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import AbstractContextManager, ExitStack, contextmanager
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

from chaincatch.coordinator.engine import Placement, start_game
from chaincatch.coordinator.game_cli import join_timeout_for
from chaincatch.coordinator.hardware import HardwareSettings
from chaincatch.coordinator.journal import JournalFile
from chaincatch.coordinator.node import CoordinatorSettings, FrameSink, Outcome, run_coordinator
from chaincatch.coordinator.rules import Cycle
from chaincatch.deploy.processes import (
    Child,
    Template,
    chaincatch_argv,
    free_port,
    log_dir,
    spawn,
    stop_all,
    wait_all,
)
from chaincatch.errors import EXIT_INTERRUPTED, TooLate, TransportError
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import GameState
from chaincatch.protocol.transport import Inbox
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

log = logging.getLogger("chaincatch.play")


@dataclass(frozen=True)
class PlayNetwork:
    """Where a game's processes meet: the coordinator's transport, and each agent's options."""

    transport: ZenohTransport
    endpoint: str  # printed, and given to on_ready
    agent_options: Callable[[str], ZenohOptions]  # robot name -> its Zenoh options
    # "gateway" or "monitor" -> its Zenoh options (None: a plain client of `endpoint`)
    part_options: Callable[[str], ZenohOptions] | None = None

    def options_of(self, part: str) -> ZenohOptions:
        """How the gateway or a monitor of this game joins it (its own credential, if any)."""
        if self.part_options is not None:
            return self.part_options(part)
        return ZenohOptions(connect=(self.endpoint,))


# (robot names, game id) -> the network, open while the context lasts
NetworkFactory = Callable[[Sequence[str], str], AbstractContextManager[PlayNetwork]]


@dataclass(frozen=True)
class PlayOptions:
    """How `play` runs its processes (plain values: tests call `play` without a shell)."""

    join_timeout: float | None = None  # None: 60 s + 1 s per agent
    deadline: float = 10.0
    agent_argv: tuple[str, ...] = ()  # extra arguments for every agent process
    python: str = sys.executable
    hardware: HardwareSettings | None = None  # robots behind a gateway (see the module doc)
    log_dir: str | None = None  # agents' stderr logs (default: a temporary directory)
    network: NetworkFactory | None = None  # None: loopback_network (--secure: TLS and ACL)
    on_frame: FrameSink | None = None  # the coordinator's monitor frames (an MCAP recording)
    rate: float = 0.0  # at most this many cycles a second (0: as fast as possible)
    journal: str | None = None  # the coordinator journals each cycle here (a new file: play
    # never resumes; bench_play --journal measures its cost)
    listen: str | None = None  # the coordinator's endpoint (None: a free 127.0.0.1 port)
    linger: float = 3.0  # after game over: at most this long for the agents and gateway to go
    # hardware mode: where the camera saw the robots, once a cycle (the trace's "observed")
    on_observed: Callable[[dict[str, Any]], None] | None = None

    def timeout_for(self, agents: int) -> float:
        return join_timeout_for(agents, self.join_timeout)


@contextmanager
def coordinator_session(
    tries: int = 5, listen: str | None = None
) -> Iterator[tuple[ZenohTransport, str]]:
    """A peer session listening on `listen`, else on a free 127.0.0.1 port; its endpoint."""
    for attempt in range(1 if listen else tries):
        endpoint = listen or f"tcp/127.0.0.1:{free_port()}"
        try:
            transport = ZenohTransport.open(
                build_config(ZenohOptions(mode="peer", listen=(endpoint,)))
            )
        except TransportError:
            if listen or attempt == tries - 1:
                raise
            continue  # another process took the port between our probe and the bind
        with transport:
            yield transport, endpoint
        return


@contextmanager
def loopback_network(
    names: Sequence[str], game: str, listen: str | None = None
) -> Iterator[PlayNetwork]:
    """The coordinator's peer session on `listen` (default: a free 127.0.0.1 port); agents
    are its clients."""
    with coordinator_session(listen=listen) as (transport, endpoint):
        yield PlayNetwork(transport, endpoint, lambda name: ZenohOptions(connect=(endpoint,)))


@dataclass
class AgentProcesses:
    """The agent processes of one game, by robot name; stopped with SIGINT on exit.

    With a `template` they are forked from it (same interpreter: no start-up, no imports),
    otherwise spawned.
    """

    procs: dict[str, Child] = field(default_factory=dict)
    logs: dict[str, Path] = field(default_factory=dict)
    codes: dict[str, int] = field(default_factory=dict)
    template: Template | None = None
    network: PlayNetwork | None = None  # where they play: on_ready's gateway and monitor too
    # the game was stopped (Ctrl-C, absent robots): an agent still waiting for its seat
    # would wait out its join timeout, so all are stopped at once instead of waited for
    game_stopped: bool = False

    def start(self, name: str, argv: Sequence[str], log_path: Path) -> None:
        self.logs[name] = log_path
        if self.template is not None:
            self.procs[name] = self.template.fork(argv[3:], log_path)  # argv: python -m chaincatch
        else:
            self.procs[name] = spawn(argv, log_path)

    def failed(self) -> dict[str, int]:
        """The agents that exited with an error (one refused because the game was already
        over played nothing and did nothing wrong: see `too_late`)."""
        return {n: code for n, code in self.codes.items() if not fine(code, self.game_stopped)}

    def too_late(self) -> list[str]:
        """The agents whose game was over before they were seated (play stopped early)."""
        return [name for name, code in self.codes.items() if code == TooLate.exit_code]

    def stop(self, grace: float = 20.0) -> None:
        """Wait for the agents to leave (not when the game was stopped); SIGINT those that
        stay, SIGKILL after `grace`."""
        if not self.game_stopped:
            wait_all(self.procs.values(), grace / 2)
        codes = stop_all(self.procs.values(), grace / 2)
        self.codes = dict(zip(self.procs, codes, strict=True))


INTERRUPTED = (EXIT_INTERRUPTED, -signal.SIGINT)  # by a command; by SIGINT before it began


def fine(code: int, stopped: bool = False) -> bool:
    """An exit code of a game's process that is no failure: 0, an agent too late, and in a
    game that was stopped, a process interrupted while it started (the stop's SIGINT, or
    the terminal's Ctrl-C that reaches every process of play at once)."""
    return code in (0, TooLate.exit_code) or (stopped and code in INTERRUPTED)


def agent_argv(
    options: PlayOptions,
    name: str,
    game: str,
    endpoint: str,
    timeout: float,
    network: ZenohOptions | None = None,
) -> list[str]:
    """The agent's command line: `network` if given, else a client of `endpoint`."""
    network = network or ZenohOptions(connect=(endpoint,))
    return chaincatch_argv(
        "agent",
        "--robot",
        name,
        "--game",
        game,
        *network.argv(),
        "--join-timeout",
        f"{timeout:g}",
        *options.agent_argv,
        python=options.python,
    )


@contextmanager
def agent_processes(
    names: Sequence[str],
    game: str,
    endpoint: str,
    options: PlayOptions,
    network: Callable[[str], ZenohOptions] | None = None,
) -> Iterator[AgentProcesses]:
    """One agent process per robot name, started at once; all of them stopped on exit."""
    timeout = options.timeout_for(len(names))
    with log_dir(options.log_dir, "chaincatch-play-") as logs:
        agents = AgentProcesses(template=Template() if Template.available(options.python) else None)
        grace = 20.0 + 0.2 * len(names)  # 100 exits are slow on two busy cores
        try:
            for name in names:
                mine = network(name) if network is not None else None
                argv = agent_argv(options, name, game, endpoint, timeout, mine)
                agents.start(name, argv, logs / f"{name}.log")
            yield agents
        except BaseException:
            agents.game_stopped = True  # no game over will come: stop them now
            agents.stop(grace)
            raise
        agents.stop(grace)
        report_failures(agents)


def report_failures(agents: AgentProcesses) -> None:
    for name, code in sorted(agents.failed().items()):
        tail = _tail(agents.logs[name])
        log.warning("agent %s exited with %d%s", name, code, f": {tail}" if tail else "")
    if late := agents.too_late():
        log.info("%d agent(s) not seated before the game ended: %s", len(late), ", ".join(late))


def _tail(path: Path, lines: int = 3) -> str:
    try:
        return " | ".join(path.read_text(errors="replace").strip().splitlines()[-lines:])
    except OSError:
        return ""


def new_game_id() -> str:
    return f"play-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def play(
    params: Params,
    placement: Placement | None = None,
    options: PlayOptions | None = None,
    on_start: Callable[[GameState], None] | None = None,
    on_cycle: Callable[[Cycle], None] | None = None,
    inbox: Inbox | None = None,
    on_ready: Callable[[str, str, AgentProcesses], None] | None = None,
) -> tuple[Outcome, dict[str, int]]:
    """Play one game with one process per agent; its outcome and the agents' exit codes.

    `inbox` lets the caller stop the game (put a `Stop`); `on_ready(game, endpoint,
    agents)` is called once the agents are started (tests use it to kill one).
    """
    options = options or PlayOptions()
    start = start_game(params, placement)
    if on_start is not None:
        on_start(start)
    inbox = inbox if inbox is not None else queue.SimpleQueue()
    game = new_game_id()
    settings = coordinator_settings(game, params, options)
    network = options.network or partial(loopback_network, listen=options.listen)
    with ExitStack() as stack, network(start.names, game) as net:
        if options.journal is not None:
            journal = stack.enter_context(JournalFile.open(options.journal, game, start))
            settings = replace(settings, journal=journal)
        endpoint = net.endpoint
        print(f"chaincatch play: game {game} on {endpoint}", file=sys.stderr)
        with agent_processes(start.names, game, endpoint, options, net.agent_options) as agents:
            agents.network = net
            if on_ready is not None:
                on_ready(game, endpoint, agents)
            outcome = run_coordinator(net.transport, inbox, start, settings, on_cycle=on_cycle)
            agents.game_stopped = outcome.aborted
    return outcome, agents.codes


def coordinator_settings(game: str, params: Params, options: PlayOptions) -> CoordinatorSettings:
    """How long the coordinator waits for the agents, and what it tells the caller."""
    return CoordinatorSettings(
        game,
        join_timeout=options.timeout_for(params.agents),
        deadline=options.deadline,
        hardware=options.hardware,
        on_frame=options.on_frame,
        rate=options.rate,
        on_observed=options.on_observed,
        linger=options.linger,
    )
