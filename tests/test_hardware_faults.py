"""A hardware game survives its coordinator and its gateway dying mid-game (real processes).

Every part is its own process on 127.0.0.1, all clients of a `chaincatch router`: an
emulated radio (`emulate-radio`, grid robots that take 0.3 s a move), `chaincatch gateway`,
`chaincatch coordinator --hardware --journal` and four `chaincatch agent`s. A test
subscribes to the gateway's moves-done reports beside them.

- The coordinator is SIGKILLed while it waits for the gateway's report of a cycle (the
  robots are moving), and started again with the same command line: it resumes from its
  journal, plays that cycle again (the gateway answers the repeated goal with the report it
  already has: no robot moves twice), and the game is `simulate`'s, byte for byte.
- The gateway is SIGKILLed mid-game and started again 5 s later (longer than
  `--hardware-timeout`: the game waits for a gateway that is gone, so robots and game never
  part): it asks the coordinator for the game as it is now and starts its robots on their
  cells with their roles now, never their start; every cycle is reported with the game's
  cells, and the game is `simulate`'s.
"""

from __future__ import annotations

import json
import queue
import re
import signal
import subprocess
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from process_cases import expected_game, wait_for

from chaincatch.coordinator.journal import read_journal
from chaincatch.deploy.hardware_play import read_url, robots_toml
from chaincatch.deploy.processes import Process, chaincatch_argv, free_port, spawn
from chaincatch.protocol.keys import gateway_done
from chaincatch.protocol.messages import MovesReport, decode
from chaincatch.protocol.transport import Inbox, Received, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

NAMES = [f"robot-{i}" for i in range(4)]
# chain 'random': catches change the roles, and the game lasts to its cap
GAME = ["--agents", "4", "--seed", "9", "--width", "20", "--height", "20",
        "--max-steps", "60", "--chain", "random"]  # fmt: skip
MOVE_S = "0.3"  # a grid robot's move: the coordinator spends most of a cycle waiting for it
KILL_AFTER = 12  # cycles reported
HARDWARE_TIMEOUT_S = 3  # a report later than this is missed, but a gone gateway is waited for
GATEWAY_GONE_S = 5.0


class Lab:
    """Router, radio, gateway, coordinator and agents of game `game`, each a process."""

    def __init__(self, tmp: Path, game: str) -> None:
        self.tmp, self.game = tmp, game
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.trace, self.journal = tmp / "game.jsonl", tmp / "game.journal"
        self.procs: list[Process] = []
        self.robots = tmp / "robots.toml"
        self.robots.write_text(robots_toml(NAMES), encoding="utf-8")
        self.url = ""

    def log(self, name: str) -> Path:
        return self.tmp / f"{name}.log"

    def start(self, name: str, *args: str, stdout: int | None = subprocess.DEVNULL) -> Process:
        with self.log(name).open("ab") as err:
            proc = subprocess.Popen(
                chaincatch_argv(*args), stdin=subprocess.DEVNULL, stdout=stdout, stderr=err
            )
        self.procs.append(proc)
        return proc

    def router(self) -> None:
        self.start("router", "router", "--listen", self.endpoint)
        wait_for(lambda: "listening" in self.log("router").read_text(), "the router's line", 30)

    def radio(self) -> Process:
        radio = spawn(
            chaincatch_argv(
                "emulate-radio", "--robots", str(self.robots), "--tcp", "0", "--grid-move", MOVE_S
            ),
            self.log("radio"),
            stdout=subprocess.PIPE,
        )
        self.procs.append(radio)
        self.url = read_url(radio, 60)
        return radio

    def gateway(self) -> Process:
        return self.start(
            "gateway", "gateway", "--port", self.url, "--robots", str(self.robots),
            "--game", self.game, "--connect", self.endpoint, "--verbose",
        )  # fmt: skip

    def coordinator(self) -> Process:
        return self.start(
            "coordinator", "coordinator", *GAME, "--game", self.game, "--connect",
            self.endpoint, "--hardware", "--hardware-timeout", str(HARDWARE_TIMEOUT_S),
            "--trace", str(self.trace), "--journal", str(self.journal), "--json",
            stdout=subprocess.PIPE,
        )  # fmt: skip

    def agents(self) -> list[Process]:
        return [
            self.start(name, "agent", "--robot", name, "--game", self.game,
                       "--connect", self.endpoint)
            for name in NAMES
        ]  # fmt: skip

    def begin(self) -> tuple[ZenohTransport, Inbox, Process, Process, Process, list[MovesReport]]:
        """Every part started, and the game played until cycle KILL_AFTER is reported and
        the next cycle's robots move: the reports' session and inbox, radio, coordinator,
        gateway, and the reports so far."""
        self.router()
        transport, inbox = reports(self.endpoint, self.game)
        radio, coordinator, gateway = self.radio(), self.coordinator(), self.gateway()
        self.agents()
        seen = drained(inbox, self.game, until=KILL_AFTER, wait=60)
        time.sleep(0.1)  # the next cycle's moves came in ms: its goal is out, robots move
        return transport, inbox, radio, coordinator, gateway, seen

    def kill(self, proc: Process) -> None:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        self.procs.remove(proc)
        if proc.stdout is not None:
            proc.stdout.close()

    def close(self) -> None:
        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()


def reports(endpoint: str, game: str) -> tuple[ZenohTransport, Inbox]:
    transport = ZenohTransport.open(
        build_config(ZenohOptions(mode="client", connect=(endpoint,))), retry_for=10
    )
    inbox: Inbox = queue.SimpleQueue()
    transport.subscribe(gateway_done(game), inbox)
    return transport, inbox


def drained(
    inbox: Inbox, game: str, until: int | None = None, wait: float = 0.5
) -> list[MovesReport]:
    """The reports that came, until none for `wait` s (or, with `until`, one of that cycle)."""
    out: list[MovesReport] = []
    while (event := next_event(inbox, wait)) is not None:
        if isinstance(event, Received):
            out.append(decode(MovesReport, event.payload, game))
            if out[-1].cycle == until:
                break
    return out


def simulated(tmp: Path) -> tuple[dict[str, Any], str]:
    game = expected_game(tmp, *GAME)
    return json.loads(game.result), game.trace.read_text()


def trace_lines(trace: Path) -> dict[int, dict[str, Any]]:
    """Step -> {positions, roles}; step 0 from the header."""
    lines = [json.loads(line) for line in trace.read_text().splitlines()]
    agents = lines[0]["agents"]
    steps = {0: {"positions": [[a["x"], a["y"]] for a in agents],
                 "roles": [a["role"] for a in agents]}}  # fmt: skip
    steps.update({s["step"]: s for s in lines if s["type"] == "step"})
    return steps


def final_positions(trace: Path) -> list[list[int]]:
    """Every robot's cell (by id) after the trace's last cycle."""
    steps = trace_lines(trace)
    return list(steps[max(steps)]["positions"])


def check_reports(
    seen: list[MovesReport], steps: dict[int, dict[str, Any]], resumed_at: int | None = None
) -> Counter[int]:
    """Every report's done cells are the game's; each cycle reported (how many times). The
    start of robots resumed at cycle `resumed_at` reports where they stand: the game's
    cell, or the next cycle's for a robot that finished the move its old gateway sent."""
    for report in seen:
        assert report.failed == (), report
        for name, x, y in report.done:
            now = steps[report.cycle]["positions"][NAMES.index(name)]
            if report.cycle == resumed_at:
                assert [x, y] in (now, steps[report.cycle + 1]["positions"][NAMES.index(name)])
            else:
                assert [x, y] == now, report
    counts = Counter(r.cycle for r in seen)
    assert set(counts) == set(steps), sorted(set(steps) - set(counts))
    return counts


def robot_lines(radio_log: str) -> dict[str, tuple[list[int], str]]:
    """What the emulator said at its end: each robot's cell and role."""
    found = re.findall(r"robot (\S+): at \((\d+), (\d+)\), role (\w+)", radio_log)
    return {name: ([int(x), int(y)], role) for name, x, y, role in found}


def robots_stand(radio_log: str) -> dict[str, list[int]]:
    """What the emulator said at its end: the cell each robot really stands on."""
    found = re.findall(r"robot (\S+): at .*stands at \((\d+), (\d+)\)", radio_log)
    return {name: [int(x), int(y)] for name, x, y in found}


def finish(
    lab: Lab, coordinator: Process, radio: Process, transport: ZenohTransport, inbox: Inbox
) -> list[MovesReport]:
    """Wait for the game's end: every process exits 0, the game is `simulate`'s; the last
    reports."""
    expected_result, expected_trace = simulated(lab.tmp)
    out, _ = coordinator.communicate(timeout=180)
    assert coordinator.returncode == 0, lab.log("coordinator").read_text()[-3000:]
    for proc in lab.procs:
        if proc is radio or proc.args[3] == "router":  # type: ignore[index]
            continue
        assert proc.wait(60) == 0, proc.args
    radio.send_signal(signal.SIGINT)
    assert radio.wait(10) == 0
    seen = drained(inbox, lab.game)
    transport.close()
    assert json.loads(out) == expected_result
    assert lab.trace.read_text() == expected_trace
    return seen


def test_a_coordinator_killed_while_it_waits_for_the_robots_resumes_and_no_robot_moves_twice(
    tmp_path: Path,
) -> None:
    lab = Lab(tmp_path, "hw-resume")
    try:
        transport, inbox, radio, first, _, seen = lab.begin()
        lab.kill(first)
        killed_at = read_journal(lab.journal.read_bytes()).last_step
        seen += drained(inbox, lab.game, wait=1.0)  # the robots finished that cycle
        restarted = time.monotonic()
        second = lab.coordinator()
        seen += drained(inbox, lab.game, until=killed_at + 1, wait=60)
        print(f"\nkilled after cycle {killed_at} while its robots moved; that cycle played "
              f"again {time.monotonic() - restarted:.2f} s after the restart")  # fmt: skip
        seen += finish(lab, second, radio, transport, inbox)
    finally:
        lab.close()
    assert "resumed from its journal at cycle" in lab.log("coordinator").read_text()
    counts = check_reports(seen, trace_lines(lab.trace))
    # the cycle under way when the coordinator died was reported to it, then again to the
    # coordinator that resumed it: the robots had moved, and were not moved again
    assert counts[killed_at + 1] >= 2, counts
    final = final_positions(lab.trace)
    robots = robot_lines(lab.log("radio").read_text())
    assert {n: cell for n, (cell, _) in robots.items()} == {
        n: final[i] for i, n in enumerate(NAMES)
    }


def test_a_gateway_restarted_mid_game_starts_its_robots_where_the_game_is_now(
    tmp_path: Path,
) -> None:
    lab = Lab(tmp_path, "hw-gateway")
    try:
        transport, inbox, radio, coordinator, gateway, seen = lab.begin()
        lab.kill(gateway)
        time.sleep(GATEWAY_GONE_S)  # longer than --hardware-timeout: the game waits for it
        lab.gateway()
        seen += finish(lab, coordinator, radio, transport, inbox)
    finally:
        lab.close()
    steps = trace_lines(lab.trace)
    # the second gateway started the robots at the cycle the coordinator was at
    starts = re.findall(r"sending the start to 4 robot\(s\) at cycle (\d+)",
                        lab.log("gateway").read_text())  # fmt: skip
    assert len(starts) == 2 and starts[0] == "0", starts
    again = int(starts[1])
    check_reports(seen, steps, resumed_at=again)
    assert again >= KILL_AFTER
    assert steps[again]["roles"] != steps[0]["roles"], "no role had changed: a weak test"
    robots = robot_lines(lab.log("radio").read_text())
    final = steps[max(steps)]["positions"]
    assert {n: (cell, role) for n, (cell, role) in robots.items()} == {
        n: (final[i], steps[again]["roles"][i]) for i, n in enumerate(NAMES)
    }
    # killed while its robots moved: each robot that finished that move was resumed where
    # it stood, not put back a cell by its start, so none ends a cell off the game
    assert robots_stand(lab.log("radio").read_text()) == {n: final[i] for i, n in enumerate(NAMES)}
    log = lab.log("coordinator").read_text()
    assert "the gateway left at cycle" in log and "the game waits for it" in log
    assert "without a report" in log and " 0 without a report" in log
