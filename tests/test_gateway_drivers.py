"""Robot drivers: Fire Bird byte schedules from calibration, the grid protocol, exactly-once."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from chaincatch.errors import ConfigError, ProtocolError
from chaincatch.gateway import drivers
from chaincatch.gateway.drivers import (
    BACK,
    FORWARD,
    LEFT,
    RIGHT,
    STOP,
    Calibration,
    GridDone,
    GridHello,
    GridMove,
    GridResume,
    GridRobot,
    GridStart,
    GridStarted,
    GridStreamDecoder,
    decode_grid,
    encode_grid,
    firebird_move,
)
from chaincatch.protocol.state import MOVES

CAL = Calibration(cell_cm=5.0, speed_cm_s=20.0, turn_deg_s=90.0, settle_s=0.1)


def schedule(dx: int, dy: int, heading: int, cal: Calibration = CAL) -> list[tuple[float, bytes]]:
    return [(round(c.at_s, 9), c.command) for c in firebird_move(dx, dy, heading, cal).commands]


def test_headings_follow_the_game_move_order() -> None:
    assert [tuple(m) for m in MOVES[:8]] == list(drivers.HEADINGS)


def test_straight_ahead_is_drive_then_stop_after_one_cell_at_speed() -> None:
    assert schedule(1, 0, heading=0) == [(0.0, FORWARD), (0.25, STOP)]  # 5 cm at 20 cm/s


def test_a_diagonal_drives_root_two_cells() -> None:
    plan = firebird_move(1, 1, 1, CAL)
    assert [c.command for c in plan.commands] == [FORWARD, STOP]
    assert plan.duration_s == pytest.approx(math.sqrt(2) * 0.25)


def test_a_left_turn_is_timed_by_the_turn_rate_then_settles() -> None:
    # heading +x, move +y: 90° left at 90°/s = 1 s, stop, settle 0.1 s, drive 0.25 s, stop
    assert schedule(0, 1, heading=0) == [(0.0, LEFT), (1.0, STOP), (1.1, FORWARD), (1.35, STOP)]
    assert firebird_move(0, 1, 0, CAL).heading == 2


def test_a_right_turn_of_45_degrees() -> None:
    assert schedule(1, -1, heading=0)[:2] == [(0.0, RIGHT), (0.5, STOP)]
    assert firebird_move(1, -1, 0, CAL).heading == 7


def test_a_move_behind_the_robot_drives_backwards_without_turning() -> None:
    assert schedule(-1, 0, heading=0) == [(0.0, BACK), (0.25, STOP)]
    assert firebird_move(-1, 0, 0, CAL).heading == 0


def test_without_reverse_a_move_behind_is_a_half_turn() -> None:
    cal = Calibration(cell_cm=5.0, speed_cm_s=20.0, turn_deg_s=90.0, settle_s=0.0, reverse=False)
    assert schedule(-1, 0, 0, cal) == [(0.0, LEFT), (2.0, STOP), (2.0, FORWARD), (2.25, STOP)]
    assert firebird_move(-1, 0, 0, cal).heading == 4


def test_staying_sends_nothing() -> None:
    assert firebird_move(0, 0, 3, CAL).commands == ()


@given(st.integers(0, 7), st.sampled_from([tuple(m) for m in MOVES[:8]]))
def test_every_move_ends_stopped_facing_along_the_move(heading: int, move: tuple[int, int]) -> None:
    plan = firebird_move(*move, heading, CAL)
    assert plan.commands[-1].command == STOP
    assert [c.at_s for c in plan.commands] == sorted(c.at_s for c in plan.commands)
    along = drivers.HEADINGS[plan.heading]
    assert along in (move, (-move[0], -move[1]))
    assert abs(drivers.turn_steps(heading, plan.heading)) <= 2  # never more than 90°


def test_turn_steps_are_the_shortest_way() -> None:
    assert drivers.turn_steps(0, 2) == 2
    assert drivers.turn_steps(0, 6) == -2
    assert drivers.turn_steps(7, 1) == 2
    assert drivers.turn_steps(0, 4) == 4


def test_a_move_longer_than_one_cell_is_refused() -> None:
    with pytest.raises(ProtocolError):
        firebird_move(2, 0, 0, CAL)


@pytest.mark.parametrize("field", ["cell_cm", "speed_cm_s", "turn_deg_s"])
def test_calibration_must_be_positive(field: str) -> None:
    with pytest.raises(ConfigError, match=field):
        values: dict[str, Any] = {field: 0.0}
        Calibration(**values)


# --- grid ----------------------------------------------------------------------------------

GRID_MESSAGES = [
    GridStart(0, 0, 0, "catcher"),
    GridStart(255, 74, 0xFFFF, "chain", heading=7),
    GridStart(3, 10, 12, "escapee", heading=2),
    GridResume(3, 10, 12, "chain", heading=5),
    GridMove(3, 1, 1, 0),
    GridMove(3, 0xFFFF, -1, -1),
    GridMove(0, 0, 0, 0),
    GridStarted(3, 10, 12),
    GridDone(3, 1, 11, 12),
    GridDone(255, 0xFFFF, 0xFFFF, 0),
    GridHello(drivers.NO_ID),
    GridHello(3),
]


@pytest.mark.parametrize("message", GRID_MESSAGES, ids=lambda m: type(m).__name__)
def test_grid_round_trip(message: drivers.GridMessage) -> None:
    raw = encode_grid(message)
    assert raw[0] == drivers.GRID_MAGIC and raw[1] == message.TYPE
    assert decode_grid(raw) == message


def test_grid_layout_is_the_documented_one() -> None:
    assert encode_grid(GridStart(3, 10, 300, "escapee", 2)) == bytes.fromhex("c10103000a012c0102c1")
    assert encode_grid(GridMove(3, 258, -1, 1)) == bytes.fromhex("c102030102ff01f7")
    assert encode_grid(GridResume(3, 10, 300, "escapee", 2)) == bytes.fromhex(
        "c10303000a012c0102bf"
    )
    assert encode_grid(GridDone(3, 258, 10, 300)) == bytes.fromhex("c182030102000a012c40")
    assert len(encode_grid(GridStarted(1, 2, 3))) == 8


@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"\xc1",
        b"\x00\x01" + bytes(8),
        bytes.fromhex("c1ff00"),
        bytes.fromhex("c102030102ff01f4"),
        bytes.fromhex("c102030102ff01"),
        bytes.fromhex("c10103000000000300f9"),
    ],
)
def test_bad_grid_messages_raise_protocol_error(raw: bytes) -> None:
    with pytest.raises(ProtocolError):
        decode_grid(raw)


@pytest.mark.parametrize(
    "make",
    [
        lambda: GridMove(1, 1, 2, 0),
        lambda: GridMove(1, 70000, 0, 1),
        lambda: GridStart(1, 1, 1, "x"),
        lambda: GridStart(256, 1, 1, "chain"),
        lambda: GridDone(1, 1, -1, 0),
    ],
)
def test_bad_grid_fields_are_refused(make: object) -> None:
    with pytest.raises(ProtocolError):
        make()  # type: ignore[operator]


@given(
    st.lists(st.sampled_from(GRID_MESSAGES), max_size=6),
    st.binary(max_size=20),
    st.lists(st.integers(0, 200), max_size=10),
)
def test_grid_stream_reassembles_replies_split_anywhere(
    messages: list[drivers.GridMessage], garbage: bytes, cuts: list[int]
) -> None:
    stream = garbage.replace(b"\xc1", b"") + b"".join(encode_grid(m) for m in messages)
    decoder = GridStreamDecoder()
    points = sorted({c % (len(stream) + 1) for c in cuts} | {0, len(stream)})
    got = [m for a, b in itertools.pairwise(points) for m in decoder.feed(stream[a:b])]
    assert got == messages


def test_grid_robot_takes_its_start_then_moves_once_per_sequence_number() -> None:
    robot = GridRobot()
    assert robot.handle(GridMove(3, 1, 1, 0)) == ([GridHello(drivers.NO_ID)], False)  # no start
    assert robot.handle(GridStart(3, 10, 12, "escapee")) == ([GridStarted(3, 10, 12)], False)
    assert robot.handle(GridMove(3, 1, 1, 0)) == ([GridDone(3, 1, 11, 12)], True)
    # The same move again (a retry after a lost DONE): answered, not executed.
    assert robot.handle(GridMove(3, 1, 1, 0)) == ([GridDone(3, 1, 11, 12)], False)
    assert robot.handle(GridMove(3, 2, 0, 1)) == ([GridDone(3, 2, 11, 13)], True)
    assert robot.moves_executed == 2
    assert robot.handle(GridMove(4, 3, 0, 1)) == ([], False)  # another robot's move


def test_a_rebooted_grid_robot_says_hello_and_waits_for_its_start() -> None:
    robot = GridRobot()
    robot.handle(GridStart(3, 10, 12, "escapee"))
    robot.handle(GridMove(3, 1, 1, 0))
    assert robot.boot() == [GridHello(3)]
    assert robot.handle(GridMove(3, 2, 1, 0)) == ([GridHello(3)], False)
    assert robot.handle(GridStart(3, 11, 12, "escapee")) == ([GridStarted(3, 11, 12)], False)
    assert robot.handle(GridMove(3, 1, 1, 0)) == ([GridDone(3, 1, 12, 12)], True)


def test_a_resumed_grid_robot_keeps_its_cell_and_heading_and_takes_the_rest() -> None:
    robot = GridRobot()
    assert robot.handle(GridResume(3, 10, 12, "escapee", 1)) == ([GridStarted(3, 10, 12)], False)
    assert (robot.heading, robot.started) == (1, True)  # no start yet: taken as a START
    robot.handle(GridMove(3, 1, 1, 0))  # to (11, 12)
    answer = robot.handle(GridResume(3, 10, 12, "chain", 6))  # the game's cell, a cell behind
    assert answer == ([GridStarted(3, 11, 12)], False)  # where it stands
    assert (robot.x, robot.y, robot.heading, robot.role) == (11, 12, 1, "chain")
    assert robot.handle(GridMove(3, 1, 0, 1)) == ([GridDone(3, 1, 11, 13)], True)  # seq forgotten
