"""Strays: robots that stand off the game's cell, and the moves that bring them back. Pure.

The game's state is where the robots must be; a stock Fire Bird, timed open-loop, drifts a
little every move, and any robot may slip, be bumped, miss a move or restart. Two things say
where a robot really stands:

- the overhead camera (`ObservedPoses` on `camera/poses`), when it has seen the robot in a
  frame taken since the robot came to rest (`CameraView`: a frame's time is on the camera's
  clock; the quickest frame yet sets it against the gateway's, `protocol.clocks.ClockMatch`,
  so a frame that comes late, as on a loaded machine, is known for the old frame it is);
- a grid robot's own word (its last DONE or STARTED), when the camera has not.

`StrayBook.check` compares that cell with the robot's game cell once the cycle is done and
gives the corrective moves, one cell each and at most `max_corrections` a cycle (a Fire
Bird the camera saw: one timed move straight to its cell's centre, `firebird_plan`, which
also turns it back to a grid heading), that go before the robot's next move: the game never changes for a stray, the robot is brought back
to it. A robot still off after `give_up` checks in a row that it did not come back in (two
cells or more off, or found where it was the check before) is reported, as its next move
failed, with a reason that says where it was seen and where it belongs; one found a cell off
somewhere new each time drifts afresh every move, and is brought back each time.

A camera that stops (no frame for `stale_s`), that sees none of the robots, or that loses
one robot is said once, as a warning; meanwhile the robots are followed as without a camera.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from chaincatch.gateway.drivers import Calibration, FirebirdMove, firebird_goto, wrapped
from chaincatch.protocol.clocks import ClockMatch
from chaincatch.protocol.messages import ObservedPoses, RobotPose

Cell = tuple[int, int]
Step = tuple[int, int]
CENTRE = 0.5  # a cell's centre, from its corner, in the camera's convention


@dataclass(frozen=True)
class LoopSettings:
    """How the gateway uses the camera to bring its strays back."""

    stale_s: float = 1.0  # no camera frame for this long: the camera has stopped
    lag_s: float = 0.1  # a frame taken this soon after a robot's move may still show it moving
    look_s: float = 0.5  # a cycle's moves wait at most this for a frame of robots at rest
    min_confidence: float = 0.5  # a sighting less sure than this is not one
    give_up: int = 3  # checks in a row a stray may stay off before it is reported
    max_corrections: int = 2  # corrective moves a robot gets before one cycle's move
    heading_slack_deg: float = 10.0  # a Fire Bird seen further off a grid heading is turned
    # a Fire Bird seen on its cell but further from its centre along an axis is centred: a
    # camera's error of a few hundredths of a cell could have it over the edge
    edge: float = 0.4


@dataclass(frozen=True)
class Sighting:
    """Where the camera saw a robot, when the frame came (the gateway's clock) and when it
    was taken (the camera's)."""

    pose: RobotPose
    at: float
    taken: float = 0.0


@dataclass
class CameraView:
    """The camera as the gateway sees it: the last frame, and each robot's last sighting."""

    robots: frozenset[str]
    settings: LoopSettings = field(default_factory=LoopSettings)
    frame_at: float | None = None  # when the last frame came; None: never a frame
    seen: dict[str, Sighting] = field(default_factory=dict)
    state: str = "none"  # none (never a frame), up, blind (sees none of mine), stopped
    lost: set[str] = field(default_factory=set)  # robots whose loss was said
    frames: int = 0
    clock: ClockMatch = field(default_factory=ClockMatch)  # the camera's clock, set to ours

    def on_frame(self, poses: ObservedPoses, now: float) -> list[str]:
        """A frame came at `now`; what to warn about."""
        self.frame_at, self.frames = now, self.frames + 1
        self.clock.heard(poses.time, now)
        warnings: list[str] = []
        mine = {n: p for n, p in poses.robots.items() if n in self.robots}
        for name, pose in mine.items():
            if pose.seen and pose.confidence >= self.settings.min_confidence:
                self.seen[name] = Sighting(pose, now, poses.time)
        visible = [n for n in self.robots if self._sees(n, now)]
        if not visible:
            if self.state != "blind":
                warnings.append(
                    f"the camera sees none of the {len(self.robots)} robot(s) (frame "
                    f"{poses.frame}): they are followed as without a camera"
                )
            self.state = "blind"
            return warnings
        if self.state in ("blind", "stopped"):
            warnings.append(f"the camera sees the robots again (frame {poses.frame})")
        self.state = "up"
        for name in sorted(self.robots - set(visible) - self.lost):
            self.lost.add(name)
            warnings.append(
                f"robot {name} is not seen by the camera: it is followed as without a camera"
            )
        self.lost -= set(visible)
        return warnings

    def taken_at(self, sighting: Sighting) -> float:
        """When the frame of `sighting` was taken, on the gateway's clock (at the latest)."""
        taken = self.clock.ours(sighting.taken)
        return sighting.at if taken is None else min(sighting.at, taken)

    def tick(self, now: float) -> list[str]:
        """Time passed: a camera that sent no frame for `stale_s` has stopped."""
        if self.frame_at is None or self.state == "stopped":
            return []
        if now - self.frame_at < self.settings.stale_s:
            return []
        self.state = "stopped"
        return [
            f"the camera sent no frame for {self.settings.stale_s:g} s: the robots are "
            "followed as without a camera"
        ]

    def _sees(self, name: str, now: float) -> bool:
        sighting = self.seen.get(name)
        return sighting is not None and now - sighting.at < self.settings.stale_s

    @property
    def watching(self) -> bool:
        """The camera sends frames and sees robots: a cycle's moves may wait for it."""
        return self.state == "up"

    def at_rest(self, name: str, since: float) -> Sighting | None:
        """Robot `name` seen in a frame taken `lag_s` after `since` (its last move's end), so
        it shows the robot at rest; None when there is none yet. However late a frame comes,
        one taken before the move ended is not one of the robot at rest."""
        sighting = self.seen.get(name)
        if sighting is None or self.taken_at(sighting) < since + self.settings.lag_s:
            return None
        return sighting

    def lost_sight(self, name: str) -> bool:
        """The camera, up, does not see `name`: no frame of it at rest will come."""
        return name in self.lost


def _sign(value: int) -> int:
    return (value > 0) - (value < 0)


def steps_toward(stands: Cell, target: Cell, limit: int) -> list[Step]:
    """At most `limit` one-cell steps (diagonals included) from `stands` toward `target`."""
    (x, y), out = stands, list[Step]()
    while (x, y) != target and len(out) < limit:
        step = (_sign(target[0] - x), _sign(target[1] - y))
        x, y = x + step[0], y + step[1]
        out.append(step)
    return out


@dataclass(frozen=True)
class Floor:
    """Where a corrective move may drive: inside the walls of a `width` x `height` arena
    (rules.md, D1: the outer ring is wall), never onto a `blocked` cell (where the
    gateway's other robots stand, or belong)."""

    width: int
    height: int
    blocked: frozenset[Cell] = frozenset()

    def free(self, cell: Cell) -> bool:
        x, y = cell
        inside = 0 < x < self.width - 1 and 0 < y < self.height - 1
        return inside and cell not in self.blocked

    def may_step(self, at: Cell, step: Step) -> bool:
        """One step from `at` onto a free cell; a diagonal one not between two robots."""
        (x, y), (dx, dy) = at, step
        if not self.free((x + dx, y + dy)):
            return False
        return not (dx and dy and not self.free((x + dx, y)) and not self.free((x, y + dy)))


STEPS: tuple[Step, ...] = tuple(
    (dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if (dx, dy) != (0, 0)
)


# a way round other robots is looked for this many cells off at most: a robot seen further
# (a camera's pose may say anything up to MAX_COORD) goes straight while that is free, or
# waits; the search stays within (PLAN_CELLS + 2 DETOUR) squared cells
PLAN_CELLS = 32


def path_toward(stands: Cell, target: Cell, limit: int, floor: Floor | None) -> list[Step]:
    """At most `limit` one-cell steps from `stands` toward `target`, the first of a
    shortest path over `floor` (the straight steps when nothing is in their way); none
    when `target` cannot be reached now (another robot stands on it, or walls it in, or it
    is further than PLAN_CELLS with the straight way taken): the robot waits, and is
    checked again."""
    if floor is None:
        return steps_toward(stands, target, limit)
    off = cells_off(stands, target)
    straight = steps_toward(stands, target, min(off, PLAN_CELLS))
    if _clear(stands, straight, floor):
        return straight[:limit]
    if off > PLAN_CELLS or not floor.free(target):
        return []
    return _shortest(stands, target, floor)[:limit]


def waypoint(stands: Cell, target: Cell, steps: tuple[Step, ...]) -> Cell | None:
    """Where a Fire Bird, which drives in one straight timed move, goes for `steps` (a
    `path_toward`): to `target` when they are the straight way there, else to the first
    cell of the way round; None when it is to wait."""
    if not steps:
        return None
    if steps == tuple(steps_toward(stands, target, len(steps))):
        return target
    return stands[0] + steps[0][0], stands[1] + steps[0][1]


def _clear(stands: Cell, steps: list[Step], floor: Floor) -> bool:
    at = stands
    for step in steps:
        if not floor.may_step(at, step):
            return False
        at = (at[0] + step[0], at[1] + step[1])
    return True


def _shortest(stands: Cell, target: Cell, floor: Floor) -> list[Step]:
    """The steps of a shortest path (breadth first, in a box round the two cells, so that
    it stays as small as the detour); none when there is none."""
    box = _box(stands, target, floor)
    came: dict[Cell, tuple[Cell, Step]] = {}
    frontier, seen = [stands], {stands}
    while frontier and target not in seen:
        ahead: list[Cell] = []
        for at in frontier:
            for step in STEPS:
                cell = (at[0] + step[0], at[1] + step[1])
                if cell not in seen and _within(cell, box) and floor.may_step(at, step):
                    seen.add(cell)
                    came[cell] = (at, step)
                    ahead.append(cell)
        frontier = ahead
    return _steps_back(came, stands, target) if target in seen else []


DETOUR = 3  # cells round the straight path that a way round other robots may use


def _box(a: Cell, b: Cell, floor: Floor) -> tuple[int, int, int, int]:
    return (
        max(1, min(a[0], b[0]) - DETOUR),
        max(1, min(a[1], b[1]) - DETOUR),
        min(floor.width - 2, max(a[0], b[0]) + DETOUR),
        min(floor.height - 2, max(a[1], b[1]) + DETOUR),
    )


def _within(cell: Cell, box: tuple[int, int, int, int]) -> bool:
    return box[0] <= cell[0] <= box[2] and box[1] <= cell[1] <= box[3]


def _steps_back(came: dict[Cell, tuple[Cell, Step]], stands: Cell, target: Cell) -> list[Step]:
    steps, at = [], target
    while at != stands:
        at, step = came[at]
        steps.append(step)
    return steps[::-1]


def cells_off(stands: Cell, target: Cell) -> int:
    return max(abs(stands[0] - target[0]), abs(stands[1] - target[1]))


@dataclass(frozen=True)
class Verdict:
    """What one check says of a robot: the moves that bring it back, and, for a robot that
    has stayed off for too long, why its next move is reported failed."""

    steps: tuple[Step, ...] = ()
    failure: str | None = None


@dataclass
class StrayBook:
    """Each robot's checks in a row found off its cell, and the corrective moves sent."""

    settings: LoopSettings = field(default_factory=LoopSettings)
    off: Counter[str] = field(default_factory=Counter)
    corrections: Counter[str] = field(default_factory=Counter)  # corrective moves, per robot
    strays: Counter[str] = field(default_factory=Counter)  # checks that found it off
    reported: Counter[str] = field(default_factory=Counter)  # moves reported failed for it
    turns: Counter[str] = field(default_factory=Counter)  # Fire Birds' headings set right
    last: dict[str, Cell] = field(default_factory=dict)  # where each stray was found last

    def check(
        self, name: str, stands: Cell, game: Cell, source: str, floor: Floor | None = None
    ) -> Verdict:
        """Robot `name` stands on `stands` (`source` says who says so); its game cell is
        `game`. The corrective moves (over `floor`: round the other robots), and a failure
        once it stays off too long."""
        if stands == game:
            self.off[name] = 0
            self.last.pop(name, None)
            return Verdict()
        # one cell off somewhere new: it drifted afresh in its last move, after it was
        # brought back; two cells or more, or where it was last time: it did not come back
        afresh = cells_off(stands, game) < 2 and self.last.get(name) != stands
        self.off[name] = 1 if afresh else self.off[name] + 1
        self.last[name] = stands
        self.strays[name] += 1
        steps = path_toward(stands, game, self.settings.max_corrections, floor)
        failure = None
        if self.off[name] > self.settings.give_up:
            self.reported[name] += 1
            failure = (
                f"stray: {source} has it on {stands}, {cells_off(stands, game)} cell(s) from "
                f"its game cell {game}, not brought back in {self.settings.give_up} cycle(s)"
            )
        return Verdict(tuple(steps), failure)

    def sent(self, name: str, moves: int = 0, turns: int = 0) -> None:
        """Corrective moves (and, for a Fire Bird, turns alone) sent to robot `name`."""
        if moves:
            self.corrections[name] += moves
        if turns:
            self.turns[name] += turns

    def line(self) -> str:
        """One line for the end of the run."""
        return (
            f"strays: {sum(self.strays.values())} found off their cell, "
            f"{sum(self.corrections.values())} corrective move(s) {dict(self.corrections)}, "
            f"{sum(self.turns.values())} heading(s) set right {dict(self.turns)}, "
            f"{sum(self.reported.values())} reported not brought back"
        )


def heading_error(pose: RobotPose) -> float:
    """Degrees from the robot's seen heading to the grid heading nearest it."""
    return wrapped(pose.heading - 45.0 * round(pose.heading / 45.0))


def near_edge(pose: RobotPose, game: Cell, edge: float) -> bool:
    """The robot seen at `pose` is further than `edge` cells from its cell's centre along
    an axis."""
    dx, dy = game[0] + CENTRE - pose.x, game[1] + CENTRE - pose.y
    return max(abs(dx), abs(dy)) > edge


def firebird_plan(
    pose: RobotPose,
    game: Cell,
    off: bool,
    calibration: Calibration,
    slack_deg: float,
    edge: float = CENTRE,
) -> FirebirdMove | None:
    """A Fire Bird seen at `pose`: off its cell (`off`), straight to the centre of its game
    cell and turned to a grid heading; on it, but with its heading more than `slack_deg`
    off the grid's, or further than `edge` from its centre (the camera's error could have
    it over the edge), turned and centred; else None. Its moves are timed open-loop from a
    grid heading, so a heading off the grid's would take every later move askew."""
    askew = abs(heading_error(pose)) > slack_deg
    if not (off or askew or near_edge(pose, game, edge)):
        return None
    dx, dy = game[0] + CENTRE - pose.x, game[1] + CENTRE - pose.y
    plan = firebird_goto(dx, dy, pose.heading, calibration)
    return plan if plan.commands else None
