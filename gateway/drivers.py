"""Robot drivers: what the gateway sends a robot for its start and for each grid move.

Pure functions and values, no I/O and no clock; the radio link (`gateway.link`) sends
what they return and the emulator (`gateway.emulator`) plays the robots' side.

Headings are the 8 grid directions, numbered counter-clockwise from +x in steps of 45°
(0 = +x, 2 = +y, 4 = -x, 6 = -y), the order of `protocol.state.MOVES`.

**firebird** — the stock Fire Bird V wireless firmware (9600 8N1, transparent XBee): single
ASCII bytes ``8`` forward, ``2`` back, ``4`` turn left (counter-clockwise), ``6`` turn right,
``5`` stop; the robot echoes every byte and keeps moving until the next one. A grid move is
"turn by a multiple of 45°, stop, drive one cell (√2 for a diagonal), stop", timed from the
robot's calibration. A move that points behind the robot is driven backwards (``2``)
without turning when that needs less turning. The firmware never says "done": the move is
done when its last stop byte is delivered at its time.

**grid** — firmware of our own: one message per move, answered when it is done. Every
message, both ways, is ``C1 | type | body | check`` where ``C1`` is the protocol's magic
and version (v1), ``check = 0xFF - (sum of type and body & 0xFF)``, and integers are big
endian. A robot's transparent radio may split a reply over several RF packets, so
`GridStreamDecoder` reassembles them and resynchronises on the magic byte.

====== ========= ============================================ =========================
type   direction body                                         meaning
====== ========= ============================================ =========================
0x01   to robot  id u8, x u16, y u16, role u8, heading u8     START: the initial
                                                              information message packet
0x02   to robot  id u8, seq u16, dx i8, dy i8                 MOVE one cell (dx, dy in
                                                              -1..1); seq counts moves
0x03   to robot  id u8, x u16, y u16, role u8, heading u8     RESUME: as START, but a
                                                              robot that has a start
                                                              keeps its cell and heading
0x81   to base   id u8, x u16, y u16                          STARTED: start taken
0x82   to base   id u8, seq u16, x u16, y u16                 DONE: move seq finished
0x83   to base   id u8 (FF: none yet)                         HELLO: I have no start
====== ========= ============================================ =========================

Roles are 0 catcher, 1 escapee, 2 chain (`protocol.state.ROLE_NAMES`). A MOVE whose seq is
the last one the robot executed is not executed again: the robot answers DONE once more, so
a move retried after a lost reply moves the robot once. A robot that boots, or gets a MOVE
before any START, says HELLO; the gateway then sends its START again, with its last
confirmed cell, and reports the move in flight failed (it cannot know whether it happened).
A gateway that starts its robots in a game under way (it was restarted) sends RESUME: a
robot that still has its start answers STARTED with the cell it stands on, which may be a
cell further than the game's if it finished a move the old gateway never heard of.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal, Self, cast

from chaincatch.errors import ConfigError, ProtocolError
from chaincatch.protocol.state import ROLE_NAMES

HEADINGS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))

FORWARD, BACK, LEFT, RIGHT, STOP = b"8", b"2", b"4", b"6", b"5"


def heading_of(dx: int, dy: int) -> int:
    """The heading (0..7) of a one-cell move; ProtocolError for a stay or a longer step."""
    try:
        return HEADINGS.index((dx, dy))
    except ValueError:
        raise ProtocolError(f"move ({dx}, {dy}) is not one of the 8 neighbour cells") from None


def turn_steps(heading: int, target: int) -> int:
    """Signed 45° steps from `heading` to `target`: positive = left (counter-clockwise).

    A half turn is 4 steps to the left."""
    steps = (target - heading) % 8
    return steps - 8 if steps > 4 else steps


# --- firebird ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Calibration:
    """A Fire Bird V's measured motion (docs/robots.md says how to measure it)."""

    cell_cm: float = 2.93  # 220 cm field / 75 cells
    speed_cm_s: float = 20.0  # straight-line speed at the firmware's velocity (top ~24)
    turn_deg_s: float = 90.0  # spin rate on the spot
    settle_s: float = 0.05  # stop between turning and driving
    reverse: bool = True  # drive backwards instead of turning round
    tolerance_s: float = 0.05  # a timed byte later than this: the move is reported failed

    def __post_init__(self) -> None:
        for name in ("cell_cm", "speed_cm_s", "turn_deg_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"calibration {name} must be > 0, got {getattr(self, name)}")
        for name in ("settle_s", "tolerance_s"):
            if getattr(self, name) < 0:
                raise ConfigError(f"calibration {name} must be >= 0, got {getattr(self, name)}")

    def drive_s(self, dx: float, dy: float) -> float:
        """How long a straight drive by (dx, dy) cells takes."""
        return math.hypot(dx, dy) * self.cell_cm / self.speed_cm_s

    def turn_s(self, degrees: float) -> float:
        """How long a spin on the spot by `degrees` (either way) takes."""
        return abs(degrees) / self.turn_deg_s


@dataclass(frozen=True)
class TimedCommand:
    """Send `command` at `at_s` seconds after the move began."""

    at_s: float
    command: bytes


@dataclass(frozen=True)
class FirebirdMove:
    """A move's byte schedule and the heading the robot has after it."""

    commands: tuple[TimedCommand, ...]
    heading: int

    @property
    def duration_s(self) -> float:
        return self.commands[-1].at_s if self.commands else 0.0


TURN_SLACK_DEG = 2.0  # a turn smaller than this is not worth its two bytes


def _spin(
    commands: list[TimedCommand], t: float, degrees: float, calibration: Calibration
) -> float:
    """Turn by `degrees` (positive: left) from `t`; the time the next command may go."""
    if abs(degrees) < TURN_SLACK_DEG:
        return t
    commands.append(TimedCommand(t, LEFT if degrees > 0 else RIGHT))
    t += calibration.turn_s(degrees)
    commands.append(TimedCommand(t, STOP))
    return t + calibration.settle_s


def _drive(
    commands: list[TimedCommand],
    t: float,
    drive: bytes,
    dx: float,
    dy: float,
    calibration: Calibration,
) -> float:
    """Drive (`FORWARD` or `BACK`) straight by (dx, dy) cells from `t`; the time of the stop."""
    commands.append(TimedCommand(t, drive))
    t += calibration.drive_s(dx, dy)
    commands.append(TimedCommand(t, STOP))
    return t


def firebird_move(dx: int, dy: int, heading: int, calibration: Calibration) -> FirebirdMove:
    """The timed bytes that move a stock Fire Bird V one cell; (0, 0) sends nothing."""
    if (dx, dy) == (0, 0):
        return FirebirdMove((), heading)
    target = heading_of(dx, dy)
    steps, drive, new_heading = turn_steps(heading, target), FORWARD, target
    if calibration.reverse:
        back_steps = turn_steps(heading, (target + 4) % 8)
        if abs(back_steps) < abs(steps):
            steps, drive, new_heading = back_steps, BACK, (target + 4) % 8
    commands: list[TimedCommand] = []
    t = _spin(commands, 0.0, 45.0 * steps, calibration)
    _drive(commands, t, drive, dx, dy, calibration)
    return FirebirdMove(tuple(commands), new_heading)


GOTO_SLACK_CELLS = 0.05  # a corrective drive shorter than this is not worth its bytes


def wrapped(degrees: float) -> float:
    """An angle in degrees as -180 < a <= 180."""
    wrapped = math.fmod(degrees, 360.0)
    if wrapped > 180.0:
        return wrapped - 360.0
    return wrapped + 360.0 if wrapped <= -180.0 else wrapped


def firebird_goto(
    dx: float, dy: float, heading_deg: float, calibration: Calibration
) -> FirebirdMove:
    """The timed bytes that take a stock Fire Bird, seen facing `heading_deg`, straight by
    (dx, dy) cells (any direction, any length) and then turn it to the grid heading nearest
    its own: a corrective move from where the camera saw it, which also takes away the
    heading its turns have drifted by. Nothing to do: no bytes."""
    commands: list[TimedCommand] = []
    t, heading = 0.0, heading_deg
    distance = math.hypot(dx, dy)
    if distance >= GOTO_SLACK_CELLS:
        bearing = math.degrees(math.atan2(dy, dx))
        turn, drive = wrapped(bearing - heading), FORWARD
        if calibration.reverse and abs(turn) > 90.0:  # behind: backwards is less turning
            turn, drive = wrapped(turn + 180.0), BACK
        t = _spin(commands, t, turn, calibration)
        heading += turn if abs(turn) >= TURN_SLACK_DEG else 0.0
        t = _drive(commands, t, drive, dx, dy, calibration) + calibration.settle_s
    final = round(heading / 45.0) % 8
    _spin(commands, t, wrapped(45.0 * final - heading), calibration)
    return FirebirdMove(tuple(commands), final)


# --- grid --------------------------------------------------------------------------------

GRID_MAGIC = 0xC1  # "Chain catch", protocol version 1
ROLE_CODES = {name: code for code, name in enumerate(ROLE_NAMES)}


def _grid_check(body: bytes) -> int:
    return 0xFF - (sum(body) & 0xFF)


@dataclass(frozen=True)
class GridStart:
    """START: the robot's id, start cell, role and heading (the initial information packet)."""

    robot_id: int
    x: int
    y: int
    role: str
    heading: int = 0
    TYPE: ClassVar[int] = 0x01
    LAYOUT: ClassVar[str] = ">BHHBB"

    def __post_init__(self) -> None:
        if self.role not in ROLE_CODES:
            raise ProtocolError(f"role {self.role!r} is not one of {', '.join(ROLE_NAMES)}")
        _check_fields(
            robot_id=(self.robot_id, 255),
            x=(self.x, 0xFFFF),
            y=(self.y, 0xFFFF),
            heading=(self.heading, 7),
        )

    def body(self) -> bytes:
        return struct.pack(
            self.LAYOUT, self.robot_id, self.x, self.y, ROLE_CODES[self.role], self.heading
        )

    @classmethod
    def from_body(cls, body: bytes) -> Self:
        robot_id, x, y, role, heading = struct.unpack(cls.LAYOUT, body)
        if role >= len(ROLE_NAMES):
            raise ProtocolError(f"START role code {role} is unknown: use 0..{len(ROLE_NAMES) - 1}")
        return cls(robot_id, x, y, ROLE_NAMES[role], heading)


_U8, _U16 = 0xFF, 0xFFFF


class _Packed:
    """A grid message whose dataclass fields, in order, are its body packed with LAYOUT."""

    LAYOUT: ClassVar[str]
    LIMITS: ClassVar[dict[str, int]]  # unsigned fields and their largest value

    def __post_init__(self) -> None:
        _check_fields(**{name: (getattr(self, name), high) for name, high in self.LIMITS.items()})

    def body(self) -> bytes:
        return struct.pack(self.LAYOUT, *(getattr(self, f.name) for f in fields(cast(Any, self))))

    @classmethod
    def from_body(cls, body: bytes) -> Self:
        return cls(*struct.unpack(cls.LAYOUT, body))


@dataclass(frozen=True)
class GridMove(_Packed):
    """MOVE: one cell (dx, dy), numbered by `seq` (mod 65536) so a retry is not re-executed."""

    robot_id: int
    seq: int
    dx: int
    dy: int
    TYPE: ClassVar[int] = 0x02
    LAYOUT: ClassVar[str] = ">BHbb"
    LIMITS: ClassVar[dict[str, int]] = {"robot_id": _U8, "seq": _U16}

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.dx not in (-1, 0, 1) or self.dy not in (-1, 0, 1):
            raise ProtocolError(f"MOVE ({self.dx}, {self.dy}) is more than one cell")


@dataclass(frozen=True)
class GridStarted(_Packed):
    """STARTED: the robot took its start packet and stands at (x, y)."""

    robot_id: int
    x: int
    y: int
    TYPE: ClassVar[int] = 0x81
    LAYOUT: ClassVar[str] = ">BHH"
    LIMITS: ClassVar[dict[str, int]] = {"robot_id": _U8, "x": _U16, "y": _U16}


@dataclass(frozen=True)
class GridDone(_Packed):
    """DONE: move `seq` is finished and the robot stands at (x, y)."""

    robot_id: int
    seq: int
    x: int
    y: int
    TYPE: ClassVar[int] = 0x82
    LAYOUT: ClassVar[str] = ">BHHH"
    LIMITS: ClassVar[dict[str, int]] = {"robot_id": _U8, "seq": _U16, "x": _U16, "y": _U16}


NO_ID = 0xFF  # a robot's id before any START


@dataclass(frozen=True)
class GridHello(_Packed):
    """HELLO: the robot has no start (it just booted, or got a MOVE before any START)."""

    robot_id: int  # the id it had, NO_ID if none
    TYPE: ClassVar[int] = 0x83
    LAYOUT: ClassVar[str] = ">B"
    LIMITS: ClassVar[dict[str, int]] = {"robot_id": _U8}


@dataclass(frozen=True)
class GridResume(GridStart):
    """RESUME: START for a game under way; a robot that has a start keeps its cell and
    heading (where it stands) and takes the rest."""

    TYPE: ClassVar[int] = 0x03


GridMessage = GridStart | GridResume | GridMove | GridStarted | GridDone | GridHello
GRID_TYPES: dict[int, type[GridMessage]] = {
    cls.TYPE: cls for cls in (GridStart, GridResume, GridMove, GridStarted, GridDone, GridHello)
}


def _check_fields(**limits: tuple[int, int]) -> None:
    for name, (value, high) in limits.items():
        if not 0 <= value <= high:
            raise ProtocolError(f"grid field {name}={value} is out of range 0..{high}")


def _body_size(message_type: int) -> int:
    return struct.calcsize(GRID_TYPES[message_type].LAYOUT)


def encode_grid(message: GridMessage) -> bytes:
    """The bytes of one grid-protocol message: magic, type, body, check."""
    typed = bytes((message.TYPE,)) + message.body()
    return bytes((GRID_MAGIC,)) + typed + bytes((_grid_check(typed),))


def decode_grid(raw: bytes) -> GridMessage:
    """The one message `raw` holds; ProtocolError says what is wrong with it."""
    if len(raw) < 3 or raw[0] != GRID_MAGIC:
        raise ProtocolError("a grid message starts with C1 (protocol v1) and a type byte")
    cls = GRID_TYPES.get(raw[1])
    if cls is None:
        raise ProtocolError(f"unknown grid message type 0x{raw[1]:02x}")
    size = struct.calcsize(cls.LAYOUT)
    if len(raw) != size + 3:
        raise ProtocolError(f"grid message 0x{raw[1]:02x} is {size + 3} bytes, got {len(raw)}")
    if _grid_check(raw[1:-1]) != raw[-1]:
        raise ProtocolError("grid message check byte is wrong: the message was corrupted")
    return cls.from_body(bytes(raw[2:-1]))


@dataclass
class GridStreamDecoder:
    """Reassembles grid messages from bytes that arrive in pieces; skips and counts garbage."""

    _buffer: bytearray = field(default_factory=bytearray)
    dropped_bytes: int = 0

    def feed(self, chunk: bytes) -> list[GridMessage]:
        self._buffer += chunk
        messages: list[GridMessage] = []
        while self._buffer:
            if self._buffer[0] != GRID_MAGIC or (
                len(self._buffer) > 1 and self._buffer[1] not in GRID_TYPES
            ):
                self._skip_one()
                continue
            if len(self._buffer) < 2:
                break
            size = _body_size(self._buffer[1]) + 3
            if len(self._buffer) < size:
                break
            try:
                messages.append(decode_grid(bytes(self._buffer[:size])))
            except ProtocolError:
                self._skip_one()
                continue
            del self._buffer[:size]
        return messages

    def _skip_one(self) -> None:
        del self._buffer[0]
        self.dropped_bytes += 1


def on_grid(value: int) -> int:
    """A coordinate after a move, kept within what a grid message carries (u16)."""
    return min(max(value, 0), _U16)


@dataclass
class GridRobot:
    """The reference model of our firmware: what a grid robot does with each message.

    The emulator runs it; a firmware author can test against it. `handle` returns the
    replies and whether the robot physically moved.
    """

    robot_id: int = NO_ID
    x: int = 0
    y: int = 0
    role: str = "escapee"
    heading: int = 0
    started: bool = False
    last_seq: int | None = None
    moves_executed: int = 0

    def boot(self) -> list[GridMessage]:
        """Power on (or a reset): everything but the id is forgotten; say HELLO."""
        self.started, self.last_seq = False, None
        return [GridHello(self.robot_id)]

    def handle(self, message: GridMessage) -> tuple[list[GridMessage], bool]:
        if isinstance(message, GridStart):  # the start gives the robot its id
            if not (isinstance(message, GridResume) and self.started):  # else: stays put
                self.x, self.y, self.heading = message.x, message.y, message.heading
            self.robot_id, self.role = message.robot_id, message.role
            self.started, self.last_seq = True, None
            return [GridStarted(self.robot_id, self.x, self.y)], False
        if isinstance(message, GridMove) and message.robot_id == self.robot_id and self.started:
            moved = message.seq != self.last_seq
            if moved:
                self.x, self.y = on_grid(self.x + message.dx), on_grid(self.y + message.dy)
                self.last_seq, self.moves_executed = message.seq, self.moves_executed + 1
            return [GridDone(self.robot_id, message.seq, self.x, self.y)], moved
        if isinstance(message, GridMove) and not self.started:
            return [GridHello(self.robot_id)], False  # "I need my start first"
        return [], False


DriverName = Literal["firebird", "grid"]
DRIVER_NAMES: tuple[DriverName, ...] = ("firebird", "grid")
