"""The radio link core against the emulated network on a simulated clock (no threads, no sleep).

Every test checks the contract: each robot's start and each cycle's move ends in exactly one
MoveDone or MoveFailed, a grid move is executed at most once (exactly once when done), and
nothing raises whatever the radio does.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from itertools import pairwise
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from chaincatch.gateway import xbee
from chaincatch.gateway.config import RadioConfig, radio_config_from_dict
from chaincatch.gateway.drivers import (
    GridDone,
    GridMessage,
    GridMove,
    GridResume,
    GridRobot,
    GridStarted,
    decode_grid,
    encode_grid,
)
from chaincatch.gateway.emulator import Faults, RadioNetwork, VirtualFirebird, VirtualGrid
from chaincatch.gateway.link import (
    Event,
    LinkHealth,
    MoveDone,
    MoveFailed,
    RadioLink,
    RadioReset,
)
from chaincatch.gateway.xbee import ModemStatus, StreamDecoder, TXStatus, encode

FAST_FIREBIRD = {
    "cell_cm": 5.0,
    "speed_cm_s": 100.0,
    "turn_deg_s": 900.0,
    "settle_s": 0.0,
    "tolerance_s": 0.02,
}
TOUR = [(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (0, 0), (1, 0)]


def config(frames: str = "series1", **radio: float) -> RadioConfig:
    return radio_config_from_dict(
        {
            "radio": {
                "frames": frames,
                "status_timeout_s": 0.2,
                "reply_timeout_s": 0.2,
                "backoff_s": 0.01,
                "backoff_max_s": 0.05,
                **radio,
            },
            "robots": {
                "fb": {"driver": "firebird", "address16": "0001", "calibration": FAST_FIREBIRD},
                "g1": {"driver": "grid", "address64": "0013A20040000002"},
                "g2": {"driver": "grid", "address64": "0013A20040000003", "address16": "0003"},
            },
        }
    )


NO_FAULTS = Faults()
STARTS = [("fb", 0, 10, 10, "catcher"), ("g1", 1, 20, 20, "escapee"), ("g2", 2, 30, 5, "escapee")]


class SimRadio:
    """A RadioLink wired to a RadioNetwork on a simulated clock."""

    def __init__(self, cfg: RadioConfig, faults: Faults = NO_FAULTS, baud: int = 115200) -> None:
        self.now = 0.0
        self.link = RadioLink(cfg)
        self.net = RadioNetwork(cfg, faults, baud)
        self.decoder = StreamDecoder()
        self.events: list[Event] = []
        self.sent: list[tuple[float, xbee.AnyFrame]] = []  # (simulated time, frame)

    def step(self, dt: float = 0.001) -> None:
        """Deliver, tick, write; then jump to the next thing due (at most `dt` on)."""
        for frame in self.decoder.feed(self.net.to_host(self.now)):
            self.link.receive(frame, self.now)
        self.link.tick(self.now)
        for frame in self.link.take_outgoing():
            self.sent.append((self.now, frame))
            self.net.from_host(encode(frame), self.now)
        self.events += self.link.take_events()
        due = [t for t in (self.link.next_deadline(), self.net.next_output_at()) if t is not None]
        self.now = max(self.now + 1e-6, min([self.now + dt, *due]))

    def run_until_idle(self, limit_s: float = 60.0) -> None:
        end = self.now + limit_s
        while self.now < end:
            self.step()
            if self.link.idle() and self.net.next_output_at() is None:
                return
        raise AssertionError(f"link not idle after {limit_s} s of simulated time")

    def start(self) -> None:
        for name, _, x, y, _ in STARTS:
            robot = self.net.robots[name]
            if isinstance(robot, VirtualFirebird):
                robot.place(x, y)
        self.link.start_game(STARTS, self.now)
        self.run_until_idle()

    def play(self, cycles: int, moves: list[tuple[int, int]] = TOUR) -> None:
        for cycle in range(1, cycles + 1):
            move = moves[(cycle - 1) % len(moves)]
            self.link.send_moves(cycle, {name: move for name, *_ in STARTS}, self.now)
            self.run_until_idle()

    def results(self) -> dict[tuple[str, int], MoveDone | MoveFailed]:
        ends = [e for e in self.events if isinstance(e, MoveDone | MoveFailed)]
        counts = Counter((e.robot, e.cycle) for e in ends)
        assert max(counts.values()) == 1, f"a job ended twice: {counts.most_common(3)}"
        return {(e.robot, e.cycle): e for e in ends}


def expected_cell(start: tuple[int, int], cycles: int) -> tuple[int, int]:
    x, y = start
    for cycle in range(cycles):
        dx, dy = TOUR[cycle % len(TOUR)]
        x, y = x + dx, y + dy
    return x, y


def grid_model(sim: SimRadio, name: str) -> VirtualGrid:
    robot = sim.net.robots[name]
    assert isinstance(robot, VirtualGrid)
    return robot


@pytest.mark.parametrize("frames", ["series1", "zigbee"])
def test_a_clean_game_delivers_every_move_once(frames: str) -> None:
    sim = SimRadio(config(frames))
    sim.start()
    sim.play(20)
    results = sim.results()
    assert len(results) == 3 * 21
    assert all(isinstance(r, MoveDone) for r in results.values())
    for name, _, x, y, _ in STARTS:
        assert sim.net.robots[name].cell() == expected_cell((x, y), 20)
        assert results[(name, 20)].cell == expected_cell((x, y), 20)  # type: ignore[union-attr]
    assert grid_model(sim, "g1").model.moves_executed == 18  # two of the 20 cycles are stays
    health = sim.link.health()
    assert not any(h.unreachable or h.retries or h.failures for h in health.values())
    assert sim.link.stray_frames == 0


def test_the_firebird_ends_facing_its_last_move() -> None:
    sim = SimRadio(config())
    sim.start()
    sim.play(3)
    robot = sim.net.robots["fb"]
    assert isinstance(robot, VirtualFirebird)
    assert robot.heading() == 2  # the third move of the tour is (0, 1): it faces +y
    assert robot.commands[-1] == b"5"  # and it is stopped
    assert robot.commands == [b"5", b"8", b"5", b"4", b"5", b"8", b"5", b"4", b"5", b"8", b"5"]


def test_lost_status_frames_and_replies_still_move_a_grid_robot_exactly_once() -> None:
    sim = SimRadio(config(max_attempts=12), Faults(loss=0.3, seed=7))
    sim.start()
    sim.play(20)
    results = sim.results()
    assert len(results) == 3 * 21
    for name in ("g1", "g2"):
        assert all(isinstance(results[(name, c)], MoveDone) for c in range(21)), name
        model = grid_model(sim, name).model
        start = next((x, y) for n, _, x, y, _ in STARTS if n == name)
        assert (model.x, model.y) == expected_cell(start, 20)
        assert model.moves_executed == 18
    assert sim.link.health()["g1"].retries > 0


def test_no_ack_is_retried_with_backoff() -> None:
    sim = SimRadio(config(max_attempts=12), Faults(tx_fail=0.4, seed=3))
    sim.start()
    sim.play(10)
    results = sim.results()
    assert all(isinstance(r, MoveDone) for (name, _), r in results.items() if name != "fb")
    # A Fire Bird command retried after its backoff is late: that move is reported failed.
    assert all("timing" in r.reason for r in results.values() if isinstance(r, MoveFailed))
    health = sim.link.health()["g1"]
    assert health.failures > 0 and health.retries >= health.failures
    assert health.last_status in ("success", "no-ack")


def test_a_dead_robot_is_reported_unreachable_and_comes_back() -> None:
    sim = SimRadio(config(max_attempts=3), Faults(dead=frozenset({"g1"})))
    sim.start()
    sim.play(2)
    results = sim.results()
    assert isinstance(results[("g1", 0)], MoveFailed)
    assert "unreachable" in results[("g1", 0)].reason
    assert isinstance(results[("g1", 2)], MoveFailed)
    assert all(isinstance(results[(n, c)], MoveDone) for n in ("fb", "g2") for c in range(3))
    assert sim.link.health()["g1"].unreachable
    assert any(isinstance(e, LinkHealth) and e.robot == "g1" and e.unreachable for e in sim.events)
    sim.net.faults = dataclasses.replace(sim.net.faults, dead=frozenset())
    sim.link.start_game([STARTS[1]], sim.now)
    sim.run_until_idle()
    assert not sim.link.health()["g1"].unreachable
    assert grid_model(sim, "g1").model.started


def moves_sent_to(sim: SimRadio, address16: int) -> list[float]:
    """When each grid MOVE to the robot at `address16` was written to the port."""
    return [
        at
        for at, frame in sim.sent
        if isinstance(frame, xbee.TX16Request)
        and frame.dest16 == address16
        and isinstance(decode_grid(frame.data), GridMove)
    ]


def test_a_move_acked_but_never_done_backs_off_and_the_robot_becomes_unreachable() -> None:
    """The radio acks every MOVE, the robot never says DONE: 4 attempts, growing gaps, then out."""
    policy = {"max_attempts": 4, "backoff_s": 0.1, "backoff_max_s": 10.0, "job_timeout_s": 60.0}
    sim = SimRadio(config("series1", **policy))
    sim.start()
    sim.net.faults = dataclasses.replace(sim.net.faults, mute=frozenset({"g2"}))
    sim.play(1)
    result = sim.results()[("g2", 1)]
    assert isinstance(result, MoveFailed)
    assert result.reason == "unreachable: no reply after 4 attempts"
    health = sim.link.health()["g2"]
    assert health.unreachable and health.acked == 5 and health.retries == 3  # start + 4 MOVEs
    sends = moves_sent_to(sim, 0x0003)
    assert len(sends) == 4 and sim.net.stats.unanswered == 4
    # Each wait is the reply timeout plus a backoff that doubles: 0.1, 0.2, 0.4 s.
    waits = [b - a - 0.2 for a, b in pairwise(sends)]
    assert all(w > 0.0 for w in waits) and waits[1] > 1.5 * waits[0] and waits[2] > 1.5 * waits[1]
    assert all(isinstance(sim.results()[(n, 1)], MoveDone) for n in ("fb", "g1"))


def test_a_radio_reset_resends_what_was_in_flight() -> None:
    sim = SimRadio(config())
    sim.start()
    sim.link.send_moves(1, {"g1": (1, 0), "g2": (0, 1)}, sim.now)
    sim.step()  # the moves are written ...
    sim.step()
    sim.net.reset(sim.now)  # ... and the base station reboots before it answers
    sim.run_until_idle()
    assert any(isinstance(e, RadioReset) for e in sim.events)
    results = sim.results()
    assert isinstance(results[("g1", 1)], MoveDone) and isinstance(results[("g2", 1)], MoveDone)
    assert grid_model(sim, "g1").model.moves_executed == 1


def test_a_reset_modem_status_alone_is_harmless() -> None:
    sim = SimRadio(config())
    sim.start()
    sim.link.receive(ModemStatus(0x01), sim.now)
    sim.play(2)
    assert all(isinstance(r, MoveDone) for r in sim.results().values())


def test_the_queue_is_bounded_and_an_overflow_is_reported() -> None:
    sim = SimRadio(config(queue_limit=2))
    sim.start()
    for cycle in range(1, 7):
        sim.link.send_moves(cycle, {"g1": (1, 0)}, sim.now)
    sim.run_until_idle()
    results = sim.results()
    failed = [c for c in range(1, 7) if isinstance(results[("g1", c)], MoveFailed)]
    assert failed and all("queue-full" in results[("g1", c)].reason for c in failed)  # type: ignore[union-attr]
    done = [c for c in range(1, 7) if isinstance(results[("g1", c)], MoveDone)]
    assert grid_model(sim, "g1").model.moves_executed == len(done)


def test_one_transmission_in_flight_per_robot() -> None:
    sim = SimRadio(config())
    sim.start()
    for cycle in range(1, 4):
        sim.link.send_moves(cycle, {"g1": (1, 0), "fb": (1, 0)}, sim.now)
    frames = sim.link.take_outgoing()
    assert len(frames) == 2  # one per robot, the rest waits in the queues
    assert len({f.frame_id for f in frames}) == 2  # type: ignore[union-attr]
    assert all(1 <= f.frame_id <= 255 for f in frames)  # type: ignore[union-attr]


def test_unknown_robots_and_stray_statuses_do_not_crash() -> None:
    sim = SimRadio(config())
    sim.start()
    sim.link.send_moves(1, {"nobody": (1, 0)}, sim.now)
    sim.link.receive(TXStatus(200, 0), sim.now)
    sim.run_until_idle()
    assert isinstance(sim.results()[("nobody", 1)], MoveFailed)
    assert sim.link.stray_frames == 1


def test_a_firebird_echo_stands_in_for_a_lost_status() -> None:
    # loss drops frames to the host; a status lost beside an echo that arrives is no failure.
    sim = SimRadio(config(max_attempts=12), Faults(loss=0.25, seed=11, split_replies=0.0))
    sim.start()
    sim.play(12)
    results = sim.results()
    fb = [results[("fb", c)] for c in range(13)]
    assert all(isinstance(r, MoveDone | MoveFailed) for r in fb)
    failed = [r for r in fb if isinstance(r, MoveFailed)]
    assert all("timing" in r.reason for r in failed)
    assert len(failed) < len(fb) // 2


def test_a_firebird_move_with_a_late_stop_is_reported_failed() -> None:
    sim = SimRadio(config(), Faults(latency_s=0.05))  # each hop 50 ms: acks come too late
    sim.start()
    sim.play(1, [(0, 1)])  # turn, stop, drive, stop: the drive is timed after the turn's ack
    result = sim.results()[("fb", 1)]
    assert isinstance(result, MoveFailed) and "late" in result.reason


def test_a_rebooted_grid_robot_gets_its_start_again_and_the_game_goes_on() -> None:
    """... at its last confirmed cell and with the role the game gave it since, not its
    start role (g1 started an escapee and was caught into the chain at cycle 3)."""
    sim = SimRadio(config(), Faults(grid_move_s=0.05))
    sim.start()
    sim.play(2)
    sim.link.send_moves(3, {"g1": (1, 0)}, sim.now, {"g1": "chain"})
    sim.step()
    sim.step()
    sim.net.reboot("g1", sim.now)  # while move 3 is under way
    sim.run_until_idle()
    sim.link.send_moves(4, {"g1": (0, 1)}, sim.now)
    sim.run_until_idle()
    results = sim.results()
    assert isinstance(results[("g1", 3)], MoveFailed)
    assert "restarted" in results[("g1", 3)].reason
    done = results[("g1", 4)]
    assert isinstance(done, MoveDone)
    model = grid_model(sim, "g1").model
    assert model.started and done.cell == (model.x, model.y)
    assert model.role == "chain"
    assert sim.link.health()["g1"].restarts == 1
    assert [
        e.cycle for e in sim.events if isinstance(e, MoveDone | MoveFailed) and e.robot == "g1"
    ].count(0) == 1  # the start again reports nothing


def test_a_gateway_resuming_a_game_starts_a_grid_robot_where_it_stands() -> None:
    """A new link (a restarted gateway) resumes g1, which had finished a move the old one
    never heard of: the start reports the cell g1 says, not the game's, and the next move
    goes from there; START instead would have put it back a cell in its own belief."""
    sim = SimRadio(config())
    sim.start()
    sim.play(1)  # every robot one cell on: g1 at (21, 20)
    again = SimRadio(config())
    again.net = sim.net  # the same robots, behind a new gateway
    again.now = sim.now
    again.link.start_game([("g1", 1, 20, 20, "chain")], again.now, resume=True)  # the game's
    again.run_until_idle()
    started = again.results()[("g1", 0)]
    assert isinstance(started, MoveDone) and started.cell == (21, 20)
    again.link.send_moves(2, {"g1": (0, 0)}, again.now)  # a stay: nothing sent, done at once
    again.link.send_moves(3, {"g1": (0, 1)}, again.now)
    again.run_until_idle()
    results = again.results()
    assert results[("g1", 2)] == MoveDone("g1", 2, (21, 20))
    assert results[("g1", 3)] == MoveDone("g1", 3, (21, 21))
    model = grid_model(again, "g1").model
    assert (model.x, model.y, model.role) == (21, 21, "chain")
    assert grid_model(again, "g1").stands == (21, 21)  # where it really is, too


class FirmwareBeforeResume(GridRobot):
    """Our firmware as it was before RESUME: a message it does not know is ignored."""

    def handle(self, message: GridMessage) -> tuple[list[GridMessage], bool]:
        if isinstance(message, GridResume):
            return [], False
        return super().handle(message)


def test_firmware_that_ignores_resume_gets_the_start_instead() -> None:
    sim = SimRadio(config())
    robot = grid_model(sim, "g1")
    robot.model = FirmwareBeforeResume()
    sim.link.start_game([("g1", 1, 20, 20, "chain")], sim.now, resume=True)
    sim.run_until_idle()
    started = sim.results()[("g1", 0)]
    assert isinstance(started, MoveDone) and started.cell == (20, 20)
    assert robot.model.started and robot.model.role == "chain"
    sent = [decode_grid(frame.data) for _, frame in sim.sent if hasattr(frame, "data")]
    assert [type(m).__name__ for m in sent] == ["GridResume", "GridResume", "GridStart"]


def test_a_resume_whose_answer_was_lost_is_sent_again_before_any_start() -> None:
    link = RadioLink(config())
    link.start_game([("g1", 1, 20, 20, "chain")], 0.0, resume=True)
    sent = []
    for now in (0.0, 1.0):  # delivered; the first STARTED is lost on its way back
        (frame,) = link.take_outgoing()
        assert isinstance(frame, xbee.TX64Request)  # g1 has a 64-bit address only
        sent.append(type(decode_grid(frame.data)).__name__)
        link.receive(xbee.TXStatus(frame.frame_id, xbee.TX_SUCCESS), now)
        if now == 0.0:
            link.tick(0.5)  # past reply_timeout_s: no reply
            link.tick(0.9)  # past the backoff: sent again
    link.receive(rx_frame("g1", encode_grid(GridStarted(1, 21, 20))), 1.1)
    assert sent == ["GridResume", "GridResume"]  # no START put the robot back a cell
    (started,) = [e for e in link.take_events() if isinstance(e, MoveDone | MoveFailed)]
    assert started == MoveDone("g1", 0, (21, 20))


def test_a_bad_move_is_reported_failed_not_raised() -> None:
    sim = SimRadio(config())
    sim.start()
    sim.link.send_moves(1, {"g1": (2, 0), "fb": (0, -3)}, sim.now)
    sim.run_until_idle()
    results = sim.results()
    assert "bad move" in results[("g1", 1)].reason  # type: ignore[union-attr]
    assert "bad move" in results[("fb", 1)].reason  # type: ignore[union-attr]


actions = st.lists(
    st.one_of(
        st.tuples(st.just("moves"), st.sampled_from(TOUR)),
        st.tuples(st.just("status"), st.integers(0, 255), st.sampled_from([0, 1, 2, 3, 0x21])),
        st.tuples(st.just("rx"), st.sampled_from(["fb", "g1", "g2", "x"]), st.binary(max_size=12)),
        st.tuples(st.just("done"), st.sampled_from(["g1", "g2"]), st.integers(0, 6)),
        st.tuples(st.just("started"), st.sampled_from(["g1", "g2"]), st.integers(0, 20)),
        st.tuples(st.just("reset"), st.sampled_from([0, 1, 2, 6])),
        st.tuples(st.just("port"), st.booleans()),
        st.tuples(st.just("tick"), st.floats(0, 0.5)),
    ),
    max_size=60,
)


def rx_frame(name: str, data: bytes) -> xbee.AnyFrame:
    cfg = config()
    robot = next((r for r in cfg.robots if r.name == name), None)
    if robot is not None and robot.address16 is not None:
        return xbee.RX16Packet(robot.address16, data)
    return xbee.RX64Packet(robot.address64 if robot and robot.address64 else 99, data)


@settings(max_examples=150, deadline=None)
@given(actions, st.booleans())
def test_whatever_the_radio_says_every_job_ends_exactly_once(
    script: list[tuple[Any, ...]], resume: bool
) -> None:
    link = RadioLink(config(job_timeout_s=1.0, max_attempts=3))
    now, cycle, events = 0.0, 0, []
    link.start_game(STARTS, now, resume)  # resumed: a RESUME, then maybe its START
    for action in script:
        kind = action[0]
        if kind == "moves":
            cycle += 1
            link.send_moves(cycle, {name: action[1] for name, *_ in STARTS}, now)
        elif kind == "status":
            link.receive(xbee.TXStatus(action[1], action[2]), now)
        elif kind == "rx":
            link.receive(rx_frame(action[1], action[2]), now)
        elif kind == "done":
            robot_id = 1 if action[1] == "g1" else 2
            reply = encode_grid(GridDone(robot_id, action[2], 5, 5))
            link.receive(rx_frame(action[1], reply), now)
        elif kind == "started":
            robot_id = 1 if action[1] == "g1" else 2
            reply = encode_grid(GridStarted(robot_id, action[2], 5))
            link.receive(rx_frame(action[1], reply), now)
        elif kind == "reset":
            link.receive(ModemStatus(action[1]), now)
        elif kind == "port":
            link.set_port_up(action[1], now)
        else:
            now += action[1]
            link.tick(now)
        link.take_outgoing()
        events += link.take_events()
    link.set_port_up(True, now)
    for _ in range(400):
        if link.idle():
            break
        now += 0.25
        link.tick(now)
        link.take_outgoing()
    events += link.take_events()
    assert link.idle()
    ends = Counter((e.robot, e.cycle) for e in events if isinstance(e, MoveDone | MoveFailed))
    queued_out = cycle + 1
    assert set(ends.values()) <= {1}
    assert len(ends) == len(STARTS) * queued_out
