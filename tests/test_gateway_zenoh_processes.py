"""The gateway as a real process over real Zenoh on 127.0.0.1, against the real emulated radio.

Every process is started here (coordinator, agents, `emulate-radio`, `gateway`) or by
`play_with_emulated_radio`, stopped with SIGINT, and its exit code checked. Multicast
scouting is off (the project's config builder); every endpoint is loopback.
"""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import pytest
from process_cases import running, wait_for_token

from chaincatch.coordinator.engine import simulate
from chaincatch.coordinator.rules import Cycle
from chaincatch.deploy.hardware_play import (
    HardwareOptions,
    play_with_emulated_radio,
    read_url,
    robots_toml,
)
from chaincatch.deploy.play import PlayOptions
from chaincatch.deploy.processes import Process, chaincatch_argv, free_port
from chaincatch.protocol.keys import gateway_alive as alive_key
from chaincatch.protocol.keys import gateway_done as done_key
from chaincatch.protocol.keys import gateway_health as health_key
from chaincatch.protocol.messages import HealthReport, MovesReport, decode
from chaincatch.protocol.params import make_params
from chaincatch.protocol.transport import Inbox, Received, next_event
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

NAMES = [f"robot-{i}" for i in range(4)]


@contextmanager
def process(
    args: list[str], log: Path, stdout: int | None = subprocess.DEVNULL
) -> Iterator[Process]:
    """A chaincatch command; SIGINT (SIGKILL after 10 s) when the block ends."""
    with running(chaincatch_argv(*args), log, stdout) as proc:
        yield proc


def gateway_args(url: str, robots: Path, game: str, *network: str) -> list[str]:
    """`chaincatch gateway`'s arguments: the radio at `url`, the robot file, the game, and
    where its Zenoh session goes (`network`: --connect or --listen, and more)."""
    return ["gateway", "--port", url, "--robots", str(robots), "--game", game, *network]


def listen(endpoint: str, game: str) -> tuple[ZenohTransport, Inbox]:
    """A client session on `endpoint` with the gateway's report and health in one inbox."""
    transport = ZenohTransport.open(
        build_config(ZenohOptions(mode="client", connect=(endpoint,))), retry_for=10
    )
    inbox: Inbox = queue.SimpleQueue()
    transport.subscribe(done_key(game), inbox)
    transport.subscribe(health_key(game), inbox)
    return transport, inbox


Seen = list[MovesReport | HealthReport]


def drain(inbox: Inbox, game: str, until: Callable[[Seen], bool], timeout: float = 10.0) -> Seen:
    """What arrived, decoded, in arrival order: until `until(seen)`, or `timeout` s."""
    out: Seen = []
    deadline = time.monotonic() + timeout
    while not until(out) and (left := deadline - time.monotonic()) > 0:
        event = next_event(inbox, left)
        if isinstance(event, Received):
            if event.key == done_key(game):
                out.append(decode(MovesReport, event.payload, game))
            else:
                out.append(decode(HealthReport, event.payload, game))
    return out


def reported(cycles: Iterator[int] | list[int]) -> Callable[[Seen], bool]:
    """Every cycle of `cycles` has its report, and a health report came after the last."""
    wanted = set(cycles)

    def done(seen: Seen) -> bool:
        return wanted <= set(reports_of(seen)) and isinstance(seen[-1], HealthReport)

    return done


def reports_of(seen: list[MovesReport | HealthReport]) -> dict[int, MovesReport]:
    return {r.cycle: r for r in seen if isinstance(r, MovesReport)}


def wait_exit(proc: subprocess.Popen[bytes], seconds: float) -> int | None:
    try:
        return proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        return None


def trace_positions(path: Path) -> dict[int, list[list[int]]]:
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    steps = {0: [[a["x"], a["y"]] for a in lines[0]["agents"]]}
    steps.update({s["step"]: s["positions"] for s in lines if s["type"] == "step"})
    return steps


def test_the_gateway_follows_a_coordinators_game_and_delivers_every_move(tmp_path: Path) -> None:
    """No barrier: the gateway follows the coordinator's start and goals; every robot ends every
    cycle on its cell.

    Every process is a client of a `chaincatch router` (the layout of several machines), so
    the gateway's reports still travel after the coordinator has left.
    """
    game, endpoint = "gw-follow", f"tcp/127.0.0.1:{free_port()}"
    robots = tmp_path / "robots.toml"
    robots.write_text(robots_toml(NAMES, 115200) + "\n", encoding="utf-8")
    text = robots.read_text().replace(
        "reply_timeout_s = 1.0", "reply_timeout_s = 1.0\nqueue_limit = 200"
    )  # the game outruns the robots here
    robots.write_text(text, encoding="utf-8")
    trace = tmp_path / "trace.jsonl"
    game_args = ["--agents", "4", "--width", "20", "--height", "20", "--seed", "4",
                 "--max-steps", "60"]  # fmt: skip
    with ExitStack() as stack:
        router = stack.enter_context(
            process(["router", "--listen", endpoint], tmp_path / "router.log")
        )
        coordinator = stack.enter_context(
            process(
                [
                    "coordinator",
                    *game_args,
                    "--game",
                    game,
                    "--connect",
                    endpoint,
                    "--trace",
                    str(trace),
                    "--json",
                ],
                tmp_path / "coordinator.log",
            )
        )
        transport, inbox = listen(endpoint, game)
        stack.enter_context(transport)
        radio = stack.enter_context(
            process(
                ["emulate-radio", "--robots", str(robots), "--tcp", "0"],
                tmp_path / "radio.log",
                subprocess.PIPE,
            )
        )
        url = read_url(radio, 30)
        gateway = stack.enter_context(
            process(
                gateway_args(url, robots, game, "--connect", endpoint, "--verbose"),
                tmp_path / "gateway.log",
            )
        )
        wait_for_token(transport, alive_key(game))  # else a fast game may be over before it listens
        agents = [
            stack.enter_context(
                process(
                    ["agent", "--robot", name, "--game", game, "--connect", endpoint],
                    tmp_path / f"{name}.log",
                )
            )
            for name in NAMES
        ]
        assert wait_exit(coordinator, 120) == 0, (tmp_path / "coordinator.log").read_text()
        assert wait_exit(gateway, 60) == 0, (tmp_path / "gateway.log").read_text()
        assert all(wait_exit(agent, 30) == 0 for agent in agents)
        radio.send_signal(signal.SIGINT)
        assert wait_exit(radio, 10) == 0
        assert radio.stdout is not None
        radio.stdout.close()
        seen = drain(inbox, game, reported(list(trace_positions(trace))))
        router.send_signal(signal.SIGINT)
        assert wait_exit(router, 10) == 0
    positions = trace_positions(trace)
    reports = reports_of(seen)
    assert sorted(reports) == sorted(positions)  # the starts (0) and every cycle, once each
    for cycle, report in reports.items():
        assert report.failed == ()
        assert sorted(report.done) == sorted(
            (name, *positions[cycle][i]) for i, name in enumerate(NAMES)
        )
    health = [h for h in seen if isinstance(h, HealthReport)]
    assert health and health[-1].port_up and set(health[-1].robots) == set(NAMES)
    assert sum(h["moves_done"] for h in health[-1].robots.values()) == 4 * len(positions)


def test_faults_mid_game_are_survived_and_an_unreachable_robot_does_not_stop_the_game(
    tmp_path: Path,
) -> None:
    """Resets and unplugs during the game: every move is done exactly once or reported failed.

    A grid robot reports the cell it stands on, so a move executed twice (a retry after a
    reset or an unplug) would show as a done cell off the game's position. robot-2's radio
    never acknowledges: each of its moves is reported failed and the game goes on, the
    same game as `simulate`.
    """
    params = make_params(agents=5, width=20, height=20, seed=4)
    names = [f"robot-{i}" for i in range(5)]
    faults = ["--dead", "robot-2", "--grid-move", "0.05", "--unplug-for", "0.4"]
    for at in range(5, 40, 3):  # some fall before the game, most during it
        faults += ["--reset-at", str(at), "--unplug-at", f"{at + 1.5}"]
    steps: dict[int, list[list[int]]] = {}
    opened: list[tuple[str, ZenohTransport, Inbox]] = []

    def on_start(state: Any) -> None:
        steps[0] = state.positions.tolist()

    def on_cycle(cycle: Cycle) -> None:
        steps[cycle.state.step] = cycle.state.positions.tolist()

    def on_ready(game: str, endpoint: str, *_: object) -> None:
        opened.append((game, *listen(endpoint, game)))

    hardware = HardwareOptions(
        emulator_argv=tuple(faults), log_dir=str(tmp_path), barrier_timeout=10
    )
    outcome, codes = play_with_emulated_radio(
        params, None, PlayOptions(), on_start, on_cycle, hardware=hardware, on_ready=on_ready
    )
    game, transport, inbox = opened[0]
    seen = drain(inbox, game, reported(list(steps)))
    transport.close()
    assert all(code == 0 for code in codes.values()), codes
    assert outcome.result == simulate(params)
    reports = reports_of(seen)
    assert sorted(reports) == sorted(steps)
    done_elsewhere = 0
    for cycle, report in reports.items():
        assert report.robots == frozenset(names)
        stayed = cycle > 0 and steps[cycle][2] == steps[cycle - 1][2]  # a stay needs no radio
        assert stayed or "robot-2" in dict(report.failed), (cycle, report)
        for name, x, y in report.done:
            assert [x, y] == steps[cycle][names.index(name)], (cycle, name)
            done_elsewhere += name != "robot-2"
    assert done_elsewhere >= 0.9 * 4 * len(steps)
    first = next(h for h in seen if isinstance(h, HealthReport))
    last = [h for h in seen if isinstance(h, HealthReport)][-1]
    mid = [h for h in seen if isinstance(h, HealthReport) and h.cycle not in (0, max(steps))]
    assert mid and mid[-1].radio_resets > first.radio_resets, "no radio reset during the game"
    assert mid[-1].port_losses > first.port_losses, "no unplug during the game"
    assert last.robots["robot-2"]["unreachable"] is True


def test_the_gateway_stops_on_sigint_and_gives_up_on_a_game_nobody_plays(tmp_path: Path) -> None:
    robots = tmp_path / "robots.toml"
    robots.write_text(robots_toml(NAMES, 115200), encoding="utf-8")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with process(
        ["emulate-radio", "--robots", str(robots), "--tcp", "0"],
        tmp_path / "radio.log",
        subprocess.PIPE,
    ) as radio:
        url = read_url(radio, 30)
        base = gateway_args(url, robots, "nobody", "--listen", endpoint)
        with process(base, tmp_path / "gw1.log") as gateway:
            transport, _ = listen(endpoint, "nobody")
            with transport:  # it is up, asking for the start of a game nobody plays
                wait_for_token(transport, alive_key("nobody"))
            assert gateway.poll() is None
            gateway.send_signal(signal.SIGINT)
            assert wait_exit(gateway, 10) == 0, (tmp_path / "gw1.log").read_text()
        with process(
            [*base, "--join-timeout", "1", "--check-ap"], tmp_path / "gw2.log"
        ) as gateway:  # the emulated base station says AP=2, then nobody plays
            assert wait_exit(gateway, 30) == 1
        assert "no coordinator of game 'nobody'" in (tmp_path / "gw2.log").read_text()
        assert radio.stdout is not None
        radio.stdout.close()
