"""A router killed mid-game: restarted, the game heals; never restarted, the game stops.

Every part a separate process on 127.0.0.1: `chaincatch router`, a `chaincatch coordinator`
and four `chaincatch agent`s, all clients of the router. The router is SIGKILLed once the
trace has 30 cycles. Started again on the same port after 1 s, after 3 s, or as soon as the
trace shows a cycle every robot missed (about 2 s: --deadline 2), every process reconnects
(zconfig: a retry every 0.2-0.5 s), the agents are seen alive and play on: the cycles in
between are in the trace with every robot missed, and after them no move is missed (an
outage shorter than the deadline may cost no cycle at all). Not started again, the
coordinator stops after --absent-limit with exit code 1 and the reason, instead of running
to its cap with every move missed.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from process_cases import step_lines, trace_steps, wait_for

from chaincatch.deploy.processes import Process, chaincatch_argv, free_port, spawn, stop_all

pytestmark = pytest.mark.integration

GAME = [
    "--agents",
    "4",
    "--seed",
    "5",
    "--width",
    "30",
    "--height",
    "30",
    "--max-steps",
    "160",
    "--chain",
    "random",
]
KILL_AFTER = 30
DEADLINE_S = 2.0
# How long the router is away: seconds, or None for "until the trace shows a cycle every
# robot missed" (once, at load 45-60, no process reconnected that way; that could not be
# made to fail again since).
OUTAGES_S = (1.0, 3.0, None)


def router(endpoint: str, log: Path) -> Process:
    proc = spawn(chaincatch_argv("router", "--listen", endpoint), log)
    wait_for(lambda: "listening" in log.read_text(), "the router's line", 30, while_running=proc)
    return proc


def game(tmp_path: Path, endpoint: str, *extra: str) -> list[Process]:
    """The coordinator, then four agents, all clients of the router at `endpoint`."""
    trace = tmp_path / "game.jsonl"
    coordinator = chaincatch_argv("coordinator", "--game", "heal", *GAME, "--connect", endpoint,
                                  "--trace", str(trace), "--rate", "20", *extra)  # fmt: skip
    procs = [spawn(coordinator, tmp_path / "coordinator.log")]
    for i in range(4):
        argv = chaincatch_argv("agent", "--robot", f"robot-{i}", "--game", "heal", "--connect",
                               endpoint)  # fmt: skip
        procs.append(spawn(argv, tmp_path / f"robot-{i}.log"))
    try:
        wait_for(
            lambda: trace_steps(trace) >= KILL_AFTER,
            lambda: f"{KILL_AFTER} cycles:\n{(tmp_path / 'coordinator.log').read_text()}",
            90,
            while_running=procs[0],
        )
    except BaseException:
        stop_all(procs)  # the caller never gets them: none may outlive the test
        raise
    return procs


def all_back(log: Path, since: float, timeout: float = 60) -> float:
    """Seconds from `since` until the coordinator logged every robot back (a figure for
    the record; printed, never asserted)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        text = log.read_text()
        if all(f"robot robot-{i} (id {i}) is back" in text for i in range(4)):
            return time.monotonic() - since
        time.sleep(0.01)
    return float("nan")


def away(outage_s: float | None, trace: Path) -> None:
    """Keep the router away for `outage_s` (a duration, not a wait for a result), or until
    the trace has a cycle every robot missed."""
    if outage_s is not None:
        time.sleep(outage_s)
        return
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if any(s["missed"] == [0, 1, 2, 3] for s in step_lines(trace)[KILL_AFTER - 5 :]):
            return
        time.sleep(0.01)


@pytest.mark.parametrize("outage_s", OUTAGES_S, ids=["1s", "3s", "first-missed-cycle"])
def test_a_router_restarted_mid_game_heals_and_the_trace_shows_the_missed_cycles(
    tmp_path: Path, outage_s: float | None
) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = router(endpoint, tmp_path / "router-1.log")
    procs: list[Process] = [first]
    try:
        procs += game(tmp_path, endpoint, "--deadline", str(DEADLINE_S), "--absent-limit", "15")
        first.send_signal(signal.SIGKILL)
        killed = time.monotonic()
        first.wait(10)
        away(outage_s, tmp_path / "game.jsonl")
        restarted = time.monotonic()
        procs.append(router(endpoint, tmp_path / "router-2.log"))
        back = all_back(tmp_path / "coordinator.log", restarted)
        codes = [proc.wait(120) for proc in procs[1:-1]]  # coordinator, agents
        print(f"\nrouter away {restarted - killed:.2f} s; every agent seen back after "
              f"{back:.2f} s (router start included); the game ended "
              f"{time.monotonic() - restarted:.1f} s after")  # fmt: skip
    finally:
        stop_all(procs)
    log = (tmp_path / "coordinator.log").read_text()
    assert codes == [0] * 5, log
    steps = step_lines(tmp_path / "game.jsonl")
    assert len(steps) == 160
    missed = [s["step"] for s in steps if s["missed"]]
    if outage_s is None or outage_s > DEADLINE_S:
        assert missed, "no cycle was missed while the router was gone"
    if not missed:  # back within the deadline: the open cycle waited for it
        return
    assert missed == list(range(missed[0], missed[-1] + 1)), missed  # one outage, one run
    assert missed[0] > KILL_AFTER - 5 and missed[-1] < 150
    assert all(s["missed"] == [0, 1, 2, 3] for s in steps if s["step"] in missed[1:-1])
    print(f"cycles {missed[0]}-{missed[-1]} missed ({len(missed)})")


def test_a_router_that_stays_gone_stops_the_game_after_the_absent_limit(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = router(endpoint, tmp_path / "router.log")
    procs: list[Process] = [first]
    try:
        procs += game(tmp_path, endpoint, "--deadline", "1", "--absent-limit", "3")
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        code = procs[1].wait(60)
    finally:
        stop_all(procs)
    log = (tmp_path / "coordinator.log").read_text()
    assert code == 1, log
    assert "no robot answered for 3 s (--absent-limit)" in log
    steps = step_lines(tmp_path / "game.jsonl")
    assert KILL_AFTER <= len(steps) < 100, "it ran on with every move missed"
