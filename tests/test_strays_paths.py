"""Corrective moves drive round the gateway's other robots, never through them
(gateway/strays.py `path_toward`, `Floor`, `waypoint`): the straight way when it is free,
else the first steps of a shortest way round inside the walls, else none (the robot waits).
Pure: no clock, no I/O."""

from __future__ import annotations

from collections import deque

from hypothesis import given
from hypothesis import strategies as st

from chaincatch.gateway.strays import (
    PLAN_CELLS,
    STEPS,
    Floor,
    LoopSettings,
    StrayBook,
    cells_off,
    path_toward,
    steps_toward,
    waypoint,
)

Cell = tuple[int, int]
SIDE = 12
inside = st.tuples(st.integers(1, SIDE - 2), st.integers(1, SIDE - 2))
floors = st.builds(
    lambda blocked: Floor(SIDE, SIDE, frozenset(blocked)), st.sets(inside, max_size=30)
)


def walk(stands: Cell, steps: list[tuple[int, int]], floor: Floor) -> Cell:
    """Where the steps end; AssertionError on a step that is not one cell onto free floor."""
    at = stands
    for step in steps:
        assert step in STEPS and floor.may_step(at, step), (at, step, floor.blocked)
        at = (at[0] + step[0], at[1] + step[1])
    return at


def distance(stands: Cell, target: Cell, floor: Floor) -> int | None:
    """The fewest steps from `stands` to `target` over the whole floor (None: no way)."""
    queue, seen = deque([(stands, 0)]), {stands}
    while queue:
        at, n = queue.popleft()
        if at == target:
            return n
        for step in STEPS:
            cell = (at[0] + step[0], at[1] + step[1])
            if cell not in seen and floor.may_step(at, step):
                seen.add(cell)
                queue.append((cell, n + 1))
    return None


@given(inside, inside)
def test_with_nothing_in_the_way_the_path_is_the_straight_steps(a: Cell, b: Cell) -> None:
    floor = Floor(SIDE, SIDE)
    for limit in (1, 2, 100):
        assert path_toward(a, b, limit, floor) == steps_toward(a, b, limit)
    assert path_toward(a, b, 100, None) == steps_toward(a, b, 100)


@given(inside, inside, floors)
def test_a_path_never_enters_a_robots_cell_or_a_wall_and_is_as_short_as_any(
    a: Cell, b: Cell, floor: Floor
) -> None:
    floor = Floor(floor.width, floor.height, floor.blocked - {a})
    steps = path_toward(a, b, 100, floor)
    end = walk(a, steps, floor)
    fewest = distance(a, b, floor)
    if a == b or fewest is None:
        assert steps == []
    elif steps:  # found (in the box round the two cells): it arrives
        assert end == b and len(steps) >= fewest
    assert len(path_toward(a, b, 2, floor)) <= 2


def test_two_robots_in_the_way_are_driven_round() -> None:
    floor = Floor(SIDE, SIDE, frozenset({(4, 5), (5, 5)}))
    steps = path_toward((3, 5), (6, 5), 10, floor)
    assert len(steps) == 3 and walk((3, 5), steps, floor) == (6, 5)
    assert steps_toward((3, 5), (6, 5), 10) == [(1, 0)] * 3  # straight through them


def test_a_robot_seen_far_off_goes_straight_or_waits_and_is_never_searched_round() -> None:
    """A camera's pose may be anything up to MAX_COORD: the search round other robots stays
    within PLAN_CELLS, so a far stray whose straight way is taken waits."""
    far, home = (6 + PLAN_CELLS + 1, 5), (6, 5)
    floor = Floor(200, 12, frozenset({(far[0] - 1, 5), (far[0] - 1, 4), (far[0] - 1, 6)}))
    assert distance(far, home, floor) is not None  # a way round exists
    assert path_toward(far, home, 2, floor) == []
    assert path_toward(far, home, 2, Floor(200, 12)) == [(-1, 0), (-1, 0)]
    hostile = (60_000, 5)  # beyond the arena: its first straight steps are walls
    assert path_toward(hostile, home, 2, Floor(200, 12)) == []


def test_no_squeezing_diagonally_between_two_robots() -> None:
    floor = Floor(SIDE, SIDE, frozenset({(5, 4), (4, 5)}))
    assert not floor.may_step((4, 4), (1, 1))
    steps = path_toward((4, 4), (5, 5), 10, floor)
    assert len(steps) > 1 and walk((4, 4), steps, floor) == (5, 5)


def test_a_robot_waits_when_its_cell_is_taken_or_walled_in() -> None:
    taken = Floor(SIDE, SIDE, frozenset({(6, 5)}))
    assert path_toward((3, 5), (6, 5), 10, taken) == []
    ring = {(x, y) for x in (5, 6, 7) for y in (4, 5, 6)} - {(6, 5)}
    assert path_toward((3, 5), (6, 5), 10, Floor(SIDE, SIDE, frozenset(ring))) == []
    walls = Floor(SIDE, SIDE)
    assert not walls.free((0, 5)) and not walls.free((SIDE - 1, 5)) and walls.free((1, 1))


def test_a_fire_bird_drives_straight_when_it_can_else_to_the_first_cell_round() -> None:
    assert waypoint((3, 5), (6, 5), ((1, 0), (1, 0), (1, 0))) == (6, 5)
    assert waypoint((3, 5), (6, 5), ((1, 1), (1, 0), (1, -1))) == (4, 6)
    assert waypoint((3, 5), (6, 5), ()) is None


def test_the_stray_book_gives_the_way_round_over_its_floor() -> None:
    book = StrayBook(LoopSettings(max_corrections=5))
    floor = Floor(SIDE, SIDE, frozenset({(4, 5), (5, 5)}))
    verdict = book.check("a", (3, 5), (6, 5), "the camera", floor)
    assert walk((3, 5), list(verdict.steps), floor) == (6, 5)
    assert book.check("b", (3, 5), (6, 5), "the camera").steps == ((1, 0),) * 3
    assert cells_off((3, 5), (6, 5)) == 3
