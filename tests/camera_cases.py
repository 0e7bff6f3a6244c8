"""Shared by the camera's tests and bench/bench_camera.py: robots scattered on an arena,
their frames rendered, and the detection figures measured against the truth; and, for the
games with drifting Fire Birds, how far each robot ended from its game cell."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from chaincatch.camera.detect import Sighting
from chaincatch.camera.synthetic import Truth

WIDTH, HEIGHT = 16, 9


def names_of(count: int) -> list[str]:
    return [f"robot-{i}" for i in range(count)]


def markers_of(names: Iterable[str]) -> dict[str, int]:
    return {name: 4 + i for i, name in enumerate(names)}


def scatter(
    rng: np.random.Generator,
    names: list[str],
    width: int = WIDTH,
    height: int = HEIGHT,
    corners: bool = True,
) -> dict[str, Truth]:
    """One robot a cell, near its centre, facing anywhere; `corners` False keeps the four
    corner cells free (a first frame that sees the whole arena)."""
    free = [
        c
        for c in range(width * height)
        if corners
        or (c % width, c // width)
        not in {(0, 0), (width - 1, 0), (width - 1, height - 1), (0, height - 1)}
    ]
    cells = rng.choice(free, size=len(names), replace=False)
    return {
        name: Truth(
            int(c) % width + 0.5 + rng.uniform(-0.07, 0.07),
            int(c) // width + 0.5 + rng.uniform(-0.07, 0.07),
            float(rng.uniform(0, 360)),
        )
        for name, c in zip(names, cells, strict=True)
    }


def heading_error(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


@dataclass
class Figures:
    """Robot-frames filmed, found, found in the right cell, found within 22.5 degrees."""

    robots: int = 0
    found: int = 0
    right_cell: int = 0
    right_heading: int = 0
    worst_heading: float = 0.0

    def add(
        self, truth: dict[str, Truth], seen: Sighting, skip: frozenset[str] = frozenset()
    ) -> None:
        for name, true in truth.items():
            if name in skip:
                continue
            self.robots += 1
            pose = seen.poses[name]
            if not pose.seen:
                continue
            self.found += 1
            self.right_cell += pose.cell == (math.floor(true.x), math.floor(true.y))
            error = heading_error(pose.heading, true.heading)
            self.right_heading += error <= 22.5
            self.worst_heading = max(self.worst_heading, error)

    @property
    def found_share(self) -> float:
        return self.found / self.robots

    @property
    def cell_share(self) -> float:
        return self.right_cell / max(self.found, 1)

    @property
    def heading_share(self) -> float:
        return self.right_heading / max(self.found, 1)

    def __str__(self) -> str:
        return (
            f"{self.robots} robot-frames: found {100 * self.found_share:.2f} %, right cell "
            f"{100 * self.cell_share:.2f} %, heading within 22.5 deg {100 * self.heading_share:.2f} % "
            f"(worst {self.worst_heading:.1f} deg)"
        )


def true_poses(radio_log: str) -> dict[str, tuple[float, float]]:
    """What the emulated radio said at its end: each Fire Bird's true position, in cells."""
    found = re.findall(r"robot (\S+): at .*true pose \(([-\d.]+), ([-\d.]+)\)", radio_log)
    return {name: (float(x), float(y)) for name, x, y in found}


def pose_errors(
    final: Sequence[Sequence[int]], radio_log: str, names: Sequence[str]
) -> dict[str, tuple[float, float]]:
    """Each robot's distance from the centre of its final game cell (`final`, by id, of the
    robots `names`), in cells, from the radio's last word (`radio_log`): straight, and along
    the worse axis (at most 0.5: the robot is on its cell)."""
    poses = true_poses(radio_log)
    errors = {}
    for i, name in enumerate(names):
        (x, y), centre = poses[name], (final[i][0] + 0.5, final[i][1] + 0.5)
        errors[name] = (math.dist((x, y), centre), max(abs(x - centre[0]), abs(y - centre[1])))
    return errors


def said_of(errors: dict[str, tuple[float, float]]) -> str:
    """`pose_errors` in a line for the test's report: their mean and worst, each robot's."""
    straight = [e for e, _ in errors.values()]
    return (
        f"final pose error mean {sum(straight) / len(straight):.3f} cell, worst "
        f"{max(straight):.3f}, worst along an axis {max(a for _, a in errors.values()):.3f} "
        f"({ {n: round(e, 3) for n, (e, _) in errors.items()} })"
    )
