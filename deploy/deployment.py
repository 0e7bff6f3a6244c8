"""A deployment file (TOML): which robot runs on which host, with which strategy and endpoints.

    [game]                      # the game: any parameter by its rules.md §3 name (not "agents")
    id = "lab"                  # the key namespace chaincatch/lab/
    seed = 1
    escapee = "k-circle"

    [router]                    # optional: a `chaincatch router` on this host
    host = "base"
    listen = ["tcp/0.0.0.0:7447"]

    [coordinator]
    host = "base"
    connect = ["tcp/127.0.0.1:7447"]
    deadline = 10               # seconds a cycle waits for moves
    join_timeout = 120
    trace = "lab.jsonl"         # optional: game N's trace is lab.N.jsonl
    journal = "lab.journal"     # optional: game N's journal is lab.N.journal (default:
                                #   beside its trace, lab.N.jsonl.journal); its result
                                #   is lab.N.result.json (GameFiles)

    [gateway]                   # optional: the robots' radio; the coordinator then runs
    host = "base"               #   in hardware mode (it waits for every move done)
    port = "/dev/ttyUSB0"       # the base station's serial port, or "emulated"
    robots = "lab-robots.toml"  # the robot file (docs/robots.md), relative to this file
    baud = 9600                 # optional: instead of the robot file's

    [hosts.pi-a]                # endpoints of every process on that host, unless its own
    connect = ["tcp/192.168.1.10:7447"]

    [security]                  # optional: the credentials of `chaincatch secure ... --out DIR`
    dir = "lab-creds"           # relative to this file; every process then runs with its own
                                # DIR/<part>.json5 (TLS, its credential) instead of endpoints

    [[robots]]                  # one table per robot, in id order
    name = "fb1"
    host = "pi-a"
    escapee = "naive"           # optional: this robot's own strategies
    chain = "variance"

Any process may also give `config = "configs/client.json5"` (a Zenoh config file, relative
to the deployment file), `mode`, `listen` and `cfg = ["KEY:VALUE", ...]`.
`Deployment.on(host)` gives this host's processes; the launcher (launch_cli.py) runs them.
With `port = "emulated"` the gateway's host also runs `chaincatch emulate-radio` for the
robot file, and the gateway opens the URL it prints (`EMULATOR_URL` in the plan).

Games are numbered: a deployment plays game 1, then game 2, ..., all under the same game
id (so the same credentials and keys), each with its own files (`GameFiles`: the number
before the suffix, lab.jsonl -> lab.2.jsonl). The coordinator's argv carries the
placeholders TRACE_OF_GAME, JOURNAL_OF_GAME; `for_game(process, files, n)` fills them in.
Which game is next is read from the disk (`GameFiles.next_game`): the last game whose
journal is there without a finished result goes on (a crash), else a new number.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from chaincatch.checks import (
    exact_bool,
    exact_list,
    exact_name,
    exact_number,
    exact_path,
    exact_table,
    only_keys,
)
from chaincatch.defaults import DEFAULT_GAME
from chaincatch.errors import ConfigError
from chaincatch.protocol.access import ROBOT, Part, config_file
from chaincatch.protocol.params import (
    CHAIN_STRATEGIES,
    ESCAPEE_STRATEGIES,
    check_param,
    make_params,
    strategy_name_problem,
)
from chaincatch.protocol.zconfig import MODES, ZenohOptions
from chaincatch.tomlfile import Key, Locate, load_toml, plain

PROCESS_KEYS = {"host", "config", "mode", "connect", "listen", "cfg"}
COORDINATOR_KEYS = PROCESS_KEYS | {
    "deadline",
    "join_timeout",
    "hardware_timeout",
    "trace",
    "json",
    "journal",
    "absent_limit",
}
GATEWAY_KEYS = PROCESS_KEYS | {"port", "robots", "baud"}
EMULATED = "emulated"  # [gateway] port: an emulated radio on the gateway's host
EMULATOR_URL = "{the URL emulate-radio prints}"  # the launcher puts it in the gateway's argv
SERVICES = frozenset({"router", "emulator"})  # run for the game's processes, then stopped
ROBOT_KEYS = PROCESS_KEYS | {"name", "escapee", "chain"}
TRACE_OF_GAME = "{the trace of this game}"  # for_game puts game N's file names there
JOURNAL_OF_GAME = "{the journal of this game}"
STAY = "--stay"  # an agent's: seated game after game
BOOLEAN_FLAGS = {"allow_stay", "join_grace"}  # --x / --no-x


@dataclass(frozen=True)
class Process:
    """One process of a deployment: its role, its host and its command-line arguments."""

    role: str  # "router", "coordinator", "agent", "gateway" or "emulator"
    name: str
    host: str
    argv: tuple[str, ...]
    net: ZenohOptions = field(default_factory=ZenohOptions)  # its endpoints (secure.py reads them)


def numbered(path: str, n: int) -> str:
    """`path` with game number `n` before its suffix: lab.jsonl -> lab.3.jsonl."""
    p = Path(path)
    name = f"{p.stem}.{n}{p.suffix}" if p.suffix else f"{p.name}.{n}"
    return str(p.with_name(name))


@dataclass(frozen=True)
class GameFiles:
    """Where game N of a deployment keeps its trace, journal and result (module doc)."""

    trace: str | None = None  # the [coordinator] trace, as written (no number)
    journal: str | None = None  # the [coordinator] journal, if given (else beside the trace)

    def trace_of(self, n: int) -> str | None:
        return numbered(self.trace, n) if self.trace else None

    def journal_of(self, n: int) -> str:
        trace = self.trace_of(n)
        return numbered(self.journal, n) if self.journal else f"{trace}.journal"

    def result_of(self, n: int) -> str:
        base = Path(self.trace or str(self.journal))
        return str(base.with_name(f"{base.stem}.{n}.result.json"))

    def exists(self, n: int) -> bool:
        trace = self.trace_of(n)
        return Path(self.journal_of(n)).exists() or (trace is not None and Path(trace).exists())

    def finished(self, n: int) -> bool:
        """Whether game n ended by its rules (its result is written and was not stopped)."""
        try:
            result = json.loads(Path(self.result_of(n)).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(result, dict) and not result.get("stopped", False)

    def next_game(self) -> int:
        """The game to play now: the last one if it has a journal but did not finish (it
        crashed or was stopped: it goes on), else the one after the last."""
        last = 0
        while self.exists(last + 1):
            last += 1
        if last and Path(self.journal_of(last)).exists() and not self.finished(last):
            return last
        return last + 1


def for_game(process: Process, files: GameFiles, n: int) -> Process:
    """`process` with game `n`'s file names in place of the placeholders."""
    names = {TRACE_OF_GAME: files.trace_of(n) or "", JOURNAL_OF_GAME: files.journal_of(n)}
    return replace(process, argv=tuple(names.get(arg, arg) for arg in process.argv))


@dataclass(frozen=True)
class Deployment:
    game: str
    processes: tuple[Process, ...]
    robots: tuple[str, ...] = field(default=())
    security: Path | None = None  # the [security] dir: the parts' secured Zenoh configs
    files: GameFiles | None = None  # None: the games keep no files
    show_result: bool = False  # [coordinator] json: the result on launch's stdout too

    def hosts(self) -> list[str]:
        return sorted({p.host for p in self.processes})

    def on(self, host: str) -> list[Process]:
        return [p for p in self.processes if p.host == host]


def load_deployment(path: str | Path) -> Deployment:
    path = Path(path)
    doc = load_toml(path, "deployment file")
    return parse_deployment(doc.data, path.parent, doc.at)


def parse_deployment(
    data: dict[str, Any], base: Path = Path("."), at: Locate | None = None
) -> Deployment:
    """A deployment from the TOML's tables; ConfigError naming the key that is wrong (and,
    through `at`, its file and line)."""
    at = at or plain("the deployment")
    _check_tables(data, at)
    security = _security(data.get("security"), base, at)
    game_table = dict(data.get("game", {}))
    game = exact_name(game_table.pop("id", DEFAULT_GAME), at("game", "id"))
    robots, names = _robots(data.get("robots", []), at)
    game_args = game_argv(game_table, len(names), at)
    hosts = data.get("hosts", {})
    for host, table in hosts.items():
        _host_defaults(host, table, at)
    processes: list[Process] = []
    if "router" in data:
        processes.append(_router(data["router"], hosts, base, at))
    if "coordinator" not in data:
        raise ConfigError(f"{at()}: no [coordinator]; say on which host it runs")
    hardware = "gateway" in data
    if hardware:
        processes += _gateway(data["gateway"], hosts, base, game, at)
    coordinator, files = _coordinator(
        data["coordinator"], hosts, base, game, names, game_args, hardware, at
    )
    processes.append(coordinator)
    processes += [_agent(r, i, hosts, base, game, at) for i, r in enumerate(robots)]
    if security is not None:
        processes = [_secured(p, security) if p.role not in NO_ZENOH else p for p in processes]
    show = exact_bool(data["coordinator"].get("json", False), at("coordinator", "json"))
    return Deployment(game, tuple(processes), names, security, files, show)


def _check_tables(data: dict[str, Any], at: Locate) -> None:
    """Only the deployment's known tables, each a table ([[robots]]: a list of them)."""
    tables = {"game", "router", "coordinator", "gateway", "hosts", "robots", "security"}
    only_keys(data, tables, at)
    for key in tables - {"robots"}:
        if key in data:
            exact_table(data[key], at(key))


def _robots(value: Any, at: Locate) -> tuple[list[dict[str, Any]], tuple[str, ...]]:
    """The [[robots]] tables and their names: at least one robot, no name twice."""
    robots = exact_list(value, at("robots"), "one [[robots]] table per robot")
    if not robots:
        raise ConfigError(f"{at()}: no [[robots]]; add one table per robot")
    tables = [exact_table(r, at("robots", i)) for i, r in enumerate(robots)]
    names = tuple(
        exact_name(r.get("name", ""), at("robots", i, "name")) for i, r in enumerate(tables)
    )
    if len(set(names)) != len(names):
        twice = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"{at('robots')}: two [[robots]] have the same name {twice!r}")
    return tables, names


def _host_defaults(host: str, table: Any, at: Locate) -> None:
    """[hosts.NAME]: a table of the endpoints of every process on that host."""
    only_keys(exact_table(table, at("hosts", host)), PROCESS_KEYS - {"host"},
              lambda key: at("hosts", host, key))  # fmt: skip


NO_ZENOH = {"emulator"}  # roles that open no Zenoh session (the emulated radio)


def _security(table: Any, base: Path, at: Locate) -> Path | None:
    """The [security] table's dir (relative to the deployment file), or None."""
    if table is None:
        return None
    only_keys(table, {"dir"}, lambda key: at("security", key))
    folder = table.get("dir")
    if not isinstance(folder, str) or not folder:
        raise ConfigError(
            f'{at("security", "dir")}: [security] needs dir = "DIR", the directory of '
            "chaincatch secure FILE --out DIR"
        )
    return Path(base / exact_path(folder, at("security", "dir")))


def secured_config(process: Process, security: Path) -> Path:
    """The Zenoh config of `process` in a [security] dir (written by chaincatch secure)."""
    part = Part(ROBOT, process.name) if process.role == "agent" else Part(process.role)
    return security / config_file(part)


def _secured(process: Process, security: Path) -> Process:
    """`process` with its endpoints replaced by its own secured config (its cfg kept)."""
    net_argv = process.net.argv()
    head = list(process.argv[: len(process.argv) - len(net_argv)])
    config = ZenohOptions(config=str(secured_config(process, security)), cfg=process.net.cfg)
    return replace(process, argv=(*head, *config.argv()))


def game_argv(table: dict[str, Any], agents: int, at: Locate | None = None) -> list[str]:
    """The game's parameters as `chaincatch coordinator` options (checked by make_params)."""
    at = at or plain("the deployment")
    if "agents" in table:
        raise ConfigError(
            f"{at('game', 'agents')}: [game] must not set agents: the game has one agent per "
            "[[robots]]"
        )
    literal = exact_bool(table.get("literal", False), at("game", "literal"))
    given = {k: check_param(k, v, at("game", k)) for k, v in table.items() if k != "literal"}
    try:
        make_params(literal=literal, agents=agents, **given)
    except ConfigError as exc:
        raise ConfigError(f"{at('game')}: {exc}") from None
    out: list[str] = []
    for key, value in table.items():
        flag = "--" + key.replace("_", "-")
        if key == "literal":
            out += [flag] if value else []
        elif key in BOOLEAN_FLAGS:
            out.append(flag if value else "--no-" + key.replace("_", "-"))
        else:
            out += [flag, str(value)]
    return out


def _network(
    table: dict[str, Any], hosts: dict[str, Any], base: Path, at: Locate, *where: Key
) -> tuple[str, ZenohOptions]:
    host = table.get("host")
    if not isinstance(host, str) or not host:
        raise ConfigError(f'{at(*where)} needs host = "NAME" (the machine it runs on)')
    defaults = hosts.get(host, {})
    merged = {**defaults, **{k: v for k, v in table.items() if k in PROCESS_KEYS}}
    mode = merged.get("mode")
    if mode is not None and mode not in MODES:
        raise ConfigError(f"{at(*where, 'mode')}: mode {mode!r} is not one of {', '.join(MODES)}")
    config = merged.get("config")
    if config is not None:
        config = str(base / exact_path(config, at(*where, "config")))
    return host, ZenohOptions(
        config or None,
        mode,
        _strings(merged, "connect", at, *where),
        _strings(merged, "listen", at, *where),
        _strings(merged, "cfg", at, *where),
    )


def _strings(table: dict[str, Any], key: str, at: Locate, *where: Key) -> tuple[str, ...]:
    value = table.get(key, [])
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{at(*where, key)}: {key} must be a list of strings")
    return tuple(value)


def _router(table: dict[str, Any], hosts: dict[str, Any], base: Path, at: Locate) -> Process:
    only_keys(table, PROCESS_KEYS, lambda key: at("router", key))
    host, net = _network(table, hosts, base, at, "router")
    return Process("router", "router", host, ("router", *net.argv()), net)


def _coordinator(
    table: dict[str, Any],
    hosts: dict[str, Any],
    base: Path,
    game: str,
    names: tuple[str, ...],
    game_args: list[str],
    hardware: bool,
    at: Locate,
) -> tuple[Process, GameFiles | None]:
    only_keys(table, COORDINATOR_KEYS, lambda key: at("coordinator", key))
    host, net = _network(table, hosts, base, at, "coordinator")
    argv = ["coordinator", "--game", game, "--robots", ",".join(names), *game_args]
    if hardware:
        argv.append("--hardware")
    for key in ("deadline", "join_timeout", "hardware_timeout", "absent_limit"):
        if key in table:
            exact_number(table[key], at("coordinator", key), above=0, high=1e9)
            argv += ["--" + key.replace("_", "-"), str(table[key])]
    files = {
        k: exact_path(table[k], at("coordinator", k)) for k in ("trace", "journal") if k in table
    }
    kept = GameFiles(files.get("trace"), files.get("journal")) if files else None
    if kept is not None:  # launch fills in game N's names, and keeps its result (stdout)
        if kept.trace:
            argv += ["--trace", TRACE_OF_GAME]
        argv += ["--journal", JOURNAL_OF_GAME, "--json"]
    elif exact_bool(table.get("json", False), at("coordinator", "json")):
        argv.append("--json")
    process = Process("coordinator", "coordinator", host, (*argv, "--quiet", *net.argv()), net)
    return process, kept


def _gateway(
    table: dict[str, Any], hosts: dict[str, Any], base: Path, game: str, at: Locate
) -> list[Process]:
    """The gateway (and, for an emulated radio, the emulator) on the [gateway]'s host."""
    only_keys(table, GATEWAY_KEYS, lambda key: at("gateway", key))
    host, net = _network(table, hosts, base, at, "gateway")
    port, robots, baud = table.get("port"), table.get("robots"), table.get("baud")
    if not isinstance(port, str) or not port:
        raise ConfigError(
            f'{at("gateway", "port")}: [gateway] needs port = "/dev/ttyUSB0" (the base '
            'station\'s serial port) or port = "emulated"'
        )
    if not isinstance(robots, str) or not robots:
        raise ConfigError(
            f'{at("gateway", "robots")}: [gateway] needs robots = "FILE" (the robot file of '
            "docs/robots.md)"
        )
    if baud is not None and (type(baud) is not int or baud <= 0):
        raise ConfigError(
            f"{at('gateway', 'baud')}: [gateway] baud must be a positive integer, e.g. baud = 9600"
        )
    robots_file = str(base / exact_path(robots, at("gateway", "robots")))
    speed = ("--baud", str(baud)) if baud is not None else ()
    out = []
    if port == EMULATED:
        emulator = ("emulate-radio", "--robots", robots_file, "--tcp", "0", *speed)
        out.append(Process("emulator", "emulate-radio", host, emulator))
        port = EMULATOR_URL
    argv = ("gateway", "--port", port, "--robots", robots_file, "--game", game, *speed)
    return [*out, Process("gateway", "gateway", host, (*argv, *net.argv()), net)]


def _agent(
    table: dict[str, Any], i: int, hosts: dict[str, Any], base: Path, game: str, at: Locate
) -> Process:
    name = str(table.get("name"))
    only_keys(table, ROBOT_KEYS, lambda key: at("robots", i, key))
    host, net = _network(table, hosts, base, at, "robots", i)
    argv = ["agent", "--robot", name, "--game", game]
    for key, choices in (("escapee", ESCAPEE_STRATEGIES), ("chain", CHAIN_STRATEGIES)):
        if key in table:
            problem = strategy_name_problem(key, table[key], choices)
            if problem:
                raise ConfigError(f"{at('robots', i, key)}: robot {name}: {problem}")
            argv += ["--" + key, table[key]]
    argv.append(STAY)  # seated game after game: the host is started once
    return Process("agent", name, host, (*argv, *net.argv()), net)
