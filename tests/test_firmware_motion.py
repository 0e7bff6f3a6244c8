"""The firmware moves on its encoders: every one of the 8 moves from each of the 8 headings,
with each wheel's gain off by up to ±5 % and seeded slip, ends within a quarter of a cell of
the target cell's centre, facing within 10° of the move's heading (the true pose of the
simulated body, not what the firmware believes). Simulated time keeps to wall time, and a
hung program is reset by the watchdog and plays on."""

from __future__ import annotations

import math
import random
from collections.abc import Iterator

import pytest
from firmware_cases import Build, built_firmware, read_exactly
from process_cases import wait_for

from chaincatch.gateway.drivers import (
    HEADINGS,
    NO_ID,
    GridDone,
    GridHello,
    GridMove,
    GridResume,
    GridStart,
    GridStarted,
    encode_grid,
)
from chaincatch.gateway.simavr_robot import CELL_MM, Body, SimStats, SimulatedRobot

pytestmark = pytest.mark.process  # the firmware runs in simavr or as a host build: a process

GAIN_ERROR = 0.05


@pytest.fixture(scope="module")
def robot() -> Iterator[SimulatedRobot]:
    build: Build = built_firmware()
    sim = SimulatedRobot(
        build.elf, Body(slip=0.01, seed=5), fast=True, pose_every_ms=0, simulator=build.sim
    )
    assert len(read_exactly(sim, 4, 5.0)) == 4  # its boot HELLO
    yield sim
    assert sim.close() == 0, sim.errors


def one_move(
    robot: SimulatedRobot, heading: int, move: tuple[int, int], gains: tuple[float, float]
) -> tuple[float, float]:
    """From a reset, placed at the origin facing `heading`: the pose error after the move
    (mm from the target centre, degrees from the move's heading)."""
    robot.reset()
    assert len(read_exactly(robot, 4, 5.0)) == 4  # HELLO
    robot.place(0.0, 0.0, 45.0 * heading)
    robot.set_gains(*gains)
    start = encode_grid(GridStart(1, 100, 100, "escapee", heading))
    robot.write(start)
    assert read_exactly(robot, 8, 5.0) == encode_grid(GridStarted(1, 100, 100))
    dx, dy = move
    robot.write(encode_grid(GridMove(1, 1, dx, dy)))
    assert read_exactly(robot, 10, 10.0) == encode_grid(GridDone(1, 1, 100 + dx, 100 + dy))
    pose = robot.ask_pose()
    off_mm = math.hypot(pose.x_mm - dx * CELL_MM, pose.y_mm - dy * CELL_MM)
    facing = 45.0 * HEADINGS.index(move)
    off_deg = abs((pose.theta_deg - facing + 180.0) % 360.0 - 180.0)
    return off_mm, off_deg


def test_every_move_from_every_heading_lands_on_its_cell(robot: SimulatedRobot) -> None:
    rng = random.Random(24)
    errors = []
    for heading in range(8):
        for move in HEADINGS:
            gains = (
                1 + rng.uniform(-GAIN_ERROR, GAIN_ERROR),
                1 + rng.uniform(-GAIN_ERROR, GAIN_ERROR),
            )
            errors.append((heading, move, gains, *one_move(robot, heading, move, gains)))
    mm = [e[3] for e in errors]
    deg = [e[4] for e in errors]
    summary = (
        f"pose error over {len(errors)} moves: mean {sum(mm) / len(mm):.2f} mm, worst "
        f"{max(mm):.2f} mm (a cell is {CELL_MM} mm); heading mean {sum(deg) / len(deg):.2f}°, "
        f"worst {max(deg):.2f}°"
    )
    print(summary)
    bad = [e for e in errors if e[3] > CELL_MM / 4 or e[4] > 10.0]
    assert not bad, f"{summary}; off: {bad}"


def test_simulated_time_never_runs_ahead_of_wall_time() -> None:
    """Paced (not --fast), the robot's clock is the wall's: the gateway's timeouts mean
    what they mean with a real robot. (Behind it is allowed: a loaded machine may lag.)"""
    build = built_firmware()
    sim = SimulatedRobot(build.elf, Body(), pose_every_ms=0, simulator=build.sim)
    try:
        assert len(read_exactly(sim, 4, 5.0)) == 4
        sim.write(encode_grid(GridStart(1, 10, 10, "chain", 0)))
        assert read_exactly(sim, 8, 5.0) == encode_grid(GridStarted(1, 10, 10))
        sim.write(encode_grid(GridMove(1, 1, -1, 0)))  # a half turn and a cell: ~1.5 s
        assert read_exactly(sim, 10, 10.0) == encode_grid(GridDone(1, 1, 9, 10))
        stats = sim.ask_stats()
        assert 0.3 < stats.sim_s <= stats.wall_s + 0.05, stats
    finally:
        sim.close()


WATCHDOG_MS = 250  # main.c: wdt_enable(WDTO_250MS)


def test_a_hung_firmware_is_reset_by_its_watchdog_says_hello_and_plays_on() -> None:
    """The simulator stops the program in an endless loop with its interrupts off (the
    firmware is not built for it): within the watchdog's period the MCU resets, the robot
    says HELLO with the id it had, takes a RESUME and moves again."""
    build = built_firmware()
    sim = SimulatedRobot(build.elf, Body(), fast=True, pose_every_ms=0, simulator=build.sim)
    try:
        assert read_exactly(sim, 4, 5.0) == encode_grid(GridHello(NO_ID))
        sim.write(encode_grid(GridStart(3, 10, 10, "chain", 0)))
        assert read_exactly(sim, 8, 5.0) == encode_grid(GridStarted(3, 10, 10))
        sim.hang()
        assert read_exactly(sim, 4, 5.0) == encode_grid(GridHello(3)), sim.other
        # the reset's line comes on the side channel, which may lag the UART
        wait_for(lambda: sim.resets, lambda: f"the watchdog's reset ({sim.other})", 5.0, every=0.01)
        assert sim.hung_at_ms is not None and len(sim.resets) == 1, (sim.resets, sim.other)
        kind, at_ms = sim.resets[0]
        assert kind == "watchdog"
        assert 0 < at_ms - sim.hung_at_ms <= WATCHDOG_MS * 1.1, (sim.hung_at_ms, at_ms)
        sim.write(encode_grid(GridResume(3, 10, 10, "chain", 0)))
        assert read_exactly(sim, 8, 5.0) == encode_grid(GridStarted(3, 10, 10))
        sim.write(encode_grid(GridMove(3, 1, 1, 0)))
        assert read_exactly(sim, 10, 10.0) == encode_grid(GridDone(3, 1, 11, 10))
    finally:
        sim.close()


def idle_between(before: SimStats, after: SimStats) -> float:
    """The fraction of simulated time the MCU slept between two reports."""
    slept = after.idle * after.sim_s - before.idle * before.sim_s
    return slept / (after.sim_s - before.sim_s)


def test_at_rest_the_mcu_sleeps_but_to_feed_its_watchdog() -> None:
    """With nothing to do, the loop wakes only for the slow rest tick (which feeds the
    watchdog): the MCU sleeps more than 99.9 % of the time, and still does not reset."""
    build = built_firmware()
    sim = SimulatedRobot(build.elf, Body(), fast=True, pose_every_ms=0, simulator=build.sim)
    try:
        assert len(read_exactly(sim, 4, 5.0)) == 4
        sim.write(encode_grid(GridStart(1, 10, 10, "chain", 0)))
        assert read_exactly(sim, 8, 5.0) == encode_grid(GridStarted(1, 10, 10))
        before = sim.ask_stats()

        def two_simulated_seconds_on() -> SimStats | None:
            stats = sim.ask_stats()
            return stats if stats.sim_s >= before.sim_s + 2.0 else None

        after = wait_for(two_simulated_seconds_on, "2 s of simulated time at rest", 10.0)
        idle = idle_between(before, after)
        print(f"idle at rest: {idle:.4%}")
        assert idle > 0.999, idle
        assert not sim.resets, sim.resets
    finally:
        sim.close()
