"""The gateway's checks against a late camera, and its drain at game over, on a simulated clock.

`run_bridge` runs in the test's own thread against the emulated radio (`RadioNetwork`, three
grid robots) through a serial port whose every read is 5 ms of simulated time. The camera
films the robots' true poses every `period` and its frames arrive `latency` later, stamped
with the time they were taken (on the camera's own clock, which starts elsewhere): a camera
on a loaded machine, whose frames come late (and came quickly before the game). The coordinator is the test: it sends the
start, each next goal once a cycle is reported, then game over. Deterministic and quick:
no process, no thread, no sleep.

What a user expects: a frame taken before a robot's move ended never passes for one of it at
rest (no corrective move for a robot on its cell), and after game over the gateway finishes
only once the camera has seen every robot at rest on its game cell after its last move,
however late its frames come (or `drain_s` passed: the strays line says so).
"""

from __future__ import annotations

import queue
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import pytest
from test_gateway_zenoh import GAME, ROBOTS, game_start
from test_strays import CELLS, GOALS, seen

from chaincatch.gateway.bridge import BridgeSettings, run_bridge
from chaincatch.gateway.emulator import Faults, RadioNetwork, VirtualGrid
from chaincatch.gateway.gateway import Gateway
from chaincatch.gateway.port import ReopeningPort
from chaincatch.gateway.strays import CameraView, LoopSettings
from chaincatch.gateway.truth import true_poses
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    CycleGoal,
    GameOverMsg,
    MovesReport,
    ObservedPoses,
    decode,
    encode,
)
from chaincatch.protocol.transport import Inbox, MemoryBus, MemoryTransport, Received


def test_a_frame_that_comes_late_is_known_for_the_old_frame_it_is() -> None:
    view = CameraView(frozenset({"a"}), LoopSettings(lag_s=0.1))
    view.on_frame(ObservedPoses(GAME, 1, 50.0, {"a": seen(2.5, 3.5)}), now=10.02)  # quick
    view.on_frame(ObservedPoses(GAME, 2, 50.5, {"a": seen(2.5, 3.5)}), now=11.0)  # 0.48 s late
    assert view.at_rest("a", since=10.45) is None  # taken 0.07 s after the move: not at rest
    assert view.at_rest("a", since=10.4) is not None
    view.on_frame(ObservedPoses(GAME, 1, 0.5, {"a": seen(2.5, 3.5)}), now=20.0)  # restarted
    assert view.at_rest("a", since=19.85) is not None  # its clock learnt afresh


def test_a_synthetic_frame_is_stamped_with_when_its_poses_were_taken(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Poses that waited in the camera's inbox, then a frame drawn 2 s later: the frame is
    of the moment the radio took them, on the camera's clock."""
    pytest.importorskip("cv2")
    from chaincatch.camera import live, sources
    from chaincatch.camera.synthetic import CLEAN

    clock = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])  # the source's clock
    source = sources.SyntheticSource(4, 4, {"a": 4}, CLEAN, seed=0, fps=10)
    source.feed(ObservedPoses(GAME, 1, 5.0, {"a": seen(1.5, 1.5)}))  # came at once
    clock[0] = 101.0
    source.feed(ObservedPoses(GAME, 2, 5.5, {"a": seen(1.5, 2.5)}))  # waited 0.5 s
    clock[0] = 103.0
    assert source.read() is not None
    assert source.taken_at == pytest.approx(100.5, abs=0.01)  # (0.1 % of clock drift)
    assert live.taken_at(source, now=103.0) == source.taken_at  # the time it publishes


TICK_S = 0.005  # one read of the port: as long as a real read waits for its first byte
LIMIT_S = 60.0  # simulated seconds: a loop that has not ended by then is a failure
CAMERA_CLOCK = 1000.0  # the camera's clock is not the gateway's
QUICK_S = 0.02  # how late a frame comes on an idle machine
START_S = 0.5  # the game starts once the camera's first frames have come
LOAD_S = 1.5  # from then on the camera's frames come late
THINK_S = 0.3  # between a cycle's report and the next goal


@dataclass
class LateCamera:
    """Frames of the true poses every `period`: at first each comes at once (the machine is
    idle), from `LOAD_S` on each `latency` after it was taken (loaded), in order."""

    network: RadioNetwork
    lens: MemoryTransport
    period: float
    latency: float
    frames: int = 0
    next_at: float = 0.0
    in_flight: deque[tuple[float, ObservedPoses]] = field(default_factory=deque)
    pause_after_over: float = 0.0  # no frame taken for this long after game over

    def tick(self, now: float, over_at: float | None) -> None:
        paused = over_at is not None and now < over_at + self.pause_after_over
        if now >= self.next_at and not paused:
            self.next_at, self.frames = now + self.period, self.frames + 1
            robots = true_poses(self.network, GAME, self.frames, now, 0.0).robots
            taken = ObservedPoses(GAME, self.frames, CAMERA_CLOCK + now, robots)
            late = self.latency if now >= LOAD_S else QUICK_S
            comes = max(now + late, self.in_flight[-1][0] if self.in_flight else 0.0)
            self.in_flight.append((comes, taken))
        while self.in_flight and self.in_flight[0][0] <= now:
            self.lens.publish(keys.camera_poses(GAME), encode(self.in_flight.popleft()[1]))


@dataclass
class Coordinator:
    """The start, then each goal once the cycle before it is reported, then game over."""

    transport: MemoryTransport
    goals: list[tuple[tuple[int, int], ...]]
    on_last: Any = None  # called with the network once the last cycle is reported
    reports: Inbox = field(default_factory=queue.SimpleQueue)
    seen: list[MovesReport] = field(default_factory=list)
    over_at: float | None = None
    started: bool = False
    next: tuple[float, str, bytes] | None = None  # what goes out next, when, where

    def __post_init__(self) -> None:
        self.transport.subscribe(keys.gateway_done(GAME), self.reports)

    def tick(self, now: float, network: RadioNetwork) -> None:
        if not self.started and now >= START_S:  # the camera has been filming for a while
            self.started = True
            start = game_start(list(CELLS), 20, 20, prefix="robot-")
            self.transport.publish(keys.start(GAME), encode(start))
        if self.next is not None and now >= self.next[0]:
            _, key, payload = self.next
            self.next = None
            self.transport.publish(key, payload)
        while not self.reports.empty():
            event = self.reports.get()
            if isinstance(event, Received):
                self.on_report(decode(MovesReport, event.payload, GAME), now, network)

    def on_report(self, report: MovesReport, now: float, network: RadioNetwork) -> None:
        if report.cycle != len(self.seen):
            return  # a report said again
        self.seen.append(report)
        if report.cycle < len(self.goals):  # the agents think a while
            goal = CycleGoal(GAME, report.cycle + 1, self.goals[report.cycle])
            self.next = (now + THINK_S, keys.gateway_goal(GAME), encode(goal))
        elif self.over_at is None:
            if self.on_last is not None:
                self.on_last(network)
            self.over_at = now
            over = GameOverMsg(GAME, report.cycle, {}, False)
            self.transport.publish(keys.events(GAME), encode(over))


@dataclass
class World:
    """The simulated clock, advanced by the port's reads; the camera and the coordinator."""

    network: RadioNetwork
    camera: LateCamera
    coordinator: Coordinator
    now: float = 0.0

    def __call__(self) -> float:
        return self.now

    def advance(self) -> None:
        self.now += TICK_S
        if self.now > LIMIT_S:
            raise AssertionError(f"the gateway has not finished in {LIMIT_S:g} s of the game")
        self.camera.tick(self.now, self.coordinator.over_at)
        self.coordinator.tick(self.now, self.network)


class SimulatedSerial:
    """The emulated radio as a serial port on the world's clock."""

    in_waiting = 1

    def __init__(self, world: World) -> None:
        self.world = world

    def read(self, size: int = 1) -> bytes:
        self.world.advance()
        return self.world.network.to_host(self.world.now)

    def write(self, data: bytes) -> int:
        self.world.network.from_host(data, self.world.now)
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


@dataclass
class Played:
    world: World
    strays: str  # the gateway's last line

    def stands(self) -> list[tuple[int, int] | None]:
        robots = [self.world.network.robots[f"robot-{i}"] for i in range(3)]
        return [r.stands if isinstance(r, VirtualGrid) else None for r in robots]


def play(
    capsys: pytest.CaptureFixture[str],
    settings: LoopSettings,
    latency: float,
    period: float = 0.05,
    drain_s: float = 10.0,
    on_last: Any = None,
    pause_after_over: float = 0.0,
) -> Played:
    """The three goals of tests/test_strays.py, then game over, filmed by a late camera."""
    bus = MemoryBus()
    network = RadioNetwork(ROBOTS, Faults(grid_move_s=0.05), baud=115200)
    with bus.transport() as transport, bus.transport() as coordinator, bus.transport() as lens:
        world = World(
            network,
            LateCamera(network, lens, period, latency, pause_after_over=pause_after_over),
            Coordinator(coordinator, list(GOALS), on_last),
        )
        port = ReopeningPort("simulated", 115200, opener=lambda *_, **__: SimulatedSerial(world))
        port.open_strict()
        with Gateway(port, ROBOTS, clock=world) as gw:
            inbox: Inbox = queue.SimpleQueue()
            bridge = BridgeSettings(GAME, join_timeout=10, drain_s=drain_s, loop=settings)
            assert run_bridge(transport, inbox, gw, bridge, clock=world) == 0
    lines = capsys.readouterr().err.splitlines()
    assert [r.failed for r in world.coordinator.seen] == [()] * (len(GOALS) + 1)
    return Played(world, lines[-1])


@pytest.mark.parametrize("latency", [0.0, 0.4, 1.2])
def test_a_late_camera_never_moves_a_robot_that_is_on_its_cell(
    capsys: pytest.CaptureFixture[str], latency: float
) -> None:
    """Frames that arrive up to twelve times the camera's lag after they were taken: a frame
    taken before a move ended never passes for one of the robot at rest."""
    played = play(capsys, LoopSettings(lag_s=0.1, look_s=0.5, stale_s=2.0), latency)
    assert played.stands() == list(GOALS[-1])
    assert played.strays.startswith("strays: 0 found off their cell, 0 corrective"), played.strays


def bumped(network: RadioNetwork) -> None:
    """Robot 0 is pushed two cells aside once its last move is done (its firmware does not
    know): only the camera can see it, and only the drain can bring it back."""
    robot = network.robots["robot-0"]
    assert isinstance(robot, VirtualGrid) and robot.stands is not None
    robot.stands = (robot.stands[0], robot.stands[1] + 2)


@pytest.mark.parametrize("latency", [0.0, 0.4, 1.2])
def test_after_game_over_the_gateway_finishes_once_the_camera_saw_every_robot_on_its_cell(
    capsys: pytest.CaptureFixture[str], latency: float
) -> None:
    played = play(capsys, LoopSettings(lag_s=0.1, look_s=0.5, stale_s=2.0), latency, on_last=bumped)
    assert played.stands() == list(GOALS[-1])
    over_at = played.world.coordinator.over_at
    assert over_at is not None and played.world.now - over_at < 10.0  # not by drain_s
    assert played.strays.startswith("strays: 1 found off their cell, 2 corrective"), played.strays
    assert "not seen" not in played.strays


def test_the_drain_waits_for_a_camera_that_stopped_a_while(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """No frame for 2 s after game over, the camera taken for stopped after 0.5 s: the
    drain waits for it (on a loaded machine a camera is slow, not gone)."""
    settings = LoopSettings(lag_s=0.1, look_s=0.5, stale_s=0.5)
    played = play(capsys, settings, 0.1, on_last=bumped, pause_after_over=2.0)
    assert played.stands() == list(GOALS[-1])
    assert played.strays.startswith("strays: 1 found off their cell, 2 corrective"), played.strays


def test_a_drain_that_ends_before_the_camera_saw_the_robots_says_so(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Frames 3 s late and a drain of 1 s: the robots are not seen at rest after game over."""
    played = play(capsys, LoopSettings(lag_s=0.1, look_s=5, stale_s=5), 3.0, drain_s=1.0)
    over_at = played.world.coordinator.over_at
    assert over_at is not None and played.world.now - over_at >= 1.0
    assert played.strays.endswith(
        "3 not seen at rest on their cell after their last move "
        "['robot-0', 'robot-1', 'robot-2'] (the drain's 1 s passed)"
    ), played.strays


def test_a_stray_is_driven_round_a_robot_in_its_way_not_through_it(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Robot 2 is pushed from its last cell (8, 8) to (4, 8), robot 1 on (5, 8) between: the
    straight way back goes through robot 1; the corrective moves go round it, inside the
    walls, and robot 2 ends on its cell."""
    trail: list[tuple[int, int] | None] = []  # robot 2's cells from the push on
    receive = VirtualGrid.receive

    def followed(robot: VirtualGrid, data: bytes, at: float) -> list[tuple[float, bytes]]:
        answer = receive(robot, data, at)
        if trail and robot.config.name == "robot-2":
            trail.append(robot.stands)
        return answer

    def pushed(network: RadioNetwork) -> None:
        robot = network.robots["robot-2"]
        assert isinstance(robot, VirtualGrid) and robot.stands == (8, 8)
        robot.stands = (4, 8)
        trail.append(robot.stands)

    monkeypatch.setattr(VirtualGrid, "receive", followed)
    played = play(capsys, LoopSettings(lag_s=0.1, look_s=0.5, stale_s=2.0), 0.1, on_last=pushed)
    assert played.stands() == list(GOALS[-1])
    assert trail[0] == (4, 8) and trail[-1] == (8, 8), trail
    assert (5, 8) not in trail, trail  # never onto robot 1's cell
    assert all(0 < x < 9 and 0 < y < 9 for x, y in filter(None, trail))  # inside the walls
    assert played.strays.startswith("strays: 2 found off their cell, 4 corrective"), played.strays
