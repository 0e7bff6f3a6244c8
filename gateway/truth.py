"""The emulated robots' true poses on Zenoh: what a synthetic camera would film.

`true_poses` is the pure part: every emulated robot's real pose as an `ObservedPoses` (seen,
confidence 1), in the camera's convention (x and y in cells, cell (cx, cy) covering
cx <= x < cx + 1: a robot on its cell's centre stands at (cx + 0.5, cy + 0.5); the heading
in degrees counter-clockwise from +x). A robot not yet put down is not seen.

`TruthFeed` is the emulator loop's `Watcher`: it publishes them on `emulator/truth` every
`every_s` and as soon as a transmission reached a robot. It also puts the stock Fire Birds
down on their cells from the coordinator's `GameStart` (their firmware has no start packet:
a lab places them by hand); grid robots are put down by their first START, as before.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from chaincatch.gateway.radio_network import RadioNetwork, VirtualFirebird, VirtualGrid
from chaincatch.gateway.simavr_robot import FirmwareGrid
from chaincatch.protocol import keys
from chaincatch.protocol.messages import (
    GameStart,
    MessageRejected,
    ObservedPoses,
    RobotPose,
    decode,
    encode,
)
from chaincatch.protocol.transport import Inbox, Received, Transport, next_event

log = logging.getLogger("chaincatch.emulator")

CENTRE = 0.5  # the emulator's cells are centred on whole numbers, the camera's on halves
ASK_TIMEOUT_S = 0.2  # asking for the start blocks the radio's loop at most this long


def true_pose(robot: object, now: float) -> RobotPose:
    """Where `robot` really is at `now` (unseen until it is put down)."""
    if isinstance(robot, VirtualFirebird):
        if not robot.placed:
            return RobotPose(False)
        x, y, heading = robot.pose_at(now)
        return RobotPose(True, x + CENTRE, y + CENTRE, heading, 1.0)
    if isinstance(robot, FirmwareGrid):  # its body in simavr, as the simulator last said
        pose = robot.robot.pose
        if not robot.placed or pose is None:
            return RobotPose(False)
        x, y = pose.x_mm / robot.cell_mm + CENTRE, pose.y_mm / robot.cell_mm + CENTRE
        return RobotPose(True, x, y, pose.theta_deg % 360.0, 1.0)
    stands = getattr(robot, "stands", None)  # a grid robot: the cell it stands on
    if stands is None:
        return RobotPose(False)
    heading = 45.0 * robot.model.heading if isinstance(robot, VirtualGrid) else 0.0
    return RobotPose(True, stands[0] + CENTRE, stands[1] + CENTRE, heading, 1.0)


def true_poses(
    network: RadioNetwork, game: str, frame: int, now: float, time_s: float
) -> ObservedPoses:
    """Every robot's true pose at `now` (the radio loop's clock), as frame `frame` taken
    `time_s` seconds after the first."""
    robots = {name: true_pose(robot, now) for name, robot in network.robots.items()}
    return ObservedPoses(game, frame, time_s, robots)


def place_firebirds(network: RadioNetwork, start: GameStart) -> int:
    """Put every Fire Bird of the game not yet down on its cell; how many were put."""
    placed = 0
    for name, (x, y) in zip(start.names, start.positions, strict=True):
        robot = network.robots.get(name)
        if isinstance(robot, VirtualFirebird) and not robot.placed:
            robot.place(x, y)
            placed += 1
    return placed


@dataclass
class TruthFeed:
    """Publishes the true poses of `network`'s robots for game `game` (a `Watcher`)."""

    network: RadioNetwork
    transport: Transport
    game: str
    inbox: Inbox
    every_s: float = 0.2
    ask_every_s: float = 1.0
    frame: int = 0
    started_at: float | None = None
    sent_at: float = float("-inf")
    asked_at: float = float("-inf")
    delivered: int = -1
    have_start: bool = False
    filming: bool = False  # a robot is down: there is something to film

    def __post_init__(self) -> None:
        self.transport.subscribe(keys.start(self.game), self.inbox)

    def tick(self, now: float) -> None:
        self._take_starts(now)
        if not self.filming:  # no robot is down yet: nothing a camera could film
            self.filming = any(true_pose(r, now).seen for r in self.network.robots.values())
            if not self.filming:
                return
        moved = self.network.stats.delivered != self.delivered
        if moved or now - self.sent_at >= self.every_s:
            self.delivered, self.sent_at = self.network.stats.delivered, now
            if self.started_at is None:  # a camera's time runs from its first frame
                self.started_at = now
            self.frame += 1
            poses = true_poses(self.network, self.game, self.frame, now, now - self.started_at)
            self.transport.publish(keys.emulator_truth(self.game), encode(poses))

    def _take_starts(self, now: float) -> None:
        while (event := next_event(self.inbox, 0)) is not None:
            if isinstance(event, Received):
                self._on_start(event.payload)
        if not self.have_start and now - self.asked_at >= self.ask_every_s:
            self.asked_at = now
            for raw in self.transport.ask(keys.start(self.game), b"", ASK_TIMEOUT_S):
                self._on_start(raw)

    def _on_start(self, raw: bytes) -> None:
        try:
            start = decode(GameStart, raw, self.game)
        except MessageRejected as exc:
            log.warning("emulated radio: a start it cannot read (%s)", exc)
            return
        self.have_start = True
        placed = place_firebirds(self.network, start)
        if placed:
            log.info("emulated radio: %d Fire Bird(s) put down on their start cells", placed)
