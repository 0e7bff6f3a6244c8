"""Strays brought back: the pure core (gateway/strays.py), the Fire Bird's corrective move,
the emulator's drift and truth, and the gateway's loop against an emulated radio with a
camera that films the emulated robots (faults included: no robot in a frame, a marker
missing, a camera that stops)."""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from process_cases import wait_for
from test_gateway_zenoh import GAME, ROBOTS, game_start, next_report

from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.hardware import BarrierStats, HardwareSettings
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.coordinator.trace import TraceWriter, observed_entry
from chaincatch.gateway.bridge import BridgeSettings, run_bridge
from chaincatch.gateway.config import RobotConfig
from chaincatch.gateway.drivers import Calibration, firebird_goto
from chaincatch.gateway.emulator import (
    Emulator,
    Faults,
    RadioNetwork,
    TcpEndpoint,
    VirtualFirebird,
    VirtualGrid,
    miscalibrated,
)
from chaincatch.gateway.gateway import Gateway
from chaincatch.gateway.strays import (
    CameraView,
    LoopSettings,
    StrayBook,
    cells_off,
    firebird_plan,
    steps_toward,
)
from chaincatch.gateway.truth import TruthFeed, place_firebirds, true_poses
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CycleGoal,
    GameOverMsg,
    MovesReport,
    ObservedPoses,
    RobotPose,
    decode,
    encode,
)
from chaincatch.protocol.params import make_params
from chaincatch.protocol.transport import Inbox, MemoryBus, MemoryTransport, Stop

ROBOT_NAMES = frozenset({"robot-0", "robot-1", "robot-2"})

# --- the pure core -------------------------------------------------------------------------

cells = st.tuples(st.integers(0, 40), st.integers(0, 40))


@given(cells, cells)
def test_the_steps_toward_a_cell_are_one_cell_each_and_arrive(a: tuple[int, int],
                                                              b: tuple[int, int]) -> None:  # fmt: skip
    steps = steps_toward(a, b, limit=100)
    assert len(steps) == cells_off(a, b)
    assert all(max(abs(dx), abs(dy)) == 1 for dx, dy in steps)
    assert (a[0] + sum(s[0] for s in steps), a[1] + sum(s[1] for s in steps)) == b
    assert len(steps_toward(a, b, limit=2)) == min(2, cells_off(a, b))


def test_a_stray_gets_its_moves_and_is_reported_once_it_stays_off_too_long() -> None:
    book = StrayBook(LoopSettings(give_up=2, max_corrections=2))
    assert book.check("a", (3, 3), (3, 3), "the camera").steps == ()
    for _ in range(2):
        verdict = book.check("a", (6, 3), (3, 3), "the camera")
        assert verdict.steps == ((-1, 0), (-1, 0)) and verdict.failure is None
    failure = book.check("a", (6, 3), (3, 3), "the camera").failure
    assert failure is not None and "(6, 3)" in failure and "(3, 3)" in failure
    assert "the camera" in failure and "3 cell(s)" in failure
    assert book.check("a", (3, 3), (3, 3), "the camera") == book.check("b", (1, 1), (1, 1), "x")
    assert book.off["a"] == 0 and book.strays["a"] == 3


def test_a_robot_that_drifts_a_cell_afresh_every_move_is_brought_back_not_reported() -> None:
    book = StrayBook(LoopSettings(give_up=1))
    for stands in ((4, 3), (3, 4), (2, 3), (4, 4)):  # a cell off, somewhere new each check
        verdict = book.check("a", stands, (3, 3), "the camera")
        assert len(verdict.steps) == 1 and verdict.failure is None
    assert book.check("a", (4, 4), (3, 3), "the camera").failure is not None  # it stayed


def frame(robots: dict[str, RobotPose], number: int = 1) -> ObservedPoses:
    return ObservedPoses(GAME, number, number / 30, robots)


def seen(x: float, y: float) -> RobotPose:
    return RobotPose(True, x, y, 0.0, 1.0)


def test_the_camera_sees_robots_at_rest_only_after_their_move_and_its_lag() -> None:
    view = CameraView(frozenset({"a"}), LoopSettings(lag_s=0.1))
    assert view.on_frame(frame({"a": seen(2.5, 3.5)}), now=1.0) == []
    assert view.watching
    assert view.at_rest("a", since=0.95) is None  # the frame may show it still moving
    sighting = view.at_rest("a", since=0.8)
    assert sighting is not None and sighting.pose.cell == (2, 3)
    view.on_frame(frame({"a": RobotPose(True, 9.5, 9.5, 0.0, 0.2)}), now=2.0)  # unsure
    assert view.at_rest("a", since=0.8) == sighting


def test_a_frame_with_no_robot_is_one_warning_and_the_camera_is_not_used() -> None:
    view = CameraView(frozenset({"a", "b"}))
    view.on_frame(frame({"a": seen(1, 1), "b": seen(2, 2)}), now=0.0)
    warnings = view.on_frame(frame({"a": RobotPose(False), "b": RobotPose(False)}), now=1.5)
    assert len(warnings) == 1 and "sees none" in warnings[0]
    assert view.on_frame(frame({}, 3), now=1.6) == []  # said once
    assert not view.watching
    assert "again" in view.on_frame(frame({"a": seen(1, 1), "b": seen(2, 2)}), now=1.7)[0]
    assert view.watching


def test_a_marker_missing_is_one_warning_for_that_robot_and_the_others_are_still_seen() -> None:
    view = CameraView(frozenset({"a", "b"}), LoopSettings(stale_s=1.0))
    view.on_frame(frame({"a": seen(1, 1), "b": seen(2, 2)}), now=0.0)
    assert view.on_frame(frame({"a": seen(1, 1), "b": RobotPose(False)}), now=0.5) == []
    warnings = view.on_frame(frame({"a": seen(1, 1), "b": RobotPose(False)}), now=1.1)
    assert warnings == ["robot b is not seen by the camera: it is followed as without a camera"]
    assert view.lost_sight("b") and view.watching
    assert view.on_frame(frame({"a": seen(1, 1)}), now=1.2) == []  # said once
    view.on_frame(frame({"a": seen(1, 1), "b": seen(2, 2)}), now=1.3)
    assert not view.lost_sight("b")


def test_a_camera_that_stops_is_one_warning() -> None:
    view = CameraView(frozenset({"a"}), LoopSettings(stale_s=1.0))
    assert view.tick(now=5.0) == []  # never a camera: nothing to say
    view.on_frame(frame({"a": seen(1, 1)}), now=5.0)
    assert view.tick(now=5.5) == []
    warnings = view.tick(now=6.1)
    assert len(warnings) == 1 and "no frame for 1 s" in warnings[0]
    assert view.tick(now=9.0) == [] and not view.watching


# --- the Fire Bird's corrective move ---------------------------------------------------------

CALIBRATION = Calibration(cell_cm=3.0, speed_cm_s=60.0, turn_deg_s=720.0, settle_s=0.0)
FIREBIRD = RobotConfig("fb", "firebird", address16=1, calibration=CALIBRATION)


def driven(robot: VirtualFirebird, commands: list[tuple[float, bytes]]) -> VirtualFirebird:
    for at, command in commands:
        robot.receive(command, at)
    robot.advance(commands[-1][0] + 1.0 if commands else 0.0)
    return robot


@given(
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(0, 359.9),
)
def test_a_corrective_move_takes_a_firebird_to_the_point_on_a_grid_heading(
    dx: float, dy: float, heading: float
) -> None:
    plan = firebird_goto(dx, dy, heading, CALIBRATION)
    robot = VirtualFirebird(FIREBIRD, x=0.0, y=0.0)
    robot.heading_deg = heading
    driven(robot, [(c.at_s, c.command) for c in plan.commands])
    distance = math.hypot(dx, dy)
    if distance >= 0.05:  # a turn under 2° is not made: the robot may drive that far askew
        slack = distance * math.sin(math.radians(2.0)) + 1e-6
        assert math.hypot(robot.x - dx, robot.y - dy) < slack
    final = robot.heading_deg - 45.0 * plan.heading
    assert min(final % 360, -final % 360) < 2.0  # within the slack of a turn not made


def test_a_firebird_on_its_cell_facing_a_grid_heading_needs_nothing() -> None:
    on = RobotPose(True, 4.5, 4.5, 90.5, 1.0)
    assert firebird_plan(on, (4, 4), off=False, calibration=CALIBRATION, slack_deg=10) is None
    askew = replace(on, heading=110.0)
    turn = firebird_plan(askew, (4, 4), off=False, calibration=CALIBRATION, slack_deg=10)
    assert turn is not None and turn.heading == 2  # back to +y
    off = RobotPose(True, 5.7, 4.4, 90.0, 1.0)
    back = firebird_plan(off, (4, 4), off=True, calibration=CALIBRATION, slack_deg=10)
    assert back is not None and back.commands


def test_a_firebird_on_its_cell_but_near_its_edge_is_centred() -> None:
    near = RobotPose(True, 4.95, 4.5, 90.0, 1.0)  # 0.45 cell from the centre: the camera's
    plan = firebird_plan(near, (4, 4), False, CALIBRATION, slack_deg=10, edge=0.4)  # error
    assert plan is not None and plan.commands  # could have it over the edge: centred
    inside = replace(near, x=4.85)
    assert firebird_plan(inside, (4, 4), False, CALIBRATION, slack_deg=10, edge=0.4) is None


# --- the emulator's drift and truth ----------------------------------------------------------


def test_a_drifting_firebird_is_off_its_calibration_the_same_way_for_the_same_seed() -> None:
    faults = Faults(drift=(("", 0.2),), seed=4)
    truth = miscalibrated(FIREBIRD, faults)
    assert truth == miscalibrated(FIREBIRD, faults)
    for real, told in ((truth.speed_cm_s, 60.0), (truth.turn_deg_s, 720.0)):
        assert 0.1 <= abs(real / told - 1) <= 0.2
    assert miscalibrated(FIREBIRD, Faults()) == CALIBRATION
    assert miscalibrated(FIREBIRD, Faults(drift=(("other", 0.2),))) == CALIBRATION


def test_the_truth_is_every_robot_where_it_really_is_in_the_cameras_convention() -> None:
    config = replace(
        ROBOTS,
        robots=(*ROBOTS.robots, RobotConfig("fb", "firebird", address16=9)),
    )
    network = RadioNetwork(config, Faults(), baud=115200)
    poses = true_poses(network, GAME, 1, now=0.0, time_s=0.0)
    assert not any(p.seen for p in poses.robots.values())  # nobody put down yet
    start = game_start([(1, 2), (3, 4), (5, 6), (7, 8)], 20, 20, prefix="robot-")
    start = replace(start, names=(*start.names[:3], "fb"))
    assert place_firebirds(network, start) == 1
    grid = network.robots["robot-1"]
    assert isinstance(grid, VirtualGrid)
    grid.stands = (3, 4)
    poses = true_poses(network, GAME, 2, now=0.0, time_s=0.1)
    assert poses.robots["fb"] == RobotPose(True, 7.5, 8.5, 0.0, 1.0)
    assert poses.robots["robot-1"].cell == (3, 4) and poses.robots["robot-1"].seen
    assert not poses.robots["robot-0"].seen
    assert decode(ObservedPoses, encode(poses), GAME) == poses


# --- the gateway's loop, a camera filming the emulated robots ---------------------------------

Fault = Callable[[dict[str, RobotPose]], dict[str, RobotPose] | None]  # None: no frame


def perfect(robots: dict[str, RobotPose]) -> dict[str, RobotPose]:
    return robots


@dataclass
class Camera:
    """Frames of the emulated robots' true poses, every 20 ms, through `fault`."""

    network: RadioNetwork
    transport: MemoryTransport
    fault: Fault = perfect
    frames: int = 0

    def shoot(self, frames: int = 3) -> None:
        """Wait until `frames` more frames went out (what the test set up is filmed)."""
        until = self.frames + frames
        wait_for(lambda: self.frames >= until, f"{frames} more frames", 10, every=0.005)

    def run(self, stop: threading.Event) -> None:
        began = time.monotonic()  # a frame's time is when it was taken, on the camera's clock
        while not stop.wait(0.02):
            robots = self.fault(true_poses(self.network, GAME, 0, 0.0, 0.0).robots)
            if robots is not None:
                self.frames += 1
                taken = time.monotonic() - began
                poses = ObservedPoses(GAME, self.frames, taken, robots)
                self.transport.publish(keys.camera_poses(GAME), encode(poses))


@contextmanager
def filmed_game(
    settings: LoopSettings,
) -> Iterator[tuple[MemoryTransport, Inbox, RadioNetwork, Camera]]:
    """The bridge in a thread against an emulated radio, a camera filming its robots; the
    coordinator's end, its reports' inbox, the emulated robots and the camera."""
    bus, inbox = MemoryBus(), queue.SimpleQueue()  # type: ignore[var-annotated]
    network = RadioNetwork(ROBOTS, Faults(grid_move_s=0.02), baud=115200)
    stop = threading.Event()
    with (
        Emulator(network, TcpEndpoint(0)) as emulator,
        bus.transport() as transport,
        bus.transport() as coordinator,
        bus.transport() as lens,
    ):
        emulator.start_thread(60)
        camera = Camera(network, lens)
        filming = threading.Thread(target=camera.run, args=(stop,), daemon=True)
        filming.start()
        with Gateway.open(emulator.url, ROBOTS) as gw:
            bridge = threading.Thread(
                target=run_bridge,
                args=(transport, inbox, gw, BridgeSettings(GAME, join_timeout=20, loop=settings)),
            )
            bridge.start()
            reports: Inbox = queue.SimpleQueue()
            coordinator.subscribe(keys.gateway_done(GAME), reports)
            try:
                yield coordinator, reports, network, camera
            finally:
                inbox.put(Stop("test over"))
                bridge.join(20)
                stop.set()
                filming.join(5)
    assert not bridge.is_alive()


def stands(network: RadioNetwork, name: str) -> tuple[int, int] | None:
    robot = network.robots[name]
    assert isinstance(robot, VirtualGrid)
    return robot.stands


def bump(network: RadioNetwork, name: str, dx: int, dy: int) -> None:
    """The robot is pushed aside: it stands elsewhere, its firmware does not know."""
    robot = network.robots[name]
    assert isinstance(robot, VirtualGrid) and robot.stands is not None
    robot.stands = (robot.stands[0] + dx, robot.stands[1] + dy)


CELLS = ((2, 2), (5, 5), (8, 8))
GOALS = [((3, 2), (5, 6), (8, 8)), ((4, 2), (5, 7), (8, 8)), ((5, 2), (5, 8), (8, 8))]


def play_goal(
    coordinator: MemoryTransport, reports: Inbox, step: int, cells: tuple[tuple[int, int], ...]
) -> MovesReport:
    coordinator.publish(keys.gateway_goal(GAME), encode(CycleGoal(GAME, step, cells)))
    return next_report(reports, step)


def play_goals(coordinator: MemoryTransport, reports: Inbox, first: int = 1) -> list[MovesReport]:
    return [play_goal(coordinator, reports, step, cells) for step, cells in enumerate(GOALS, first)]


@pytest.mark.parametrize("step", [0, 12], ids=["from-the-start", "a-gateway-started-mid-game"])
def test_a_robot_pushed_off_its_cell_is_brought_back_before_its_next_move(step: int) -> None:
    with filmed_game(LoopSettings(lag_s=0.01)) as (coordinator, reports, network, camera):
        start = game_start(list(CELLS), 20, 20, prefix="robot-", step=step)
        coordinator.publish(keys.start(GAME), encode(start))
        next_report(reports, step)
        bump(network, "robot-0", 0, 2)  # two cells off: two corrective moves
        bump(network, "robot-2", -1, 0)
        camera.shoot()
        done = play_goals(coordinator, reports, step + 1)
    assert all(r.failed == () for r in done), done
    assert [stands(network, f"robot-{i}") for i in range(3)] == list(GOALS[-1])


def test_a_robot_that_cannot_be_brought_back_is_reported_with_where_it_is() -> None:
    def pinned(robots: dict[str, RobotPose]) -> dict[str, RobotPose]:
        return {**robots, "robot-1": seen(12.5, 12.5)}  # stuck there, whatever it is sent

    with filmed_game(LoopSettings(lag_s=0.01, give_up=1)) as (coordinator, reports, _, camera):
        camera.fault = pinned
        coordinator.publish(keys.start(GAME), encode(game_start(list(CELLS), 20, 20, "robot-")))
        next_report(reports, 0)
        camera.shoot()
        done = play_goals(coordinator, reports)
    assert done[0].failed == ()  # the first check: corrective moves, no report yet
    assert [name for name, _ in done[1].failed] == ["robot-1"]
    (reason,) = [reason for _, reason in done[1].failed]
    assert reason.startswith("stray: the camera has it on (12, 12)") and "(5, 6)" in reason


def blind(robots: dict[str, RobotPose]) -> dict[str, RobotPose]:
    return {name: RobotPose(False) for name in robots}


def without(name: str) -> Fault:
    return lambda robots: {**robots, name: RobotPose(False)}


def stopped(robots: dict[str, RobotPose]) -> None:
    return None


@pytest.mark.parametrize(
    ("fault", "warning"),
    [
        (blind, "the camera sees none of the 3 robot(s)"),
        (without("robot-1"), "robot robot-1 is not seen by the camera"),
        (stopped, "the camera sent no frame for 0.3 s"),
    ],
    ids=["a-frame-with-no-robot", "a-marker-missing", "a-camera-that-stops"],
)
def test_a_camera_that_fails_is_one_warning_and_the_game_goes_on(
    fault: Fault, warning: str, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, "chaincatch.gateway")
    settings = LoopSettings(lag_s=0.01, stale_s=0.3, look_s=0.5)
    with filmed_game(settings) as (coordinator, reports, network, camera):
        coordinator.publish(keys.start(GAME), encode(game_start(list(CELLS), 20, 20, "robot-")))
        next_report(reports, 0)
        camera.shoot()  # the camera sees them all, then fails
        camera.fault = fault
        done = play_goals(coordinator, reports)
    assert all(r.failed == () for r in done), done
    assert [stands(network, f"robot-{i}") for i in range(3)] == list(GOALS[-1])
    said = [r.getMessage() for r in caplog.records if warning in r.getMessage()]
    assert len(said) == 1, [r.getMessage() for r in caplog.records]


# --- what the coordinator makes of it ---------------------------------------------------------


def test_the_coordinator_counts_a_stray_not_brought_back_apart() -> None:
    stats = BarrierStats()
    reason = "stray: the camera has it on (12, 12), 7 cell(s) from its game cell (5, 6), ..."
    report = MovesReport(GAME, 4, (("robot-0", 1, 1),), (("robot-1", reason), ("robot-2", "x")))
    stats.record(4, report, HardwareSettings(robots=ROBOT_NAMES), 0.01)
    assert stats.strays == {"robot-1": 1, "robot-2": 0}
    assert stats.failed == {"robot-1": 1, "robot-2": 1}
    assert stats.line().endswith("strays not brought back {'robot-1': 1, 'robot-2': 0}")
    assert "strays" not in BarrierStats().line()


def test_a_trace_step_line_carries_the_observed_poses_only_when_there_were_some(
    tmp_path: Path,
) -> None:
    state = start_game(make_params(agents=2, width=8, height=8, seed=1))
    poses = frame({"robot-0": RobotPose(True, 2.25, 3.5, 90.04, 0.9), "b": RobotPose(False)}, 7)
    path = tmp_path / "t.jsonl"
    with TraceWriter(path) as trace:
        trace.header(state)
        trace.step(apply_cycle(state, state.positions.copy()))
        trace.observe(observed_entry(poses))
        trace.step(apply_cycle(state, state.positions.copy()))
        trace.step(apply_cycle(state, state.positions.copy()))
    lines = [json.loads(line) for line in path.read_text().splitlines()]
    assert [("observed" in line) for line in lines] == [False, False, True, False]
    assert lines[2]["observed"] == {
        "frame": 7,
        "time": round(7 / 30, 3),
        "robots": {"robot-0": [2.25, 3.5, 90.0]},
    }


def test_a_grid_robot_that_restarts_is_driven_back_to_its_game_cell_by_its_own_word() -> None:
    """No camera: the robot's STARTED and DONE say where it stands. It loses its start
    between two cycles; its next move fails ("may not have happened"), and it is driven to
    its game cell before a later move, or at game over."""
    with filmed_game(LoopSettings()) as (coordinator, reports, network, camera):
        camera.fault = stopped  # no camera at all
        coordinator.publish(keys.start(GAME), encode(game_start(list(CELLS), 20, 20, "robot-")))
        next_report(reports, 0)
        coordinator.publish(keys.gateway_goal(GAME), encode(CycleGoal(GAME, 1, GOALS[0])))
        next_report(reports, 1)
        robot = network.robots["robot-1"]
        assert isinstance(robot, VirtualGrid)
        robot.model.boot()  # power lost and back: it has no start any more
        later = [play_goal(coordinator, reports, step, GOALS[step - 1]) for step in (2, 3)]
        coordinator.publish(keys.events(GAME), encode(GameOverMsg(GAME, 3, {}, False)))
        wait_for(lambda: stands(network, "robot-1") == GOALS[-1][1], "robot-1 at its last goal", 10)
    assert [name for name, _ in later[0].failed] == ["robot-1"], later
    assert "may not have happened" in later[0].failed[0][1]
    assert [stands(network, f"robot-{i}") for i in range(3)] == list(GOALS[-1])


def test_the_truth_feed_films_once_robots_are_down_and_after_every_delivery() -> None:
    config = replace(ROBOTS, robots=(RobotConfig("fb", "firebird", address16=9),))
    network = RadioNetwork(config, Faults(), baud=115200)
    bus, inbox, seen_frames = MemoryBus(), queue.SimpleQueue(), queue.SimpleQueue()  # type: ignore[var-annotated]
    with bus.transport() as radio, bus.transport() as coordinator:
        coordinator.subscribe(keys.emulator_truth(GAME), seen_frames)
        feed = TruthFeed(network, radio, GAME, inbox, every_s=1.0)
        feed.tick(0.0)
        assert seen_frames.empty()  # nobody down: nothing to film
        start = replace(game_start([(6, 2)], 20, 20), names=("fb",))
        coordinator.publish(keys.start(GAME), encode(start))
        feed.tick(0.1)
        feed.tick(0.2)  # within every_s, nothing delivered: no new frame
        network.stats.delivered += 1
        feed.tick(0.3)  # a transmission reached a robot: filmed at once
        feed.tick(1.4)  # and every every_s
    frames = [decode(ObservedPoses, seen_frames.get().payload, GAME) for _ in range(3)]
    assert seen_frames.empty()
    assert [f.frame for f in frames] == [1, 2, 3]
    assert frames[0].robots["fb"] == RobotPose(True, 6.5, 2.5, 0.0, 1.0)
    assert [round(f.time, 3) for f in frames] == [0.0, 0.2, 1.3]  # from the first frame
