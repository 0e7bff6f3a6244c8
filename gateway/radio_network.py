"""The emulated radio network: a base-station XBee in API mode 2 with virtual robots.

`RadioNetwork` is bytes from the host in, bytes to the host out, at the times a real serial
line and radio would take (10 bits a byte at the baud rate, plus the air latency), with the
faults of `Faults` drawn from a seeded generator. Behind it sit virtual robots of both
drivers: `VirtualFirebird` (the stock firmware: echoes every byte, drives until the next
one) and `VirtualGrid` (our firmware, `drivers.GridRobot`), both pure; with `--firmware`, a
`FirmwareGrid` runs the real firmware in simavr (gateway/simavr_robot.py) instead. No pty,
socket or loop here: gateway/emulator.py puts the network on an endpoint and runs it.
"""

from __future__ import annotations

import heapq
import math
import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from chaincatch.gateway.config import RadioConfig, RobotConfig
from chaincatch.gateway.drivers import (
    BACK,
    FORWARD,
    LEFT,
    RIGHT,
    STOP,
    Calibration,
    GridMove,
    GridRobot,
    GridStart,
    GridStreamDecoder,
    encode_grid,
    on_grid,
)
from chaincatch.gateway.simavr_robot import FirmwareGrid, firmware_grid
from chaincatch.gateway.xbee import (
    ESCAPE,
    ESCAPED_BYTES,
    MODEM_HARDWARE_RESET,
    TX_NO_ACK,
    TX_SUCCESS,
    UNKNOWN_16,
    UNKNOWN_64,
    AnyFrame,
    ATCommand,
    ATResponse,
    ModemStatus,
    ReceivePacket,
    RX16Packet,
    RX64Packet,
    StreamDecoder,
    TransmitRequest,
    TransmitStatus,
    TX16Request,
    TX64Request,
    TXStatus,
    encode,
)

BITS_PER_BYTE = 10  # 8N1: start bit, 8 data bits, stop bit
RESET_TIME_S = 0.05  # a module is deaf this long after a reset, then sends modem status
BASE_ADDRESS64 = 0x0013A20000000001
BASE_ADDRESS16 = 0x0000


@dataclass(frozen=True)
class Faults:
    """What goes wrong, and how often; every probability is per frame."""

    latency_s: float = 0.0  # air time of one RF packet
    loss: float = 0.0  # a frame to the host (status, RX) is lost
    tx_fail: float = 0.0  # a transmission is not delivered: status NO_ACK
    noise: float = 0.0  # random bytes before a frame to the host
    corrupt: float = 0.0  # a frame to the host arrives with a bad checksum
    split: bool = False  # bytes to the host are written in small random pieces
    split_replies: float = 0.5  # a robot's reply is split over two RF packets
    grid_move_s: float = 0.0  # how long a grid robot takes for one move
    dead: frozenset[str] = frozenset()  # robots that never answer
    mute: frozenset[str] = frozenset()  # robots whose radio acks but which never reply (hung)
    drift: tuple[tuple[str, float], ...] = ()  # (Fire Bird, or "" for all, calibration error)
    seed: int = 0
    firmware: str | None = None  # grid robots run this ELF in simavr (gateway/simavr_robot.py)
    wheel_error: float = 0.0  # ... with each wheel's gain drawn in 1 ± this
    uart_noise: float = 0.0  # ... and garbage on its UART before a delivery


# --- virtual robots ----------------------------------------------------------------------


@dataclass
class VirtualFirebird:
    """The stock Fire Bird V firmware: echoes each byte and keeps moving until the next.

    It moves by `truth`, its real speed and turn rate (by default the calibration the
    gateway times it with; a miscalibrated robot's differ), so that it drifts from its
    cell move by move as a real one does.
    """

    config: RobotConfig
    x: float = 0.0  # cells; the centre of cell (cx, cy) is (cx, cy)
    y: float = 0.0
    heading_deg: float = 0.0
    motion: bytes = STOP
    since: float = 0.0
    commands: list[bytes] = field(default_factory=list)
    truth: Calibration | None = None
    placed: bool = False

    def __post_init__(self) -> None:
        self.heading_deg = 45.0 * self.config.heading
        if self.truth is None:
            self.truth = self.config.calibration

    def place(self, x: int, y: int) -> None:
        self.x, self.y, self.placed = float(x), float(y), True

    def receive(self, data: bytes, at: float) -> list[tuple[float, bytes]]:
        """Bytes from the radio at time `at`: the replies, each with the time it is sent."""
        for byte in data:
            self.advance(at)
            command = bytes((byte,))
            self.commands.append(command)
            if command in (FORWARD, BACK, LEFT, RIGHT, STOP):
                self.motion = command
        return [(at, data)]  # the echo

    def advance(self, now: float) -> None:
        """Integrate the motion from `since` to `now`."""
        self.x, self.y, self.heading_deg = self.pose_at(now)
        self.since = max(self.since, now)

    def pose_at(self, now: float) -> tuple[float, float, float]:
        """Where the robot is at `now` (x, y in cells, heading in degrees), moving as it
        does since `since`."""
        dt, cal = max(0.0, now - self.since), self.truth or self.config.calibration
        x, y, heading = self.x, self.y, self.heading_deg
        if self.motion in (FORWARD, BACK):
            sign = 1.0 if self.motion == FORWARD else -1.0
            step = sign * dt * cal.speed_cm_s / cal.cell_cm
            x += step * math.cos(math.radians(heading))
            y += step * math.sin(math.radians(heading))
        elif self.motion in (LEFT, RIGHT):
            sign = 1.0 if self.motion == LEFT else -1.0
            heading = (heading + sign * dt * cal.turn_deg_s) % 360.0
        return x, y, heading

    def cell(self) -> tuple[int, int]:
        return round(self.x), round(self.y)

    def heading(self) -> int:
        return round(self.heading_deg / 45.0) % 8


@dataclass
class VirtualGrid:
    """A robot running our firmware: one move per MOVE, DONE when finished.

    `stands` is where the robot really is, which its firmware (`model`) only believes: it
    is put on the cell of its first start, as a lab places its robots, and then only its
    moves take it anywhere. A later start tells the firmware a cell; it moves no robot.
    """

    config: RobotConfig
    move_s: float = 0.0
    split: Callable[[bytes], list[bytes]] = field(default=lambda b: [b])
    model: GridRobot = field(default_factory=GridRobot)
    decoder: GridStreamDecoder = field(default_factory=GridStreamDecoder)
    stands: tuple[int, int] | None = None

    def receive(self, data: bytes, at: float) -> list[tuple[float, bytes]]:
        replies: list[tuple[float, bytes]] = []
        for message in self.decoder.feed(data):
            answers, moved = self.model.handle(message)
            if isinstance(message, GridStart) and self.stands is None:
                self.stands = (message.x, message.y)
            if moved and isinstance(message, GridMove) and self.stands is not None:
                x, y = self.stands
                self.stands = (on_grid(x + message.dx), on_grid(y + message.dy))
            ready = at + (self.move_s if moved else 0.0)
            for answer in answers:
                replies += [(ready, piece) for piece in self.split(encode_grid(answer))]
        return replies

    def cell(self) -> tuple[int, int]:
        return self.model.x, self.model.y


def make_robot(
    config: RobotConfig, faults: Faults, split: Callable[[bytes], list[bytes]]
) -> VirtualFirebird | VirtualGrid | FirmwareGrid:
    if config.driver == "firebird":
        return VirtualFirebird(config, truth=miscalibrated(config, faults))
    if faults.firmware is not None:
        return firmware_grid(
            config, faults.firmware, faults.wheel_error, faults.seed, faults.uart_noise
        )
    return VirtualGrid(config, faults.grid_move_s, split)


def miscalibrated(config: RobotConfig, faults: Faults) -> Calibration:
    """A Fire Bird's true speed and turn rate: its calibration, each off by a fraction
    between half its `drift` and all of it, either way, drawn from the seed and its name."""
    errors = dict(faults.drift)
    error = errors.get(config.name, errors.get("", 0.0))
    cal = config.calibration
    if not error:
        return cal
    rng = random.Random(f"{faults.seed}:{config.name}")

    def off() -> float:
        return 1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(error / 2, error)

    return replace(cal, speed_cm_s=cal.speed_cm_s * off(), turn_deg_s=cal.turn_deg_s * off())


# --- the base-station radio --------------------------------------------------------------


@dataclass
class NetworkStats:
    frames_from_host: int = 0
    delivered: int = 0  # transmissions that reached a robot
    unanswered: int = 0  # of them, those a mute robot took and ignored
    no_ack: int = 0
    lost_to_host: int = 0  # frames to the host dropped by `loss`
    corrupted: int = 0
    noise_bytes: int = 0
    resets: int = 0


class RadioNetwork:
    """The base-station XBee (API mode 2) and the robots behind it, without I/O."""

    def __init__(
        self, config: RadioConfig, faults: Faults = Faults(), baud: int = 9600, escaped: bool = True
    ) -> None:
        self.config, self.faults, self.escaped = config, faults, escaped
        self.byte_time_s = BITS_PER_BYTE / baud
        self.rng = random.Random(faults.seed)
        self.decoder = StreamDecoder(escaped)
        self.stats = NetworkStats()
        self.robots = {r.name: make_robot(r, faults, self._split_reply) for r in config.robots}
        self._by64 = {r.address64: r.name for r in config.robots if r.address64 is not None}
        self._by16 = {r.address16: r.name for r in config.robots if r.address16 is not None}
        self._to_host: list[tuple[float, int, bytes]] = []  # (ready time, order, bytes)
        self._order = 0
        self._line_in_free = 0.0
        self._line_out_free = 0.0
        self._deaf_until = -1.0

    # the host side -----------------------------------------------------------------------

    def from_host(self, data: bytes, now: float) -> None:
        """Bytes the gateway wrote; each frame is in the module once the line has carried it."""
        start = max(now, self._line_in_free)
        self._line_in_free = start + len(data) * self.byte_time_s
        for i in range(len(data)):
            arrived = start + (i + 1) * self.byte_time_s
            if arrived < self._deaf_until:
                continue  # the module is rebooting: what it is sent is lost
            for frame in self.decoder.feed(data[i : i + 1]):
                self.stats.frames_from_host += 1
                self._handle(frame, arrived)

    def to_host(self, now: float) -> bytes:
        """Bytes whose time on the serial line has passed by `now`."""
        out = bytearray()
        while self._to_host:
            ready, _, data = self._to_host[0]
            done = max(ready, self._line_out_free) + len(data) * self.byte_time_s
            if done > now:
                break
            heapq.heappop(self._to_host)
            self._line_out_free = done
            out += data
        return bytes(out)

    def next_output_at(self) -> float | None:
        if not self._to_host:
            return None
        ready, _, data = self._to_host[0]
        return max(ready, self._line_out_free) + len(data) * self.byte_time_s

    def reset(self, now: float) -> None:
        """A radio reset: buffers lost, deaf for a moment, then modem status 0."""
        self.stats.resets += 1
        self._to_host.clear()
        self._deaf_until = now + RESET_TIME_S
        self.decoder = StreamDecoder(self.escaped)
        self._send_to_host(ModemStatus(MODEM_HARDWARE_RESET), now + RESET_TIME_S, faults=False)

    def reboot(self, name: str, now: float) -> None:
        """A grid robot loses power and comes back: it forgets its start and says HELLO."""
        robot = self.robots[name]
        if isinstance(robot, FirmwareGrid):
            robot.reboot()  # the MCU resets: its firmware says HELLO itself
        if isinstance(robot, VirtualGrid):
            for message in robot.model.boot():
                self._from_robot(robot.config, encode_grid(message), now + self.faults.latency_s)

    def hang(self, name: str) -> None:
        """A firmware robot's program hangs: its watchdog resets it and it says HELLO."""
        robot = self.robots[name]
        if isinstance(robot, FirmwareGrid):
            robot.hang()

    # robots running their firmware in simavr ---------------------------------------------

    def robot_fds(self) -> list[int]:
        return [r.robot.fileno() for r in self.robots.values() if isinstance(r, FirmwareGrid)]

    def robots_pending(self) -> bool:
        """A firmware robot's radio holds bytes for its next packet."""
        return any(isinstance(r, FirmwareGrid) and r.pending for r in self.robots.values())

    def pump_robots(self, now: float) -> None:
        """What the firmware robots sent, onto the air (a mute robot's bytes never leave)."""
        for robot in self.robots.values():
            if isinstance(robot, FirmwareGrid):
                data = robot.pump(now)
                if data and robot.config.name not in self.faults.mute:
                    self._from_robot(robot.config, data, now + self.faults.latency_s)

    def close(self) -> None:
        for robot in self.robots.values():
            if isinstance(robot, FirmwareGrid):
                robot.close()

    def unplugged(self) -> None:
        """The port is gone: what was on its way to the host is lost."""
        self._to_host.clear()
        self.decoder = StreamDecoder(self.escaped)

    # frames from the host ----------------------------------------------------------------

    def _handle(self, frame: AnyFrame, at: float) -> None:
        if isinstance(frame, ATCommand):
            self._answer_at(frame, at)
        elif isinstance(frame, TransmitRequest):
            self._transmit(
                self._by64.get(frame.dest64, self._by16.get(frame.dest16)),
                frame.frame_id,
                frame.data,
                at,
                zigbee=True,
            )
        elif isinstance(frame, TX64Request):
            self._transmit(self._by64.get(frame.dest64), frame.frame_id, frame.data, at)
        elif isinstance(frame, TX16Request):
            self._transmit(self._by16.get(frame.dest16), frame.frame_id, frame.data, at)

    def _answer_at(self, frame: ATCommand, at: float) -> None:
        """Read a setting (AP, MY, SH, SL, VR); a write is taken and not kept."""
        values = {
            "AP": b"\x02" if self.escaped else b"\x01",
            "MY": BASE_ADDRESS16.to_bytes(2, "big"),
            "SH": (BASE_ADDRESS64 >> 32).to_bytes(4, "big"),
            "SL": (BASE_ADDRESS64 & 0xFFFFFFFF).to_bytes(4, "big"),
            "VR": b"\x10\xef",
        }
        value = values.get(frame.command) if not frame.parameter else b""
        status = 0 if value is not None else 2  # 2: invalid command
        if frame.frame_id:
            self._send_to_host(ATResponse(frame.frame_id, frame.command, status, value or b""), at)

    def _transmit(
        self, name: str | None, frame_id: int, data: bytes, at: float, zigbee: bool = False
    ) -> None:
        robot = self.robots.get(name) if name else None
        arrive = at + self.faults.latency_s
        delivered = (
            robot is not None
            and robot.config.name not in self.faults.dead
            and (self.rng.random() >= self.faults.tx_fail)
        )
        if delivered and robot is not None:
            self.stats.delivered += 1
            if robot.config.name in self.faults.mute:
                self.stats.unanswered += 1
            for sent_at, answer in self._answers(robot, data, arrive):
                self._from_robot(robot.config, answer, sent_at + self.faults.latency_s)
        else:
            self.stats.no_ack += 1
        if frame_id:
            status = TX_SUCCESS if delivered else TX_NO_ACK
            ack_at = arrive + self.faults.latency_s
            ack: AnyFrame = (
                TransmitStatus(frame_id, status, 0xFFFE) if zigbee else TXStatus(frame_id, status)
            )
            self._send_to_host(ack, ack_at)

    def _answers(
        self, robot: VirtualFirebird | VirtualGrid | FirmwareGrid, data: bytes, at: float
    ) -> list[tuple[float, bytes]]:
        """What the robot replies; a hung (mute) robot's radio acks, but the robot is deaf."""
        if robot.config.name in self.faults.mute:
            return []
        return robot.receive(data, at)

    def _from_robot(self, robot: RobotConfig, data: bytes, at: float) -> None:
        frame: AnyFrame
        if self.config.frames == "zigbee":
            frame = ReceivePacket(
                robot.address64 or UNKNOWN_64, data, robot.address16 or UNKNOWN_16
            )
        elif robot.address16 is not None:
            frame = RX16Packet(robot.address16, data, rssi=40)
        else:
            frame = RX64Packet(robot.address64 or 0, data, rssi=40)
        self._send_to_host(frame, at)

    def _split_reply(self, data: bytes) -> list[bytes]:
        if len(data) < 2 or self.rng.random() >= self.faults.split_replies:
            return [data]
        cut = self.rng.randrange(1, len(data))
        return [data[:cut], data[cut:]]

    # frames to the host ------------------------------------------------------------------

    def _send_to_host(self, frame: AnyFrame, at: float, faults: bool = True) -> None:
        raw = encode(frame, self.escaped)
        if faults and self.rng.random() < self.faults.loss:
            self.stats.lost_to_host += 1
            return
        if faults and self.rng.random() < self.faults.corrupt:
            self.stats.corrupted += 1
            raw = _corrupt(raw, self.escaped)
        if faults and self.rng.random() < self.faults.noise:
            noise = bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(1, 8)))
            self.stats.noise_bytes += len(noise)
            raw = noise + raw
        self._order += 1
        heapq.heappush(self._to_host, (at, self._order, raw))


def _corrupt(raw: bytes, escaped: bool) -> bytes:
    """The same frame with its checksum off by one (kept a legal byte in mode 2)."""
    body = bytearray(raw)
    if escaped and len(body) > 2 and body[-2] == ESCAPE:
        body[-1] ^= 0x01  # 5E<->5F, 5D<->5C, 31<->30, 33<->32: still escaped, now wrong
    else:
        flipped = body[-1] ^ 0x01
        body[-1] = flipped if flipped not in ESCAPED_BYTES else body[-1] ^ 0x04
    return bytes(body)
