"""A secured game against a real router running the config of `chaincatch secure`.

Every attack on a secured game is made from a process of its own, with a real credential (robot
fb2's, the monitor's) or none, while a witness process with the credential the attack is
aimed at (the coordinator's, robot fb1's) counts what reaches it. Each is refused at the
router: the witness sees nothing of it, while what the same credential may do gets through.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from process_cases import (
    expected_game,
    run_cli,
    same_game_as_simulate,
    step_lines,
    wait_for,
    wait_for_port,
)

from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol import keys
from chaincatch.protocol.messages import GameOverMsg, MoveMsg, SeatDeclined, encode

pytestmark = pytest.mark.integration

PROBE = str(Path(__file__).with_name("zenoh_probe.py"))
GAME = "sec"
ROBOTS = ("fb1", "fb2", "fb3")
GAME_ARGS = ["--seed", "3", "--width", "20", "--height", "20", "--max-steps", "60"]


def deployment_text(port: int) -> str:
    robots = "".join(f'[[robots]]\nname = "{name}"\nhost = "base"\n' for name in ROBOTS)
    return f"""
[game]
id = "{GAME}"
[router]
host = "base"
listen = ["tcp/127.0.0.1:{port}"]
[coordinator]
host = "base"
[hosts.base]
connect = ["tcp/127.0.0.1:{port}"]
{robots}"""


@dataclass(frozen=True)
class Lab:
    creds: Path
    port: int
    router_log: Path

    def config(self, part: str) -> str:
        return str(self.creds / f"{part}.json5")


@pytest.fixture(scope="module")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Lab]:
    base = tmp_path_factory.mktemp("lab")
    port = free_port()
    (base / "lab.toml").write_text(deployment_text(port))
    creds = base / "creds"
    subprocess.run(
        chaincatch_argv("secure", str(base / "lab.toml"), "--out", str(creds)), check=True
    )
    router_log = base / "router.log"
    with router_log.open("wb") as log:
        router = subprocess.Popen(
            chaincatch_argv("router", "--config", str(creds / "router.json5")),
            stdin=subprocess.DEVNULL,
            stderr=log,
        )
    try:
        wait_for_port(port, router)
        yield Lab(creds, port, router_log)
    finally:
        router.terminate()
        router.wait(timeout=30)


def test_the_secured_router_listens_on_tls_only_without_the_warning(lab: Lab) -> None:
    wait_for(lambda: "listening" in lab.router_log.read_text(), "the router's line", 30, every=0.1)
    assert lab.router_log.read_text().splitlines() == [
        f"chaincatch router: listening on tls/127.0.0.1:{lab.port}"
    ]


class Probe:
    """A zenoh_probe.py process: started, ready once its declaration is made."""

    def __init__(self, config: str, action: str, key: str, seconds: float, payload: bytes = b"x"):
        argv = [sys.executable, PROBE, config, action, key, str(seconds), payload.hex()]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout is not None
        self.first: dict[str, Any] = json.loads(self.proc.stdout.readline() or "{}")

    def result(self) -> dict[str, Any]:
        out, _ = self.proc.communicate(timeout=120)
        lines: list[dict[str, Any]] = [json.loads(ln) for ln in out.splitlines() if ln.strip()]
        return lines[-1] if lines else dict(self.first)


def run_probes(witnesses: list[Probe], attackers: list[tuple[str, str, str, bytes]]) -> list[int]:
    """Start the attackers once every witness is ready; the count each witness saw."""
    assert all(w.first == {"ready": True} for w in witnesses)
    started = [Probe(cfg, action, key, 2.0, payload) for cfg, action, key, payload in attackers]
    for probe in started:
        assert probe.result()["opened"] is True
    return [int(w.result()["count"]) for w in witnesses]


def test_no_credential_cannot_connect(lab: Lab, tmp_path: Path) -> None:
    ca = (lab.creds / "ca.pem").resolve()
    tls_only = {
        "mode": "client",
        "connect": {"endpoints": [f"tls/127.0.0.1:{lab.port}"]},
        "transport": {"link": {"tls": {"root_ca_certificate": str(ca)}}},
    }
    plain = {"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{lab.port}"]}}
    for name, config in (("tls-only", tls_only), ("plain", plain)):
        path = tmp_path / f"{name}.json5"
        path.write_text(json.dumps({**config, "scouting": {"multicast": {"enabled": False}}}))
        assert Probe(str(path), "sub", keys.state(GAME), 0.1).result()["opened"] is False, name


def test_robot_b_cannot_move_join_end_or_be_robot_a(lab: Lab) -> None:
    fb2 = lab.config("robot-fb2")
    over = encode(GameOverMsg(GAME, 1, {"finished": True}, False))
    forged = encode(MoveMsg(GAME, 1, 0, "sniffed", 3, 3))
    witnesses = [
        Probe(lab.config("coordinator"), "sub", keys.move(GAME, "fb1"), 8),
        Probe(lab.config("coordinator"), "serve", keys.join(GAME, "fb1"), 8),
        Probe(lab.config("coordinator"), "watch", keys.alive(GAME, "fb1"), 8),
        Probe(lab.config("robot-fb1"), "sub", keys.state(GAME), 8),
        Probe(lab.config("robot-fb1"), "sub", keys.events(GAME), 8),
        Probe(lab.config("coordinator"), "sub", keys.declined(GAME, "fb1"), 8),
        # the same credential on its own keys: these get through
        Probe(lab.config("coordinator"), "sub", keys.move(GAME, "fb2"), 8),
        Probe(lab.config("coordinator"), "watch", keys.alive(GAME, "fb2"), 8),
        Probe(lab.config("coordinator"), "sub", keys.declined(GAME, "fb2"), 8),
    ]
    no = encode(SeatDeclined(GAME, "fb1", "not fb1's word"))
    counts = run_probes(
        witnesses,
        [
            (fb2, "put", keys.move(GAME, "fb1"), forged),
            (fb2, "query", keys.join(GAME, "fb1"), b"join"),
            (fb2, "token", keys.alive(GAME, "fb1"), b""),
            (fb2, "put", keys.state(GAME), over),
            (fb2, "put", keys.events(GAME), over),
            (fb2, "put", keys.declined(GAME, "fb1"), no),
            (fb2, "put", keys.move(GAME, "fb2"), forged),
            (fb2, "token", keys.alive(GAME, "fb2"), b""),
            (fb2, "put", keys.declined(GAME, "fb2"), no),
        ],
    )
    assert counts[:6] == [0, 0, 0, 0, 0, 0]
    assert counts[6] > 0 and counts[7] > 0 and counts[8] > 0


def test_a_rogue_join_queryable_is_never_asked(lab: Lab) -> None:
    rogue = Probe(lab.config("robot-fb2"), "serve", keys.joins(GAME), 8, b"rogue seat")
    asker = Probe(lab.config("robot-fb1"), "query", keys.join(GAME, "fb1"), 2)
    assert asker.result() == {"opened": True, "count": 0}
    assert rogue.result()["count"] == 0


def test_the_monitor_watches_and_cannot_publish(lab: Lab) -> None:
    monitor = lab.config("monitor")
    witnesses = [
        Probe(lab.config("robot-fb1"), "sub", keys.state(GAME), 8),
        Probe(lab.config("coordinator"), "sub", keys.moves(GAME), 8),
        Probe(monitor, "sub", keys.monitor(GAME), 8),  # what the monitor may do
    ]
    counts = run_probes(
        witnesses,
        [
            (monitor, "put", keys.state(GAME), b"x"),
            (monitor, "put", keys.move(GAME, "fb1"), b"x"),
            (lab.config("coordinator"), "put", keys.monitor(GAME), b"frame"),
        ],
    )
    assert counts[:2] == [0, 0]
    assert counts[2] > 0


def agent_process(lab: Lab, name: str) -> subprocess.Popen[bytes]:
    """Robot `name`'s agent, a TLS client with its own credential."""
    argv = ["agent", "--robot", name, "--game", GAME, "--config", lab.config(f"robot-{name}")]
    return subprocess.Popen(chaincatch_argv(*argv), stderr=subprocess.DEVNULL)


def coordinator_process(lab: Lab, *argv: str) -> subprocess.Popen[str]:
    """The secured game's coordinator, with its own credential."""
    names = ",".join(ROBOTS)
    command = ["coordinator", "--game", GAME, "--robots", names, *argv, "--quiet"]
    return subprocess.Popen(
        chaincatch_argv(*command, "--config", lab.config("coordinator")),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def simulated(tmp_path: Path) -> dict[str, object]:
    done = run_cli("simulate", "--agents", str(len(ROBOTS)), *GAME_ARGS, "--json", check=True)
    result: dict[str, object] = json.loads(done.stdout)
    return result


def plain_listener(port: int, seen: list[bytes], stop: threading.Event) -> None:
    """A plain TCP client on the router's port, reading whatever comes."""
    with socket.create_connection(("127.0.0.1", port), timeout=0.2) as sock:
        sock.sendall(b"\x00" * 16)
        while not stop.is_set():
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            if not data:
                return
            seen.append(data)


def test_the_secured_game_equals_simulate_while_robot_b_attacks(lab: Lab, tmp_path: Path) -> None:
    expected = simulated(tmp_path)
    fb2 = lab.config("robot-fb2")
    names = {i: name for i, name in enumerate(ROBOTS)}
    over = encode(GameOverMsg(GAME, 1, expected, False))
    attackers = [
        Probe(fb2, "put", keys.move(GAME, names[0]), 60, b"\x93not a move"),
        Probe(fb2, "put", keys.state(GAME), 60, over),
        Probe(fb2, "query", keys.join(GAME, names[0]), 60, b"join"),
        Probe(fb2, "serve", keys.joins(GAME), 60, b"rogue"),
        Probe(fb2, "token", keys.alive(GAME, names[0]), 60),
        Probe(lab.config("monitor"), "sub", keys.moves(GAME), 60),
        Probe(lab.config("monitor"), "sub", keys.monitor(GAME), 60),
    ]
    seen: list[bytes] = []
    stop = threading.Event()
    sniffer = threading.Thread(target=plain_listener, args=(lab.port, seen, stop))
    sniffer.start()
    coordinator = coordinator_process(lab, *GAME_ARGS, "--json")
    agents = [agent_process(lab, name) for name in ROBOTS]
    try:
        out, err = coordinator.communicate(timeout=240)
        codes = [agent.wait(timeout=60) for agent in agents]
    finally:
        stop.set()
        procs: list[subprocess.Popen[Any]] = [coordinator, *agents, *(p.proc for p in attackers)]
        for proc in procs:
            if proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=30)
        sniffer.join(timeout=10)
    assert coordinator.returncode == 0, err
    assert json.loads(out) == expected  # no missed move: no cycle waited its deadline
    assert "rejected messages" not in err  # nothing forged reached the coordinator
    assert codes == [0, 0, 0]
    results = [p.result() for p in attackers]
    assert results[3]["count"] == 0  # the rogue queryable was never asked
    assert results[5]["count"] == 0  # the monitor saw no move (moves carry tokens)
    assert int(results[6]["count"]) > 0
    assert b"chaincatch" not in b"".join(seen) and GAME.encode() not in b"".join(seen)


def test_play_secure_is_the_simulated_game_over_tls_and_the_access_rules(tmp_path: Path) -> None:
    game = ["--agents", "5", "--seed", "8", "--width", "24", "--height", "24", "--max-steps", "80"]
    played = run_cli("play", "--secure", *game, "--json", "--trace", str(tmp_path / "play.jsonl"))
    same_game_as_simulate(played, tmp_path / "play.jsonl", *game)
    assert " on tls/127.0.0.1:" in played.stderr


def test_play_secure_with_robots_and_the_monitor_is_the_simulated_game(tmp_path: Path) -> None:
    """`play --secure --hardware emulated --monitor`: the gateway joins with the gateway's
    credential, the page with the read-only monitor's, every link TLS through the rules."""
    game = ["--agents", "4", "--seed", "5", "--width", "20", "--height", "20", "--max-steps", "40"]
    simulate = expected_game(tmp_path, *game)
    argv = ["play", "--secure", "--hardware", "emulated", "--monitor", *game, "--json"]
    proc = subprocess.Popen(
        chaincatch_argv(*argv, "--trace", str(tmp_path / "play.jsonl")),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []
    try:
        assert proc.stderr is not None
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not (lines and "stays open" in lines[-1]):
            lines.append(proc.stderr.readline())
            assert lines[-1], "".join(lines)[-3000:]
        url = next(ln.split("monitor on ", 1)[1].strip() for ln in lines if "monitor on " in ln)
        with urllib.request.urlopen(url + "api/games", timeout=10) as response:
            games = json.loads(response.read())["games"]
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    log = "".join(lines) + err
    assert proc.returncode == 0, log[-3000:]
    assert out == simulate.result
    assert (tmp_path / "play.jsonl").read_bytes() == simulate.trace.read_bytes()
    steps = json.loads(out)["steps"]
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in log
    assert " on tls/127.0.0.1:" in log
    # the page saw the whole game through the monitor's credential
    assert len(games) == 1 and games[0]["over"] and games[0]["step"] == steps


def wait_steps(path: Path, ok: Any, what: str, timeout: float = 120) -> list[dict[str, Any]]:
    """The trace's step lines once `ok` of them is true (it is never true of none)."""

    def reached() -> list[dict[str, Any]] | None:
        steps = step_lines(path)
        return steps if ok(steps) else None

    return wait_for(reached, f"the game to get to: {what}", timeout, every=0.1)


def test_a_robot_restarting_with_its_own_credential_gets_its_seat_back(
    lab: Lab, tmp_path: Path
) -> None:
    trace = tmp_path / "trace.jsonl"
    long_game = ["--seed", "5", "--width", "40", "--height", "40", "--max-steps", "3000"]
    coordinator = coordinator_process(
        lab, *long_game, "--escapee", "k-circle", "--chain", "random", "--trace", str(trace)
    )
    agents = [agent_process(lab, name) for name in ROBOTS]
    try:
        wait_steps(trace, lambda s: len(s) >= 3, "cycle 3")
        agents[0].kill()  # fb1, id 0
        agents[0].wait(timeout=30)
        gone = wait_steps(trace, lambda s: any(0 in st["missed"] for st in s), "fb1 missed")
        last_missed = max(st["step"] for st in gone if 0 in st["missed"])
        agents.append(agent_process(lab, "fb1"))  # the same credential, a new process

        def back(steps: list[dict[str, Any]]) -> bool:
            missed = max(st["step"] for st in steps if 0 in st["missed"])
            return any(st["step"] > missed for st in steps if 0 not in st["missed"])

        wait_steps(trace, back, "fb1 moving again")
        coordinator.send_signal(signal.SIGINT)
        _, err = coordinator.communicate(timeout=60)
        assert agents[-1].wait(timeout=60) == 0
    finally:
        procs: list[subprocess.Popen[Any]] = [coordinator, *agents]
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert coordinator.returncode == 0
    assert "robot fb1 (id 0) is back" in err
    assert last_missed >= 3


def test_a_secured_deployment_with_a_gateway_plays_simulates_game(tmp_path: Path) -> None:
    """launch with [security]: router, emulated radio, gateway (its own credential),
    coordinator in hardware mode and agents, every Zenoh link TLS through the rules."""
    from test_launch_hardware import GAME as HW_GAME
    from test_launch_hardware import NAMES, deployment, launch_one_game

    plan = deployment(tmp_path, f"tcp/127.0.0.1:{free_port()}")
    plan.write_text(plan.read_text() + '[security]\ndir = "creds"\n')
    subprocess.run(chaincatch_argv("secure", str(plan)), check=True, capture_output=True)
    launched = launch_one_game(plan)
    assert launched.returncode == 0, launched.stderr[-3000:]
    dry_run = run_cli("launch", str(plan), "--host", "here", "--dry-run", check=True)
    assert "--config" in dry_run.stdout
    options = [f"--{key}={value}" for key, value in HW_GAME.items()]
    simulated = run_cli("simulate", "--agents", str(len(NAMES)), *options, "--json", check=True)
    assert json.loads(launched.stdout) == json.loads(simulated.stdout)
    steps = json.loads(launched.stdout)["steps"]
    assert f"hardware: {steps} cycle(s), {steps} reported, 0 without a report" in launched.stderr


def monitor_process(lab: Lab, *argv: str) -> tuple[subprocess.Popen[str], str]:
    """`chaincatch monitor` with the read-only monitor credential; it and its page's URL."""
    proc = subprocess.Popen(
        chaincatch_argv("monitor", "--config", lab.config("monitor"), "--port", "0", *argv),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert "chaincatch monitor: http://" in line, proc.communicate(timeout=30)
    return proc, line.split("chaincatch monitor: ", 1)[1].split()[0]


def test_a_real_monitor_process_watches_the_secured_game(lab: Lab, tmp_path: Path) -> None:
    expected = simulated(tmp_path)
    watchers = [monitor_process(lab, "--game", GAME), monitor_process(lab)]
    coordinator = coordinator_process(lab, *GAME_ARGS, "--json")
    agents = [agent_process(lab, name) for name in ROBOTS]
    try:
        out, _ = coordinator.communicate(timeout=240)
        time.sleep(1.0)
        seen = []
        for _, url in watchers:
            with urllib.request.urlopen(url + "api/games", timeout=10) as response:
                seen.append(json.loads(response.read())["games"])
    finally:
        procs: list[subprocess.Popen[Any]] = [coordinator, *agents, *(w for w, _ in watchers)]
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.communicate(timeout=30)
    assert [w.returncode for w, _ in watchers] == [0, 0]
    assert json.loads(out) == expected
    for games in seen:  # with --game, and with the game its credential names
        assert len(games) == 1 and games[0]["over"] and games[0]["step"] == expected["steps"]


def test_a_monitor_credential_that_names_no_game_needs_game(lab: Lab, tmp_path: Path) -> None:
    text = Path(lab.config("monitor")).read_text()
    config = json.loads(text.split("\n", 1)[1])
    del config["metadata"]  # a credential made by hand, or by an older chaincatch secure
    bare = tmp_path / "monitor.json5"
    bare.write_text(json.dumps(config))
    done = run_cli("monitor", "--config", str(bare), "--port", "0", timeout=60)
    assert done.returncode == 2
    assert "watch its own game only" in done.stderr and "give --game ID" in done.stderr
