"""The gateway through the REAL emulator over a REAL pty and a real loopback socket, with faults.

Each test plays a short game (start, then a few cycles) and checks the contract: every robot's
start and move ends in exactly one MoveDone or MoveFailed, a grid move reported done was
executed exactly once (and no grid move twice), and the gateway never raises.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

import pytest

from chaincatch.errors import TransportError
from chaincatch.gateway.config import RadioConfig, radio_config_from_dict
from chaincatch.gateway.emulator import (
    Emulator,
    Endpoint,
    Faults,
    PtyEndpoint,
    RadioNetwork,
    Schedule,
    TcpEndpoint,
    VirtualFirebird,
    VirtualGrid,
)
from chaincatch.gateway.gateway import Gateway, GatewayEvent, PortChanged
from chaincatch.gateway.link import MoveDone, MoveFailed, RadioReset

pytestmark = pytest.mark.timeout(60)

BAUD = 115200
STARTS = [("fb", 0, 10, 10, "catcher"), ("g1", 1, 20, 20, "escapee"), ("g2", 2, 30, 5, "escapee")]
TOUR = [(1, 0), (0, 1), (-1, 1), (-1, -1), (1, -1), (0, 0)]
NO_FAULTS = Faults()


def config(**radio: float) -> RadioConfig:
    return radio_config_from_dict(
        {
            "radio": {
                "frames": "series1",
                "baud": BAUD,
                "status_timeout_s": 0.25,
                "reply_timeout_s": 0.25,
                "backoff_s": 0.01,
                "backoff_max_s": 0.05,
                "max_attempts": 10,
                **radio,
            },
            "robots": {
                "fb": {
                    "driver": "firebird",
                    "address16": "0001",
                    "calibration": {
                        "cell_cm": 5.0,
                        "speed_cm_s": 100.0,
                        "turn_deg_s": 900.0,
                        "settle_s": 0.0,
                        "tolerance_s": 0.2,
                    },
                },
                "g1": {"driver": "grid", "address64": "0013A20040000002"},
                "g2": {"driver": "grid", "address16": "0003"},
            },
        }
    )


def place_robots(network: RadioNetwork, starts: list[tuple[str, int, int]]) -> None:
    """Put the firebird robots on their start cells (they have no start packet)."""
    for name, x, y in starts:
        robot = network.robots.get(name)
        if isinstance(robot, VirtualFirebird):
            robot.place(x, y)


@contextmanager
def radio(
    kind: str,
    cfg: RadioConfig,
    faults: Faults = NO_FAULTS,
    schedule: Schedule | None = None,
    escaped: bool = True,
) -> Iterator[tuple[Emulator, Gateway]]:
    network = RadioNetwork(cfg, faults, BAUD, escaped)
    place_robots(network, [(n, x, y) for n, _, x, y, _ in STARTS])
    endpoint: Endpoint = PtyEndpoint() if kind == "pty" else TcpEndpoint()
    with Emulator(network, endpoint, schedule or Schedule()) as emulator:
        emulator.start_thread(max_s=50)
        with Gateway.open(emulator.url, cfg, baud=BAUD, escaped=escaped) as gateway:
            yield emulator, gateway


class Game:
    """Plays cycles through a gateway and keeps every event it reported."""

    def __init__(self, gateway: Gateway) -> None:
        self.gateway = gateway
        self.events: list[GatewayEvent] = []

    def wait(self, cycle: int, timeout_s: float = 15.0) -> None:
        names = [n for n, *_ in STARTS]
        assert self.gateway.run_until(
            lambda gw: all((n, cycle) in gw.moves for n in names), timeout_s, self.events.append
        ), f"cycle {cycle} unresolved: {self.gateway.health()}"

    def play(self, cycles: int) -> None:
        self.gateway.start_game(STARTS)
        self.wait(0)
        for cycle in range(1, cycles + 1):
            move = TOUR[(cycle - 1) % len(TOUR)]
            self.gateway.send_moves(cycle, {n: move for n, *_ in STARTS})
            self.wait(cycle)
        self.gateway.run_until(lambda gw: gw.link.idle(), 2.0, self.events.append)

    def results(self) -> dict[tuple[str, int], MoveDone | MoveFailed]:
        ends = [e for e in self.events if isinstance(e, MoveDone | MoveFailed)]
        counts = Counter((e.robot, e.cycle) for e in ends)
        assert max(counts.values()) == 1, f"a job ended twice: {counts.most_common(3)}"
        return {(e.robot, e.cycle): e for e in ends}


def expected(
    start: tuple[int, int],
    results: dict[tuple[str, int], MoveDone | MoveFailed],
    name: str,
    cycles: int,
) -> tuple[int, int]:
    x, y = start
    for cycle in range(1, cycles + 1):
        if isinstance(results[(name, cycle)], MoveDone):
            dx, dy = TOUR[(cycle - 1) % len(TOUR)]
            x, y = x + dx, y + dy
    return x, y


def check_grid_exactly_once(emulator: Emulator, game: Game, cycles: int) -> None:
    results = game.results()
    assert len(results) == len(STARTS) * (cycles + 1)
    for name, _, x, y, _ in STARTS[1:]:
        robot = emulator.network.robots[name]
        assert isinstance(robot, VirtualGrid)
        done = [
            c
            for c in range(1, cycles + 1)
            if isinstance(results[(name, c)], MoveDone) and TOUR[(c - 1) % len(TOUR)] != (0, 0)
        ]
        failed = [c for c in range(cycles + 1) if isinstance(results[(name, c)], MoveFailed)]
        assert len(done) <= robot.model.moves_executed <= len(done) + len(failed), name
        if not failed:
            assert robot.cell() == expected((x, y), results, name, cycles)


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_a_clean_game_through_the_emulator(kind: str) -> None:
    with radio(kind, config(status_timeout_s=1.0, reply_timeout_s=1.0)) as (emulator, gateway):
        game = Game(gateway)
        game.play(6)
    results = game.results()
    assert all(isinstance(r, MoveDone) for (n, _), r in results.items() if n != "fb"), results
    # A Fire Bird move fails only if a loaded machine sent a timed byte 0.2 s late.
    assert all("timing" in r.reason for r in results.values() if isinstance(r, MoveFailed))
    check_grid_exactly_once(emulator, game, 6)
    fb = emulator.network.robots["fb"]
    assert isinstance(fb, VirtualFirebird)
    ex, ey = expected((10, 10), results, "fb", 6)
    assert max(abs(fb.cell()[0] - ex), abs(fb.cell()[1] - ey)) <= 1  # open loop: may drift
    assert gateway.decoder_stats.dropped == 0


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_noise_split_reads_bad_checksums_lost_statuses_and_no_ack(kind: str) -> None:
    faults = Faults(noise=0.3, split=True, corrupt=0.15, loss=0.15, tx_fail=0.2, seed=5)
    with radio(kind, config(), faults) as (emulator, gateway):
        game = Game(gateway)
        game.play(6)
    check_grid_exactly_once(emulator, game, 6)
    stats = gateway.decoder_stats
    assert stats.bad_checksum > 0 and stats.noise_bytes > 0
    assert emulator.network.stats.no_ack > 0 and emulator.network.stats.lost_to_host > 0
    assert sum(h.retries for h in gateway.health().values()) > 0


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_a_radio_reset_mid_game(kind: str) -> None:
    schedule = Schedule(reset_at_s=(0.15, 0.4))
    cfg = config()
    # Grid moves of 0.1 s: six cycles take at least 0.6 s, so both resets fall mid-game.
    with radio(kind, cfg, Faults(grid_move_s=0.1), schedule) as (emulator, gateway):
        game = Game(gateway)
        game.play(6)
    assert emulator.network.stats.resets == 2
    assert any(isinstance(e, RadioReset) for e in game.events)
    check_grid_exactly_once(emulator, game, 6)


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_the_port_disappears_mid_game_and_comes_back(kind: str) -> None:
    schedule = Schedule(unplug_at_s=(0.2,), unplug_for_s=0.3)
    with radio(kind, config(), Faults(grid_move_s=0.1), schedule) as (emulator, gateway):
        game = Game(gateway)
        game.play(6)
    changes = [e for e in game.events if isinstance(e, PortChanged)]
    assert [c.up for c in changes][:2] == [False, True], changes
    check_grid_exactly_once(emulator, game, 6)
    assert gateway.port.losses >= 1 and gateway.port.opens >= 2


def test_a_dead_robot_is_reported_failed_and_the_game_goes_on() -> None:
    with radio("pty", config(max_attempts=2), Faults(dead=frozenset({"g2"}))) as (
        _emulator,
        gateway,
    ):
        game = Game(gateway)
        game.play(2)
    results = game.results()
    assert all(isinstance(results[("g2", c)], MoveFailed) for c in range(3))
    assert all(isinstance(results[("g1", c)], MoveDone) for c in range(3))
    assert gateway.health()["g2"].unreachable


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_a_robot_that_acks_but_never_says_done_is_reported_unreachable(kind: str) -> None:
    """A hung grid robot: its radio acks each MOVE, no DONE ever comes. Four attempts, then out."""
    policy = {"max_attempts": 4, "job_timeout_s": 30.0}
    with radio(kind, config(**policy)) as (emulator, gateway):
        game = Game(gateway)
        gateway.start_game(STARTS)
        game.wait(0)
        emulator.network.faults = replace(emulator.network.faults, mute=frozenset({"g1"}))
        gateway.send_moves(1, {n: (1, 0) for n, *_ in STARTS})
        game.wait(1)
        unanswered = emulator.network.stats.unanswered
    failed = game.results()[("g1", 1)]
    assert isinstance(failed, MoveFailed)
    assert failed.reason == "unreachable: no reply after 4 attempts"
    health = gateway.health()["g1"]
    assert health.unreachable and health.retries == 3 and unanswered == 4
    assert isinstance(game.results()[("g2", 1)], MoveDone)


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_a_grid_robot_that_reboots_gets_its_cell_and_its_role_now_not_its_start(
    kind: str,
) -> None:
    """g1 starts an escapee, becomes chain at cycle 1 (the goal's roles), reboots (HELLO):
    the START it gets again puts it on its cell with the role chain."""
    schedule = Schedule(reboot_at_s=((1.0, "g1"),))
    with radio(kind, config(), schedule=schedule) as (emulator, gateway):
        game = Game(gateway)
        gateway.start_game(STARTS)
        game.wait(0)
        roles = {"fb": "catcher", "g1": "chain", "g2": "escapee"}
        gateway.send_moves(1, {n: (1, 0) for n, *_ in STARTS}, roles)
        game.wait(1)
        assert gateway.run_until(
            lambda gw: gw.health()["g1"].restarts == 1 and gw.link.idle(), 10, game.events.append
        ), "g1 did not reboot"
        gateway.send_moves(2, {n: (0, 1) for n, *_ in STARTS})
        game.wait(2)
    robot = emulator.network.robots["g1"]
    assert isinstance(robot, VirtualGrid)
    assert robot.model.started and robot.model.role == "chain"
    assert robot.cell() == (21, 21)
    assert isinstance(game.results()[("g1", 2)], MoveDone)


def test_a_port_that_cannot_be_opened_is_a_transport_error(tmp_path: object) -> None:
    with pytest.raises(TransportError, match="cannot open serial port"):
        Gateway.open("/nonexistent/xbee", config())
    with pytest.raises(TransportError):
        Gateway.open("socket://127.0.0.1:1", config())


@pytest.mark.parametrize("kind", ["pty", "tcp"])
def test_the_gateway_can_ask_the_base_station_its_api_mode(kind: str) -> None:
    with radio(kind, config()) as (_emulator, gateway):
        answer = gateway.at_command("AP")
        assert answer is not None and answer.status == 0 and answer.value == b"\x02"
        bad = gateway.at_command("QQ")
        assert bad is not None and bad.status != 0


def test_api_mode_1_works_too_with_noise() -> None:
    faults = Faults(noise=0.2, corrupt=0.1, split=True, seed=2)
    with radio("tcp", config(), faults, escaped=False) as (emulator, gateway):
        game = Game(gateway)
        game.play(3)
        assert gateway.at_command("AP") is not None
    check_grid_exactly_once(emulator, game, 3)
