"""A lab's day on one deployment: game after game, each with its own files, the robot host
started once, the router kept between games (deploy/launch_cli.py, agent --stay)."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest
from process_cases import run_cli, trace_steps, wait_for

from chaincatch.deploy.deployment import GameFiles, numbered
from chaincatch.deploy.processes import chaincatch_argv, free_port, stop

NAMES = ["r1", "r2", "r3", "r4"]
GAME = {"seed": 7, "width": 16, "height": 16, "max_steps": 40}


def test_game_n_keeps_its_files_under_its_number(tmp_path: Path) -> None:
    files = GameFiles(str(tmp_path / "lab.jsonl"))
    assert numbered("runs/lab.jsonl", 3) == "runs/lab.3.jsonl"
    assert numbered("lab", 2) == "lab.2"
    assert files.next_game() == 1
    Path(files.journal_of(1)).write_text("x")
    assert files.next_game() == 1  # a journal without a result: it crashed, it goes on
    Path(files.result_of(1)).write_text(json.dumps({"finished": True, "steps": 3}))
    assert files.next_game() == 2  # finished: never taken for a crash
    Path(files.trace_of(2) or "").write_text("x")
    Path(files.journal_of(2)).write_text("x")
    Path(files.result_of(2)).write_text(json.dumps({"stopped": True, "cycles": 4}))
    assert files.next_game() == 2  # stopped (Ctrl-C, absent limit): it goes on
    Path(files.result_of(2)).write_text(json.dumps({"finished": False, "steps": 40}))
    assert files.next_game() == 3  # played to its cap: over
    assert files.result_of(3) == str(tmp_path / "lab.3.result.json")
    assert GameFiles(None, "j/lab.journal").journal_of(2) == "j/lab.2.journal"


def deployment(tmp: Path) -> Path:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    lines = [
        "[game]",
        f'id = "day-{uuid.uuid4().hex[:8]}"',
        *(f"{key} = {value}" for key, value in GAME.items()),
        "[router]",
        'host = "base"',
        f'listen = ["{endpoint}"]',
        "[coordinator]",
        'host = "base"',
        f'connect = ["{endpoint}"]',
        "join_timeout = 60",
        f'trace = "{tmp / "day.jsonl"}"',
        "[hosts.robots]",
        f'connect = ["{endpoint}"]',
    ]
    for name in NAMES:
        lines += ["[[robots]]", f'name = "{name}"', 'host = "robots"']
    path = tmp / "day.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def game_id(plan: Path) -> str:
    return str(re.findall(r'id = "([^"]+)"', plan.read_text())[0])


def launch(plan: Path, host: str) -> subprocess.CompletedProcess[str]:
    return run_cli("launch", str(plan), "--host", host, timeout=120)


def first_cycle_written(trace: Path, timeout: float) -> float:
    """When the trace's first step line was there (polled)."""
    wait_for(lambda: trace_steps(trace) > 0, f"a cycle in {trace}", timeout, every=0.05)
    return time.monotonic()


@pytest.mark.integration
def test_two_games_in_a_row_with_the_robot_host_started_once(tmp_path: Path) -> None:
    plan = deployment(tmp_path)
    robots_log = tmp_path / "robots.log"
    began = time.monotonic()
    with robots_log.open("w") as log:
        robots = subprocess.Popen(
            chaincatch_argv("launch", str(plan), "--host", "robots"),
            stdout=subprocess.DEVNULL,
            stderr=log,
            text=True,
        )
    try:
        first = launch(plan, "base")
        assert first.returncode == 0, first.stderr[-3000:]
        assert "the router stays up for the next game" in first.stderr
        second_at = time.monotonic()
        second = subprocess.Popen(
            chaincatch_argv("launch", str(plan), "--host", "base"),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        cycle_at = first_cycle_written(tmp_path / "day.2.jsonl", 90)
        _, err = second.communicate(timeout=120)
        assert second.returncode == 0, err[-3000:]
        print(
            f"launch to the second game's first cycle: {cycle_at - began:.1f} s "
            f"({cycle_at - second_at:.1f} s after the second launch)"
        )
    finally:
        robots.send_signal(signal.SIGINT)
        assert stop(robots, 30) == 0
        subprocess.run(chaincatch_argv("launch", str(plan), "--stop"), timeout=60, check=True)
    assert "is up (pid" in err  # the second game used the router the first one left
    assert "#2" in err and "game over" not in err.lower().split("#2")[0]
    one, two = (tmp_path / f"day.{n}.jsonl" for n in (1, 2))
    assert one.read_bytes() == two.read_bytes()  # same deployment, same seed: same game
    for n in (1, 2):
        result = json.loads((tmp_path / f"day.{n}.result.json").read_text())
        assert result["steps"] > 0 and "stopped" not in result
        assert (tmp_path / f"day.{n}.jsonl.journal").is_file()
    said = robots_log.read_text().splitlines()  # one line per game: seated, over
    seated = [line for line in said if line.endswith(" seated in game " + game_id(plan))]
    over = [line for line in said if line.startswith(f"robots: game {game_id(plan)} over")]
    assert len(seated) == 2 and len(over) == 2, said
    assert all(all(f"{name} (id " in line for name in NAMES) for line in seated), seated
    assert all(line.endswith("; waiting for the next game") for line in over), over
    assert not [line for line in said if line.startswith("chaincatch agent")], said
    assert not list(tmp_path.glob("day.router.pid"))


# --- the messages that misled -------------------------------------------------------------


def test_the_monitor_credential_dials_the_router_as_other_hosts_do() -> None:
    """monitor.json5 is for whoever watches, from any host: the base station's loopback
    address alone worked on the base station only."""
    from chaincatch.deploy.deployment import load_deployment
    from chaincatch.deploy.secure import secure_files

    lab = Path(__file__).resolve().parent.parent / "deploy" / "lab.toml"
    files = {f.name: f.content.decode() for f in secure_files(load_deployment(lab))}
    monitor = json.loads(files["monitor.json5"].split("\n", 1)[1])
    assert monitor["connect"]["endpoints"] == ["tls/192.168.1.10:7447", "tls/127.0.0.1:7447"]
    coordinator = json.loads(files["coordinator.json5"].split("\n", 1)[1])
    assert coordinator["connect"]["endpoints"] == ["tls/127.0.0.1:7447"]  # as it dials


def test_a_gateway_that_leaves_after_game_over_is_no_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """At a normal end the gateway leaves: 'its robots stand still' was said then too."""
    from types import SimpleNamespace

    from chaincatch.coordinator.node import on_gateway
    from chaincatch.protocol.transport import Presence

    node = SimpleNamespace(gateway_up=True, over=True, box=SimpleNamespace(cycle=396))
    gone = Presence("chaincatch/g/gateway/alive", alive=False)
    with caplog.at_level("WARNING"):
        on_gateway(node, gone)  # type: ignore[arg-type]
    assert not caplog.records and node.gateway_up is False
    node.gateway_up, node.over = True, False
    with caplog.at_level("WARNING"):
        on_gateway(node, gone)  # type: ignore[arg-type]
    assert "the gateway left at cycle 396: its robots stand still" in caplog.text


def test_emulate_radio_says_how_far_a_fire_bird_went_not_a_cell_it_cannot_know() -> None:
    from chaincatch.gateway.config import RobotConfig
    from chaincatch.gateway.emulator import RadioNetwork, VirtualFirebird
    from chaincatch.gateway.emulator_cli import where_lines

    network = RadioNetwork.__new__(RadioNetwork)  # only its robots are read
    bird = VirtualFirebird(RobotConfig("robot-0", "firebird", address16=1, heading=2))
    bird.x, bird.y = -15.2, 2.4
    network.robots = {"robot-0": bird}
    (line,) = where_lines(network)
    assert line == (
        "robot robot-0: a Fire Bird (stock firmware, no position of its own) moved (-15, +2) "
        "cells from where it was put, facing 90°"
    )


def test_a_coordinator_says_which_robots_it_waits_for(
    caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every process says what it waits for: the coordinator, who is not seated yet."""
    import queue

    from chaincatch.coordinator import node
    from chaincatch.coordinator.engine import start_game
    from chaincatch.errors import GameError
    from chaincatch.protocol.params import make_params
    from chaincatch.protocol.transport import MemoryBus

    monkeypatch.setattr(node, "SAY_EVERY", 0.1)
    start = start_game(make_params(agents=2, seed=1, width=12, height=12))
    settings = node.CoordinatorSettings("waits", join_timeout=0.5)
    with caplog.at_level("WARNING"), pytest.raises(GameError, match="did not join"):
        node.run_coordinator(MemoryBus().transport(), queue.SimpleQueue(), start, settings)
    assert re.search(r"waiting for 2 robot\(s\) \(robot-0, robot-1\): 0 of 0.5 s", caplog.text)


def test_a_robot_host_says_one_line_per_game_for_all_its_robots() -> None:
    from chaincatch.deploy.robot_host import HostLines

    fold = HostLines("pi-a", ("fb1", "fb2"))
    said = [
        "chaincatch agent fb2: seated in game lab as id 1 (escapee at 8, 2)",
        "chaincatch agent fb1: waiting for the coordinator of game lab: 15 s until Ctrl-C",
        "chaincatch agent fb2: waiting for the coordinator of game lab: 15 s until Ctrl-C",
        "chaincatch agent fb1: seated in game lab as id 0 (catcher at 5, 13)",
        "chaincatch.agent: robot 0 misses its move of cycle 3: boom",
        "chaincatch agent fb1: game lab over at cycle 19: finished, 1 catch(es); fb1 made 1 "
        "catch(es)",
        "chaincatch agent fb1: waiting for the next game of lab (until Ctrl-C)",
        "chaincatch agent fb2: game lab over at cycle 19: finished, 1 catch(es); fb2 caught "
        "at cycle 7 by fb1",
        "chaincatch agent fb2: waiting for the next game of lab (until Ctrl-C)",
        "chaincatch agent fb1: seated in game lab as id 0 (catcher at 5, 13)",
    ]
    out = [line for one in said for line in fold.feed(one)]
    assert out == [
        "pi-a: waiting for the coordinator of game lab: 15 s until Ctrl-C",
        "pi-a: fb1 (id 0, catcher at 5, 13), fb2 (id 1, escapee at 8, 2) seated in game lab",
        "chaincatch.agent: robot 0 misses its move of cycle 3: boom",
        "pi-a: game lab over at cycle 19: finished, 1 catch(es); fb1 made 1 catch(es), fb2 "
        "caught at cycle 7 by fb1; waiting for the next game",
    ]
    assert fold.seated == {"fb1": "fb1 (id 0, catcher at 5, 13)"}  # the next game's


def test_agents_that_stay_play_game_after_game_even_past_a_coordinator_lost(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """`--stay` over the in-memory twin of Zenoh: a game played to its end, a game whose
    coordinator crashes and never comes back (past the grace: the agents wait on), a third
    game; each played game is `simulate`'s, the agents still there until stopped."""
    import queue
    import threading

    from test_agent_grace import GAME, CoordinatorThread

    from chaincatch.agent.node import AgentSettings, run_agent
    from chaincatch.coordinator.engine import simulate, start_game
    from chaincatch.coordinator.rules import Cycle
    from chaincatch.protocol.params import make_params
    from chaincatch.protocol.transport import Inbox, MemoryBus, Stop

    params = make_params(agents=3, width=16, height=16, max_steps=40, seed=5)
    names = start_game(params).names
    bus = MemoryBus()
    inboxes: list[Inbox] = [queue.SimpleQueue() for _ in names]
    codes: dict[str, int] = {}

    def agent(name: str, inbox: Inbox) -> None:
        settings = AgentSettings(GAME, name, coordinator_grace=0.3, stay=True)
        with bus.transport() as transport:
            codes[name] = run_agent(transport, inbox, settings)

    threads = [threading.Thread(target=agent, args=pair, daemon=True)
               for pair in zip(names, inboxes, strict=True)]  # fmt: skip
    for thread in threads:
        thread.start()
    try:
        first = CoordinatorThread(bus, params)
        first.thread.join(30)

        def crash_at_cycle_2(cycle: Cycle) -> None:
            if cycle.state.step == 2:
                lost.crash()

        lost = CoordinatorThread(bus, params, crash_at_cycle_2)
        lost.thread.join(30)
        said: list[str] = []  # each read of capsys gives what came since the last one

        def every_agent_waits_for_the_next_game() -> bool:  # past the grace: they wait on
            said.append(capsys.readouterr().err)
            return "".join(said).count("waiting for the next game") >= 2 * len(names)

        wait_for(
            every_agent_waits_for_the_next_game,
            lambda: f"every agent to wait for the next game; they said: {''.join(said)}",
            10,
            every=0.05,
        )
        third = CoordinatorThread(bus, params)
        third.thread.join(30)
    finally:
        for inbox in inboxes:
            inbox.put(Stop("test over"))
        for thread in threads:
            thread.join(10)
    for played in (first, third):
        assert played.outcome is not None and played.outcome.result == simulate(params)
    assert lost.outcome is None and codes == {name: 0 for name in names}


@pytest.mark.process
def test_zenohs_errors_reach_the_user_without_a_rust_source_path(tmp_path: Path) -> None:
    closed = f"tcp/127.0.0.1:{free_port()}"  # nobody listens there
    done = run_cli(
        "agent", "--robot", "r1", "--connect", closed, "--join-timeout", "0.5", timeout=60
    )
    assert done.returncode != 0 and "cannot open a Zenoh session" in done.stderr
    assert ".rs:" not in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_deploy_md_names_every_key_of_the_deployment_file_and_json_is_no_file() -> None:
    from chaincatch.deploy.deployment import (
        COORDINATOR_KEYS,
        GATEWAY_KEYS,
        PROCESS_KEYS,
        ROBOT_KEYS,
    )

    doc = (Path(__file__).resolve().parent.parent / "docs" / "deploy.md").read_text()
    rows = {
        line.split("|")[1].strip(): line for line in doc.splitlines() if line.startswith("| `[")
    }
    tables = {
        "`[coordinator]`": COORDINATOR_KEYS,
        "`[gateway]` (optional)": GATEWAY_KEYS,
        "`[[robots]]`": ROBOT_KEYS,
    }
    for table, keys in tables.items():  # the endpoints are one sentence for every table
        wanted = sorted(keys - PROCESS_KEYS | {"host"})
        missing = [key for key in wanted if f"`{key}`" not in rows[table]]
        assert not missing, f"deploy.md's {table} row lacks {missing}"
    assert "`json` (`true` or `false`, not a file" in rows["`[coordinator]`"]


def test_a_stale_router_pid_file_is_no_router(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import os

    from chaincatch.deploy.launch_cli import RouterService, started_at

    router = RouterService.of(str(tmp_path / "lab.toml"))
    assert router.pid_file == tmp_path / "lab.router.pid" and router.running() is None
    me = os.getpid()
    router.pid_file.write_text(f"{me} {started_at(me)}\n")  # a live process, but no router
    assert router.running() is None
    router.pid_file.write_text(f"{me} 1\n")  # its pid, another start: used again
    assert router.running() is None
    assert router.stop() == 0 and not router.pid_file.exists()
    assert "no router of" in capsys.readouterr().err


def test_one_game_at_a_time_on_the_coordinators_host(tmp_path: Path) -> None:
    from chaincatch.deploy.launch_cli import one_game_at_a_time
    from chaincatch.errors import ConfigError

    file = str(tmp_path / "lab.toml")
    with (
        one_game_at_a_time(file, "lab"),
        pytest.raises(ConfigError, match="being played by another launch"),
        one_game_at_a_time(file, "lab"),
    ):
        pass
    with one_game_at_a_time(file, "lab"):  # the game over: the next one may start
        pass


def test_a_game_stopped_early_says_its_cycle_not_max_steps_and_that_launch_goes_on() -> None:
    """A stopped game's result gives Tc = max_steps (docs/rules.md §4); its line gives where it stopped."""
    from chaincatch.deploy.launch_cli import game_over_line

    stopped = {"finished": False, "stopped": True, "steps": 3000, "cycles": 91, "catches": [{}]}
    finished = {"finished": True, "steps": 64, "catches": [{}] * 5}
    path = Path("lab-trace.2.result.json")
    assert game_over_line("lab #2", stopped, path) == (
        "game lab #2 stopped at cycle 91, 1 catch(es); result in lab-trace.2.result.json; the "
        "same launch goes on with it"
    )
    assert game_over_line("lab #2", finished, path) == (
        "game lab #2 over: finished in 64 cycles, 5 catch(es); result in lab-trace.2.result.json"
    )
