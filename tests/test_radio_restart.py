"""A radio that restarts mid-game brings its robots back to the game (real processes).

Every part is its own process on 127.0.0.1, clients of one `chaincatch router`: the emulated
radio (`emulate-radio --tcp PORT`, four grid robots), `chaincatch gateway`, `chaincatch
coordinator --hardware` and four agents. The radio is SIGKILLed while its robots move and
started again on the same port a while later (longer than `--hardware-timeout`: the game
goes on meanwhile, its moves fail). Its robots come back with no start: they say HELLO, the
gateway starts them again where they last said they stood, and, knowing where each robot
stands from its STARTED and DONE, drives it to the game's cell before its next move. Every
robot ends on its game cell; the game is `simulate`'s.
"""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from process_cases import expected_trace, wait_for_event
from test_hardware_faults import NAMES, Lab, drained, reports, robots_stand, trace_lines

from chaincatch.deploy.hardware_play import read_url
from chaincatch.deploy.processes import Process, chaincatch_argv, free_port, spawn
from chaincatch.protocol import keys
from chaincatch.protocol.messages import CycleGoal, decode
from chaincatch.protocol.transport import Event, Inbox, Received
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

GAME = ["--agents", "4", "--seed", "5", "--width", "16", "--height", "16",
        "--max-steps", "36", "--chain", "random"]  # fmt: skip
KILL_AFTER = 8  # cycles reported before the radio dies
RADIO_GONE_S = 2.5  # longer than the hardware timeout: cycles go on without the robots
HARDWARE_TIMEOUT_S = 1.5


class RadioLab(Lab):
    """`test_hardware_faults`' lab, with a radio that can be started again on its port."""

    def __init__(self, tmp: Path, game: str) -> None:
        super().__init__(tmp, game)
        self.port = 0

    def radio(self, name: str = "radio") -> Process:
        argv = ["emulate-radio", "--robots", str(self.robots), "--tcp", str(self.port),
                "--grid-move", "0.05"]  # fmt: skip
        radio = spawn(chaincatch_argv(*argv), self.log(name), stdout=subprocess.PIPE)
        self.procs.append(radio)
        self.port = int(read_url(radio, 60).rsplit(":", 1)[1])
        return radio

    def rest(self) -> tuple[Process, Process]:
        """Gateway, coordinator and agents."""
        gateway = self.start(
            "gateway", "gateway", "--port", f"socket://127.0.0.1:{self.port}", "--robots",
            str(self.robots), "--game", self.game, "--connect", self.endpoint, "--verbose",
        )  # fmt: skip
        coordinator = self.start(
            "coordinator", "coordinator", *GAME, "--game", self.game, "--connect",
            self.endpoint, "--hardware", "--hardware-timeout", str(HARDWARE_TIMEOUT_S),
            "--trace", str(self.trace),
        )  # fmt: skip
        self.agents()
        return gateway, coordinator


def goals(transport: ZenohTransport, game: str) -> Inbox:
    """The coordinator's goals to the gateway, in an inbox as they come."""
    inbox: Inbox = queue.SimpleQueue()
    transport.subscribe(keys.gateway_goal(game), inbox)
    return inbox


def wait_for_goal(goals: Inbox, game: str, cycle: int) -> None:
    """Until the coordinator's goal of `cycle` is out: that cycle's moves are on their way."""

    def of_cycle(event: Event) -> bool:
        return isinstance(event, Received) and decode(CycleGoal, event.payload, game).step >= cycle

    wait_for_event(goals, of_cycle, f"the goal of cycle {cycle}")


def test_a_radio_killed_mid_game_and_started_again_brings_every_robot_to_its_game_cell(
    tmp_path: Path,
) -> None:
    lab = RadioLab(tmp_path, f"radio-restart-{free_port()}")
    try:
        lab.router()
        transport, inbox = reports(lab.endpoint, lab.game)
        moves = goals(transport, lab.game)
        first = lab.radio("radio-1")
        gateway, coordinator = lab.rest()
        seen = drained(inbox, lab.game, until=KILL_AFTER, wait=60)
        wait_for_goal(moves, lab.game, KILL_AFTER + 1)
        lab.kill(first)
        time.sleep(RADIO_GONE_S)
        second = lab.radio("radio-2")
        assert coordinator.wait(120) == 0, lab.log("coordinator").read_text()[-3000:]
        assert gateway.wait(60) == 0, lab.log("gateway").read_text()[-3000:]
        second.send_signal(signal.SIGINT)
        assert second.wait(10) == 0
        seen += drained(inbox, lab.game)
        transport.close()
        expected = expected_trace(tmp_path, *GAME)
    finally:
        lab.close()
    assert lab.trace.read_text() == expected.read_text()
    steps = trace_lines(lab.trace)
    final = steps[max(steps)]["positions"]
    stand = robots_stand(lab.log("radio-2").read_text())
    failed = [name for r in seen for name, _ in r.failed]
    gateway_log = lab.log("gateway").read_text()
    corrections = re.findall(r"robot (\S+) stands on .*: brought back", gateway_log)
    strays = re.findall(r"^strays: .*$", gateway_log, re.M)
    print(f"\nfailed moves while the radio was gone: {len(failed)}; {strays}")
    assert failed, "no move failed: the radio's death was not felt (a weak test)"
    assert corrections, gateway_log[-3000:]
    assert stand == {n: final[i] for i, n in enumerate(NAMES)}, (stand, final)
