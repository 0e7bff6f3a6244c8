"""The parts of `play` as separate commands over a router on 127.0.0.1 (real processes).

Router, coordinator and agents started as users start them; stopped with SIGINT or SIGTERM;
exit codes checked. Two games share one router without seeing each other; the monitor
feed carries frames the monitor accepts; a robot nobody expects is refused.
"""

from __future__ import annotations

import queue
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgpack
import pytest
import zenoh
from mcap_cases import check_against_trace, read_mcap, trace_lines
from process_cases import (
    expected_trace,
    finish,
    router,
    started,
    step_lines,
    trace_steps,
    wait_for,
)

from chaincatch.deploy.play_cli import exit_code
from chaincatch.deploy.processes import free_port
from chaincatch.errors import TooLate
from chaincatch.monitor.frames import check_header, check_result, check_step
from chaincatch.protocol import keys
from chaincatch.protocol.messages import GAME_OVER, JoinRefused, encode
from chaincatch.protocol.transport import Asked, Inbox, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration


def test_two_games_share_one_router(tmp_path: Path) -> None:
    games = {"g-a": ["--seed", "1"], "g-b": ["--seed", "2", "--escapee", "naive"]}
    paced = {"g-a": [], "g-b": ["--rate", "100"]}  # the pace changes no byte of the trace
    with router() as endpoint:
        coords = {}
        agents = []
        with contextmanager_all() as stack:
            for game, options in games.items():
                coords[game] = stack(
                    started(
                        "coordinator",
                        "--game",
                        game,
                        "--agents",
                        "3",
                        "--max-steps",
                        "60",
                        *options,
                        "--connect",
                        endpoint,
                        "--trace",
                        str(tmp_path / f"{game}.jsonl"),
                        "--mcap",
                        str(tmp_path / f"{game}.mcap"),
                        "--json",
                        *paced[game],
                    )
                )
            for game in games:
                for i in range(3):
                    agents.append(
                        stack(
                            started(
                                "agent",
                                "--robot",
                                f"robot-{i}",
                                "--game",
                                game,
                                "--connect",
                                endpoint,
                            )
                        )
                    )
            results = {game: finish(proc) for game, proc in coords.items()}
            codes = [finish(proc)[0] for proc in agents]
    assert codes == [0] * 6
    for game, options in games.items():
        code, _out, err = results[game]
        assert code == 0, err
        expected = expected_trace(
            tmp_path, "--agents", "3", "--max-steps", "60", *options, name=f"sim-{game}.jsonl"
        )
        assert (tmp_path / f"{game}.jsonl").read_bytes() == expected.read_bytes()
        trace = tmp_path / f"{game}.jsonl"
        check_against_trace(read_mcap(tmp_path / f"{game}.mcap"), trace_lines(trace))


@contextmanager
def contextmanager_all() -> Iterator[Any]:
    from contextlib import ExitStack

    with ExitStack() as stack:
        yield stack.enter_context


def test_the_monitor_feed_carries_frames_the_monitor_accepts() -> None:
    frames: list[dict[str, Any]] = []
    with router() as endpoint:
        config = build_config(ZenohOptions(connect=(endpoint,)))
        with (
            zenoh.open(config) as session,
            started(
                "coordinator",
                "--game",
                "mon",
                "--agents",
                "3",
                "--max-steps",
                "20",
                "--connect",
                endpoint,
            ) as coord,
        ):
            sub = session.declare_subscriber(
                keys.monitor("mon"), lambda s: frames.append(msgpack.unpackb(s.payload.to_bytes()))
            )
            header = ask_header(session)
            with (
                started("agent", "--robot", "robot-0", "--game", "mon", "--connect", endpoint),
                started("agent", "--robot", "robot-1", "--game", "mon", "--connect", endpoint),
                started("agent", "--robot", "robot-2", "--game", "mon", "--connect", endpoint),
            ):
                code, _, err = finish(coord)
            sub.undeclare()
    assert code == 0, err
    check_header(header)
    steps = [f for f in frames if f["type"] == "step"]
    assert [f["step"] for f in steps] == list(range(1, 21))
    for frame in steps:
        check_step(frame, header)
        assert frame["game"] == "mon"
        assert frame["presence"] == {"robot-0": "alive", "robot-1": "alive", "robot-2": "alive"}
        assert set(frame["decision_ms"]) == {"robot-0", "robot-1", "robot-2"}
    check_result(frames[-1])
    assert frames[-1]["type"] == "result"


def ask_header(session: zenoh.Session) -> dict[str, Any]:
    def answer() -> dict[str, Any] | None:
        for reply in session.get(keys.monitor_header("mon"), timeout=2.0):
            if reply.ok is not None:
                header: dict[str, Any] = msgpack.unpackb(reply.ok.payload.to_bytes())
                return header
        return None

    return wait_for(answer, "the coordinator to answer monitor/header", 20, every=0.2)


def test_the_coordinator_names_the_robots_that_did_not_come() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with (
        started(
            "coordinator",
            "--game",
            "late",
            "--agents",
            "3",
            "--listen",
            endpoint,
            "--join-timeout",
            "3",
        ) as coord,
        started("agent", "--robot", "robot-0", "--game", "late", "--connect", endpoint),
        started("agent", "--robot", "robot-1", "--game", "late", "--connect", endpoint),
    ):
        code, _, err = finish(coord, 60)
    assert code == 1
    assert "did not join within 3 s: robot-2;" in err


def wait_for_join(endpoint: str, game: str, robot: str, timeout: float = 60) -> None:
    """Until `robot` asks for a seat in `game` (seen by a client of `endpoint`, which never
    answers): it is up and waiting for its coordinator."""
    asks: Inbox = queue.SimpleQueue()
    config = build_config(ZenohOptions(mode="client", connect=(endpoint,)))
    with ZenohTransport.open(config, retry_for=10) as transport:
        transport.serve(keys.join(game, robot), asks)
        asked = next_event(asks, timeout)
    assert isinstance(asked, Asked), f"{robot} asked for no seat in {game} in {timeout:g} s"


def test_an_unknown_robot_is_refused_and_a_waiting_agent_stops_on_sigterm() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with started(
        "coordinator",
        "--game",
        "ref",
        "--agents",
        "2",
        "--listen",
        endpoint,
        "--join-timeout",
        "60",
    ):
        with started(
            "agent", "--robot", "stranger", "--game", "ref", "--connect", endpoint
        ) as stranger:
            code, _, err = finish(stranger, 60)
        assert code == 1
        assert "refused a seat: no robot 'stranger'" in err
        with started(
            "agent",
            "--robot",
            "robot-0",
            "--game",
            "other",
            "--connect",
            endpoint,
            "--join-timeout",
            "60",
        ) as waiting:
            wait_for_join(endpoint, "other", "robot-0")
            assert waiting.poll() is None, "it waits for its coordinator"
            waiting.send_signal(signal.SIGTERM)
            assert finish(waiting, 20)[0] == 0


def test_an_agent_without_a_network_gives_up_with_a_clear_error() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with started(
        "agent", "--robot", "robot-0", "--connect", endpoint, "--join-timeout", "1"
    ) as proc:
        code, _, err = finish(proc, 60)
    assert code == 1
    assert "cannot open a Zenoh session" in err



@pytest.mark.parametrize("command", ["agent --robot robot-0 --stay", "coordinator --agents 2"])
def test_ctrl_c_while_it_waits_for_its_router_stops_it_at_once_with_0(command: str) -> None:
    """The router is not up yet: the session's wait (until Ctrl-C with --stay, the join
    timeout otherwise) ends at the first SIGINT, in a line, not after the wait."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"  # nobody there
    args = [*command.split(), "--game", "unrouted", "--connect", endpoint, "--join-timeout", "600"]
    with started(*args) as proc:
        assert proc.stderr is not None
        line = proc.stderr.readline()  # after SAY_EVERY s: it is in the session's wait
        assert "waiting for the router" in line, line
        proc.send_signal(signal.SIGINT)
        code, _, err = finish(proc, 30)
    assert code == 0, err
    assert f"chaincatch {command.split()[0]}: stopped (SIGINT while waiting for the router)" in err

def test_an_agent_stopped_mid_game_exits_0_and_the_game_goes_on(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    trace = tmp_path / "t.jsonl"
    with (
        started(
            "coordinator",
            "--game",
            "mid",
            "--agents",
            "3",
            "--max-steps",
            "400",
            "--listen",
            endpoint,
            "--trace",
            str(trace),
            "--json",
        ) as coord,
        started("agent", "--robot", "robot-0", "--game", "mid", "--connect", endpoint),
        started("agent", "--robot", "robot-1", "--game", "mid", "--connect", endpoint),
        started("agent", "--robot", "robot-2", "--game", "mid", "--connect", endpoint) as leaving,
    ):
        wait_for(lambda: trace_steps(trace) >= 10, "10 cycles", 60)
        leaving.send_signal(signal.SIGINT)
        assert finish(leaving, 30)[0] == 0
        code, _, err = finish(coord, 120)
    assert code == 0, err
    assert "robot robot-2 (id 2) is missing" in err
    steps = step_lines(trace)
    assert len(steps) > 25 and steps[-1]["missed"] == [2]  # it played on without robot-2


def test_an_agent_that_comes_after_the_game_is_over_exits_with_3_and_says_so() -> None:
    """The test is the coordinator still saying goodbye: it answers the join with "the game
    is over". The agent played nothing and did nothing wrong: 3, which `play` (stopped
    before every agent was seated) does not count as a failure, while 1 stays one."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    asks: Inbox = queue.SimpleQueue()
    config = build_config(ZenohOptions(mode="peer", listen=(endpoint,)))
    with ZenohTransport.open(config) as coordinator:
        coordinator.serve(keys.join("gone", "robot-0"), asks)
        with started("agent", "--robot", "robot-0", "--game", "gone", "--connect", endpoint) as late:
            asked = next_event(asks, 60)
            assert isinstance(asked, Asked), "the agent asked for no seat in 60 s"
            asked.answer(encode(JoinRefused("gone", "robot-0", GAME_OVER)))
            code, _, err = finish(late, 30)
    assert code == TooLate.exit_code == 3
    assert "robot 'robot-0' was refused a seat: the game is over" in err
    assert exit_code({"robot-0": 0, "robot-1": code}) == 0
    assert exit_code({"robot-0": code, "robot-1": 1}) == 1
