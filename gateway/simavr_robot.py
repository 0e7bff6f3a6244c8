"""A grid robot that runs its real firmware: gridbot.elf on a simulated ATmega2560 in simavr.

`SimulatedRobot` is the process: firmware/sim/gridbot-sim (built by ``make -C firmware sim``)
with the firmware's UART on its stdin/stdout, as a robot's XBee in transparent mode carries
it, its true pose on stderr and a control pipe (MCU reset, place the robot). `FirmwareGrid`
puts one behind the emulated radio in place of the Python model (`emulate-radio
--firmware`): every byte the gateway sends reaches the firmware, every byte it answers goes
back, at the simulated UART's 9600 baud and in simulated time kept to wall time.
"""

from __future__ import annotations

import contextlib
import os
import random
import subprocess
import threading
from dataclasses import dataclass, field
from pathlib import Path

from chaincatch.errors import ConfigError
from chaincatch.gateway.config import RobotConfig
from chaincatch.gateway.drivers import (
    GridDone,
    GridHello,
    GridStart,
    GridStarted,
    GridStreamDecoder,
)

PACKET_GAP_S = 3 * 10 / 9600  # the XBee's RO: 3 character times of quiet end an RF packet
MAX_PACKET = 100  # bytes of one 802.15.4 RF packet
CELL_MM = 29.333  # the firmware's default cell (EEPROM calibration): 220 cm / 75 cells
SIMULATOR = "gridbot-sim"


@dataclass(frozen=True)
class Pose:
    """The robot's true pose: millimetres, degrees counter-clockwise from +x (unwrapped)."""

    sim_ms: float
    x_mm: float
    y_mm: float
    theta_deg: float


@dataclass(frozen=True)
class SimStats:
    sim_s: float
    wall_s: float
    idle: float  # the fraction of simulated time the MCU slept
    resets: int


@dataclass(frozen=True)
class Body:
    """The simulated robot's body: wheel gain errors, slip noise and its seed."""

    gain_left: float = 1.0
    gain_right: float = 1.0
    slip: float = 0.0
    seed: int = 0


def simulator_for(firmware: str | Path) -> Path:
    """gridbot-sim beside the firmware's ELF (both are in firmware/build/); ConfigError if
    either is missing, saying how to build them."""
    elf = Path(firmware)
    sim = elf.parent / SIMULATOR
    for path in (elf, sim):
        if not path.is_file():
            raise ConfigError(
                f"--firmware: {path} does not exist: build it with `make -C firmware all sim` "
                "(Debian: apt-get install gcc-avr avr-libc simavr libsimavr-dev)"
            )
    return sim


def simulator_argv(
    sim: Path, firmware: str | Path, body: Body, fast: bool, pose_every_ms: float, control: int
) -> list[str]:
    """gridbot-sim's command line: the robot's body, how often it says its pose, the pipe
    it reads its control commands from."""
    return [
        str(sim),
        *(["--fast"] if fast else []),
        *("--gain-left", repr(body.gain_left), "--gain-right", repr(body.gain_right)),
        *("--slip", repr(body.slip), "--seed", str(body.seed)),
        *("--pose-every", repr(pose_every_ms), "--control", str(control)),
        str(firmware),
    ]


class SimulatedRobot:
    """One gridbot-sim process: write UART bytes, read what the firmware sends, ask its pose."""

    def __init__(
        self,
        firmware: str | Path,
        body: Body = Body(),
        *,
        fast: bool = False,
        pose_every_ms: float = 100.0,
        simulator: Path | None = None,
    ) -> None:
        sim = simulator or simulator_for(firmware)
        control_read, control_write = os.pipe()
        argv = simulator_argv(sim, firmware, body, fast, pose_every_ms, control_read)
        try:
            self.proc = subprocess.Popen(
                argv,
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                pass_fds=(control_read,),
            )
        finally:
            os.close(control_read)
        self._control = control_write
        assert self.proc.stdout is not None and self.proc.stdin is not None
        os.set_blocking(self.proc.stdout.fileno(), False)
        self._changed = threading.Condition()
        self.pose: Pose | None = None
        self.poses = 0  # pose lines seen
        self.stats: SimStats | None = None
        self.errors: list[str] = []
        self.resets: list[tuple[str, float]] = []  # (pin or watchdog, simulated ms) each
        self.hung_at_ms: float | None = None  # when `hang` stopped the program
        self.other: list[str] = []  # the simulator's other lines (peek, its loader's)
        self._reader = threading.Thread(target=self._read_side_channel, daemon=True)
        self._reader.start()

    def fileno(self) -> int:
        assert self.proc.stdout is not None
        return self.proc.stdout.fileno()

    def write(self, data: bytes) -> None:
        """Bytes onto the robot's serial line (they reach the firmware at 9600 baud)."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write(data)
            self.proc.stdin.flush()
        except (BrokenPipeError, ValueError):
            self.errors.append("the simulator is gone")

    def read(self) -> bytes:
        """What the firmware sent since the last read (b"" if nothing)."""
        try:
            return os.read(self.fileno(), 4096)
        except (BlockingIOError, OSError):
            return b""

    def control(self, line: str) -> None:
        try:
            os.write(self._control, line.encode() + b"\n")
        except OSError:
            self.errors.append("the simulator is gone")

    def reset(self) -> None:
        """The MCU's reset: the firmware starts again and says HELLO."""
        self.control("reset")

    def hang(self) -> None:
        """The program stops in an endless loop with its interrupts off (a firmware bug):
        only the firmware's watchdog brings it back, and then it says HELLO."""
        self.control("hang")

    def place(self, x_mm: float, y_mm: float, theta_deg: float) -> None:
        self.control(f"place {x_mm!r} {y_mm!r} {theta_deg!r}")

    def set_gains(self, left: float, right: float) -> None:
        """Each wheel's speed over the nominal (a motor's gain error)."""
        self.control(f"gains {left!r} {right!r}")

    def ask_pose(self, timeout_s: float = 5.0) -> Pose:
        """The pose now (a fresh report from the simulator)."""
        with self._changed:
            seen = self.poses
            self.control("pose")
            if not self._changed.wait_for(lambda: self.poses > seen, timeout_s):
                raise TimeoutError("the simulator sent no pose")
            assert self.pose is not None
            return self.pose

    def ask_stats(self, timeout_s: float = 5.0) -> SimStats:
        with self._changed:
            self.stats = None
            self.control("stats")
            if not self._changed.wait_for(lambda: self.stats is not None, timeout_s):
                raise TimeoutError("the simulator sent no stats")
            assert self.stats is not None
            return self.stats

    def _read_side_channel(self) -> None:
        assert self.proc.stderr is not None
        for raw in self.proc.stderr:
            words = raw.decode(errors="replace").split()
            with self._changed:
                if words[:1] == ["pose"] and len(words) >= 5:
                    self.pose = Pose(*(float(w) for w in words[1:5]))
                    self.poses += 1
                elif words[:1] == ["stats"] and len(words) == 5:
                    s, w, idle, resets = words[1:]
                    self.stats = SimStats(float(s), float(w), float(idle), int(resets))
                elif words[:1] == ["reset"] and len(words) == 3:
                    self.resets.append((words[1], float(words[2])))
                elif words[:1] == ["hung"] and len(words) == 2:
                    self.hung_at_ms = float(words[1])
                elif words[:1] == ["error"]:
                    self.errors.append(" ".join(words[1:]))
                elif words:
                    self.other.append(" ".join(words))
                self._changed.notify_all()

    def close(self, timeout_s: float = 5.0) -> int:
        """End of the serial line ends the simulator; killed if it does not stop."""
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            with contextlib.suppress(BrokenPipeError):
                self.proc.stdin.close()
        try:
            code = self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            code = self.proc.wait()
        os.close(self._control)
        self._reader.join(timeout_s)
        for stream in (self.proc.stdout, self.proc.stderr):
            if stream is not None:
                stream.close()
        return code


def seeded_body(name: str, wheel_error: float, seed: int) -> Body:
    """A robot's wheel gains drawn in 1 ± `wheel_error`, the same for a name and seed."""
    rng = random.Random(f"{seed}:{name}")
    left = 1.0 + rng.uniform(-wheel_error, wheel_error)
    right = 1.0 + rng.uniform(-wheel_error, wheel_error)
    return Body(left, right, slip=0.01, seed=rng.randrange(1 << 30))


@dataclass
class FirmwareGrid:
    """A grid robot of the emulated radio that is the firmware in simavr.

    Its body is put on the cell of its first START, facing its heading, as a lab places its
    robots; then only the firmware moves it. `cell()` is the cell the firmware last said it
    stands on (STARTED, DONE), `stands()` the cell nearest its true pose.
    """

    config: RobotConfig
    robot: SimulatedRobot
    cell_mm: float = CELL_MM
    decoder: GridStreamDecoder = field(default_factory=GridStreamDecoder)
    _watch: GridStreamDecoder = field(default_factory=GridStreamDecoder)
    placed: bool = False
    believed: tuple[int, int] = (0, 0)
    moves_done: int = 0
    hellos: int = 0  # boots: power-on and every reset
    dones_since_hello: int = 0  # DONEs since its last boot: it got a START again and played
    final: tuple[float, float] | None = None  # where it stood when the simulator stopped
    stats: SimStats | None = None  # and its simulated time, wall time and idle fraction
    pending: bytearray = field(default_factory=bytearray)  # bytes for the next RF packet
    last_byte_at: float = 0.0
    uart_noise: float = 0.0  # a delivery is preceded by a burst of garbage on the UART
    rng: random.Random = field(default_factory=random.Random)
    noise_bytes: int = 0

    def receive(self, data: bytes, at: float) -> list[tuple[float, bytes]]:
        """Bytes from the radio onto the firmware's UART; its answers come by `pump`."""
        del at
        for message in self._watch.feed(data):
            if isinstance(message, GridStart) and not self.placed:
                self.placed = True
                self.robot.place(
                    message.x * self.cell_mm, message.y * self.cell_mm, 45.0 * message.heading
                )
        if self.uart_noise and self.rng.random() < self.uart_noise:
            burst = bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(1, 9)))
            self.noise_bytes += len(burst)
            data = burst + data
        self.robot.write(data)
        return []

    def pump(self, now: float) -> bytes:
        """An RF packet of what the firmware sent, once its UART has been quiet for the
        radio's packetization timeout (as a transparent XBee does), else b"". Notes the
        cell the firmware says it stands on."""
        data = self.robot.read()
        if data:
            self.pending += data
            self.last_byte_at = now
        if not self.pending or (
            now - self.last_byte_at < PACKET_GAP_S and len(self.pending) < MAX_PACKET
        ):
            return b""
        data, self.pending = bytes(self.pending[:MAX_PACKET]), self.pending[MAX_PACKET:]
        for message in self.decoder.feed(data):
            if isinstance(message, GridStarted | GridDone):
                self.believed = (message.x, message.y)
            if isinstance(message, GridDone):
                self.moves_done += 1
                self.dones_since_hello += 1
            if isinstance(message, GridHello):
                self.hellos += 1
                self.dones_since_hello = 0
        return data

    def reboot(self) -> None:
        self.robot.reset()

    def hang(self) -> None:
        self.robot.hang()

    def watchdog_resets(self) -> int:
        return sum(kind == "watchdog" for kind, _ in self.robot.resets)

    def cell(self) -> tuple[int, int]:
        return self.believed

    def stands(self) -> tuple[float, float]:
        """The true pose in cells (a fresh report, or the last one if none comes)."""
        if self.final is not None:
            return self.final
        try:
            pose = self.robot.ask_pose(timeout_s=1.0)
        except TimeoutError:
            pose = self.robot.pose or Pose(0, 0, 0, 0)
        return pose.x_mm / self.cell_mm, pose.y_mm / self.cell_mm

    def close(self) -> None:
        if self.final is None:
            self.final = self.stands()
            with contextlib.suppress(TimeoutError):
                self.stats = self.robot.ask_stats(timeout_s=1.0)
            self.robot.close()


def firmware_grid(
    config: RobotConfig,
    firmware: str,
    wheel_error: float = 0.0,
    seed: int = 0,
    uart_noise: float = 0.0,
) -> FirmwareGrid:
    """The robot `config` names, as the firmware in simavr with seeded wheel gain errors
    (and, with `uart_noise`, bursts of garbage before the bytes its radio delivers)."""
    body = seeded_body(config.name, wheel_error, seed)
    rng = random.Random(f"noise:{seed}:{config.name}")
    return FirmwareGrid(config, SimulatedRobot(firmware, body), uart_noise=uart_noise, rng=rng)
