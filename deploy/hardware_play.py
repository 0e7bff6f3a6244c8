"""`chaincatch play --hardware emulated`: a whole game through coordinator, agents, gateway, radio.

`play_with_emulated_radio` is `deploy.play.play` with robots: it writes a robot config
for the game's agents (grid robots, our own firmware, unless a file is given), starts
`chaincatch emulate-radio` on a 127.0.0.1 TCP port (it prints the URL), and once the agents
run, `chaincatch gateway` for the game on the coordinator's endpoint; the coordinator, in
hardware mode (coordinator/hardware.py), waits for the gateway, then every cycle for its
moves-done report. Every process is real, every link loopback; each is stopped with
SIGINT (SIGKILL only after a grace period) and its exit code returned beside the agents'.

With no faults injected the game is the one `simulate` plays for the same options and seed:
the hardware wait only waits, it never changes a move. With `HardwareOptions(truth=True)` the
radio is started once the game has its id, on the game's network, and publishes its robots'
true poses on `chaincatch/<game>/emulator/truth` (what a synthetic camera films).

`play --hardware emulated --drift F` writes stock Fire Birds instead of grid robots (timed
open loop, their true speed and turn rate off their calibration by F/2 to F), on the game's
start cells (`--truth`: the radio says where they truly end). `--camera synthetic` adds
`chaincatch camera --source synthetic` on the game's network, filming the radio's truth with
every robot's marker (`marker = 4 + i` in the written file) in frames large enough for the
arena (`camera_frame_size`); the gateway brings strays back from its poses. A camera that
stops mid-game is a warning: the game goes on, its robots followed as without a camera.
"""

from __future__ import annotations

import importlib.util
import logging
import math
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

from chaincatch.coordinator.engine import Placement, start_game
from chaincatch.coordinator.hardware import HardwareSettings
from chaincatch.coordinator.node import Outcome
from chaincatch.coordinator.rules import Cycle
from chaincatch.deploy.play import AgentProcesses, PlayOptions, play
from chaincatch.deploy.processes import (
    Process,
    chaincatch_argv,
    log_dir,
    read_line,
    spawn,
    stop,
    wait_ready,
)
from chaincatch.errors import ConfigError, GameError
from chaincatch.gateway.config import MAX_ROBOTS, load_radio_config
from chaincatch.gateway.simavr_robot import simulator_for
from chaincatch.protocol import access
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import GameState
from chaincatch.protocol.transport import Inbox

log = logging.getLogger("chaincatch.hardware")

GATEWAY, EMULATOR, CAMERA = "gateway", "emulate-radio", "camera"
FIRST_MARKER, LAST_MARKER = 4, 49  # robots' ArUco ids in DICT_4X4_50 (0-3: the corners)
# the camera reads 99 % of rough frames' markers at 64 pixels a cell (docs/camera.md)
CAMERA_PIXELS_PER_CELL, CAMERA_MAX_SIDE = 64, 3840
# the synthetic camera renders and searches every frame on this machine: a few frames a
# second under load. The gateway tells a late frame by when it was taken (its clock set
# by the quickest frame), so the lag covers the camera's quickest delay from poses to
# frame (drawing and the marker search, 0.1-0.2 s here), not its worst; a cycle's moves
# wait longer than the gateway's default for a frame of the robots at rest, and a camera
# is not taken for stopped before 3 s without a frame (at a load of 14 here it sent none
# for over a second, twice in a game)
SYNTHETIC_CAMERA_PATIENCE = ("--camera-lag", "0.3", "--camera-look", "2", "--camera-stale", "3")
CAMERA_READY, CAMERA_START_S = "chaincatch camera: game", 60.0  # its first line; OpenCV loads
# emulated Fire Birds, quick: a cell in 0.05 s, 45 degrees in 0.0625 s
QUICK_FIREBIRD = {"cell_cm": 3.0, "speed_cm_s": 60.0, "turn_deg_s": 720.0, "settle_s": 0.02,
                  "tolerance_s": 0.5}  # fmt: skip


@dataclass(frozen=True)
class HardwareOptions:
    """The emulated radio and the gateway of a hardware game (plain values)."""

    baud: int = 115200
    barrier_timeout: float = 10.0  # seconds a cycle waits for the moves-done report
    start_timeout: float = 30.0  # seconds for the emulator's URL
    emulator_argv: tuple[str, ...] = ()  # faults: e.g. ("--reset-at", "2", "--tx-fail", "0.1")
    gateway_argv: tuple[str, ...] = ()
    log_dir: str | None = None  # the gateway's and the emulator's logs (default: temporary)
    firmware: str | None = None  # the grid robots run this ELF in simavr (gateway/simavr_robot.py)
    truth: bool = False  # the radio publishes its robots' true poses on the game's network
    firebirds: bool = False  # the written robot file: stock Fire Birds, not grid robots
    camera: bool = False  # `chaincatch camera --source synthetic` films the truth (needs truth)
    camera_argv: tuple[str, ...] = ()  # e.g. ("--look", "clean", "--fps", "10")


GATEWAY_DRAIN_S = 10.0  # the gateway's --drain: after game over, its robots finish, strays too
FIRMWARE_REPLY_TIMEOUT_S = 4.0  # a move on the encoders takes up to ~2 s (a half turn)


def hardware_options(
    firmware: str | None,
    drift: float | None = None,
    camera: str | None = None,
    seed: int = 0,
) -> HardwareOptions:
    """`play --hardware emulated [--firmware ELF] [--drift F] [--camera synthetic]`'s
    options (the game's `seed` seeds the drift and the camera's renderer); ConfigError if
    the firmware or its simulator is missing (it says how to build them), or for a
    drift of stock Fire Birds given to the firmware's grid robots."""
    if drift is not None and firmware is not None:
        raise ConfigError(
            "--drift miscalibrates stock Fire Birds; --firmware runs grid robots: give one"
        )
    if firmware is not None:
        simulator_for(firmware)
    if drift is not None and not 0 <= drift < 1:
        raise ConfigError(f"--drift {drift:g}: give a fraction from 0 to below 1, e.g. 0.2")
    if camera is not None and importlib.util.find_spec("cv2") is None:
        raise ConfigError("--camera synthetic needs OpenCV: pip install 'chaincatch[camera]'")
    drifting = ("--drift", f"{drift:g}", "--seed", str(seed)) if drift is not None else ()
    return HardwareOptions(
        firmware=firmware,
        emulator_argv=drifting,
        truth=drift is not None or camera is not None,  # the Fire Birds put on their cells
        firebirds=drift is not None,
        camera=camera is not None,
        camera_argv=("--seed", str(seed)),
    )


def robots_toml(
    names: Sequence[str],
    baud: int = 115200,
    reply_timeout_s: float = 1.0,
    *,
    firebirds: bool = False,
    markers: bool = False,
) -> str:
    """A robot config file with one grid robot per name (16-bit addresses 1, 2, ...);
    `firebirds`: stock Fire Birds (`QUICK_FIREBIRD`'s calibration) instead; `markers`: each
    robot its ArUco marker, 4, 5, ... (ConfigError beyond DICT_4X4_50's 49)."""
    if markers and len(names) > LAST_MARKER - FIRST_MARKER + 1:
        raise ConfigError(
            f"--camera synthetic: {len(names)} robots; the camera's markers (ArUco "
            f"DICT_4X4_50, ids {FIRST_MARKER}-{LAST_MARKER}) tell at most "
            f"{LAST_MARKER - FIRST_MARKER + 1} apart: play with fewer agents"
        )
    lines = [
        "# written by chaincatch play --hardware emulated",
        "[radio]",
        'frames = "series1"',
        f"baud = {int(baud)}",
        "status_timeout_s = 0.5",
        f"reply_timeout_s = {float(reply_timeout_s)}",
        "",
    ]
    for i, name in enumerate(names):
        lines += [f'[robots."{name}"]', f'driver = "{"firebird" if firebirds else "grid"}"']
        lines += [f"address16 = {i + 1}", *([f"marker = {FIRST_MARKER + i}"] if markers else [])]
        if firebirds:
            lines += [f'[robots."{name}".calibration]']
            lines += [f"{key} = {value}" for key, value in QUICK_FIREBIRD.items()]
        lines += [""]
    return "\n".join(lines)


def camera_frame_size(width: int, height: int) -> tuple[int, int]:
    """The synthetic camera's frame for a `width` x `height` arena: some
    `CAMERA_PIXELS_PER_CELL` a cell (a marker it reads on rough frames), in multiples of 16
    pixels, at most `CAMERA_MAX_SIDE` a side (a larger arena's markers may be missed:
    warned)."""
    from chaincatch.camera.synthetic import CLEAN, MARGIN  # the camera extra: checked before

    def side(cells: int) -> int:
        wanted = CAMERA_PIXELS_PER_CELL * (cells + 2 * MARGIN) / CLEAN.fill
        return min(16 * math.ceil(wanted / 16), CAMERA_MAX_SIDE)

    size = side(width), side(height)
    if CAMERA_MAX_SIDE in size:
        log.warning(
            "--camera synthetic: a %d x %d arena in %d x %d frames gives its markers too few "
            "pixels: the camera may not see every robot (play a smaller arena)",
            width, height, *size,
        )  # fmt: skip
    return size


def read_url(proc: Process, timeout_s: float) -> str:
    """The first line the emulator prints (its URL), waiting at most `timeout_s`."""
    return read_line(proc, timeout_s, EMULATOR)


@contextmanager
def emulated_radio(
    robots_file: str, hardware: HardwareOptions, python: str, logs: Path, codes: dict[str, int]
) -> Iterator[str]:
    """`chaincatch emulate-radio` on a free 127.0.0.1 port; its URL. Stopped on exit."""
    argv = chaincatch_argv(
        EMULATOR,
        "--robots",
        robots_file,
        "--tcp",
        "0",
        "--baud",
        str(hardware.baud),
        *hardware.emulator_argv,
        *(("--firmware", hardware.firmware) if hardware.firmware else ()),
        python=python,
    )
    proc = spawn(argv, logs / f"{EMULATOR}.log", stdout=subprocess.PIPE)
    try:
        yield read_url(proc, hardware.start_timeout)
    finally:
        codes[EMULATOR] = stop(proc)
        assert proc.stdout is not None
        proc.stdout.close()


def camera_ready(proc: Process, log_file: Path, timeout_s: float) -> bool:
    """Wait for the camera's first line (its session is open: it films from the game's
    start), at most `timeout_s`; a camera not ready is a warning, never the game's end."""
    if wait_ready(proc, log_file, CAMERA_READY, timeout_s):
        return True
    code = proc.poll()
    why = f"not ready in {timeout_s:g} s" if code is None else f"exit code {code}"
    log.warning(
        "the camera is not filming (%s; its log: %s): the game goes on without it",
        why,
        log_file,
    )
    return False


@contextmanager
def camera_process(argv: list[str], logs: Path, codes: dict[str, int]) -> Iterator[Process]:
    """`chaincatch camera`, watched: one that stops mid-game is a warning and the game goes
    on (the gateway follows the robots as without a camera); its exit code then is not a
    failure of the game's parts."""
    proc = spawn(argv, logs / f"{CAMERA}.log")
    camera_ready(proc, logs / f"{CAMERA}.log", CAMERA_START_S)
    over = threading.Event()

    def watch() -> None:
        while not over.wait(0.2):
            if proc.poll() is not None:
                log.warning(
                    "the camera stopped mid-game (exit code %s; its log: %s): the game goes "
                    "on, its robots followed as without a camera",
                    proc.returncode, logs / f"{CAMERA}.log",
                )  # fmt: skip
                return

    watcher = threading.Thread(target=watch, name="camera-watch", daemon=True)
    watcher.start()
    try:
        yield proc
    finally:
        over.set()
        watcher.join()
        if proc.poll() is None:
            codes[CAMERA] = stop(proc)


@contextmanager
def gateway_process(argv: list[str], logs: Path, codes: dict[str, int]) -> Iterator[Process]:
    """`chaincatch gateway`; on exit it may finish the game (it leaves on game over)."""
    proc = spawn(argv, logs / f"{GATEWAY}.log")
    try:
        yield proc
    finally:
        try:
            proc.wait(timeout=15.0)  # the robots finish the last cycle, then it leaves
        except subprocess.TimeoutExpired:
            log.warning("the gateway did not leave after the game: stopping it")
        codes[GATEWAY] = stop(proc)


def play_with_emulated_radio(
    params: Params,
    placement: Placement | None = None,
    options: PlayOptions | None = None,
    on_start: Callable[[GameState], None] | None = None,
    on_cycle: Callable[[Cycle], None] | None = None,
    inbox: Inbox | None = None,
    robots_file: str | None = None,
    hardware: HardwareOptions | None = None,
    on_ready: Callable[[str, str, AgentProcesses], None] | None = None,
) -> tuple[Outcome, dict[str, int]]:
    """`play` with every move sent through `chaincatch gateway` and the emulated radio.

    The exit codes are the agents' and those of "gateway" and "emulate-radio";
    `on_ready(game, endpoint, agents)` is called once the gateway is started (tests listen
    there; `--monitor` serves its page);
    the outcome's `robots` counts what the gateway's reports said.
    """
    options, hardware = options or PlayOptions(), hardware or HardwareOptions()
    if hardware.camera:  # the camera films the radio's truth
        hardware = replace(hardware, truth=True)
    names = start_game(params, placement).names
    check_robot_count(len(names))
    codes: dict[str, int] = {}
    with ExitStack() as stack:
        logs = stack.enter_context(log_dir(hardware.log_dir, "chaincatch-hw-"))
        robots_file = robots_file or write_robot_file(logs, names, hardware)
        rig = Rig(stack, params, options, hardware, logs, codes, robots_file)
        if not hardware.truth:  # else started once the game has its id (Rig.start)
            rig.url = rig.radio_up()

        def gateway_up(game: str, endpoint: str, agents: AgentProcesses) -> None:
            rig.start(game, endpoint, agents)
            if on_ready is not None:
                on_ready(game, endpoint, agents)

        played = with_robots(options, hardware, robots_file, names)
        outcome, agent_codes = play(
            params, placement, played, on_start, on_cycle, inbox, gateway_up
        )
        stack.close()
        if outcome.robots is not None:
            print(outcome.robots.line(), file=sys.stderr, flush=True)
    if GATEWAY not in codes:
        raise GameError("the gateway never started: see the log above")
    return outcome, {**agent_codes, **codes}


def with_robots(
    options: PlayOptions, hardware: HardwareOptions, robots_file: str, names: Sequence[str]
) -> PlayOptions:
    """`options` for a game with robots: each cycle waits for the robots of the file that
    play, and the network stays while the gateway brings them onto their last cells."""
    robots = [r.name for r in load_radio_config(robots_file).robots if r.name in names]
    waiting = HardwareSettings(hardware.barrier_timeout, robots=frozenset(robots))
    return replace(options, hardware=waiting, linger=GATEWAY_DRAIN_S + 2.0)


def check_robot_count(robots: int) -> None:
    if robots > MAX_ROBOTS:
        raise ConfigError(
            f"--hardware emulated: {robots} robots; a game's one gateway drives at most "
            f"{MAX_ROBOTS}: play with --agents {MAX_ROBOTS} or fewer"
        )


def write_robot_file(logs: Path, names: Sequence[str], hardware: HardwareOptions) -> str:
    """The robot file of the game's robots, written in `logs`: its path."""
    path = logs / "robots.toml"
    reply_s = FIRMWARE_REPLY_TIMEOUT_S if hardware.firmware else 1.0
    written = robots_toml(
        names, hardware.baud, reply_s, firebirds=hardware.firebirds, markers=hardware.camera
    )
    path.write_text(written, encoding="utf-8")
    return str(path)


def joins_of(agents: AgentProcesses, endpoint: str, part: str) -> tuple[str, ...]:
    """How `part` joins the game's network: as the agents' network says, else `endpoint`."""
    network = agents.network.options_of(part) if agents.network else None
    return tuple(network.argv()) if network else ("--connect", endpoint)


@dataclass
class Rig:
    """The emulated hardware of one game: the radio, the camera and the gateway, each
    entered into `stack` (stopped with it), their exit codes in `codes`."""

    stack: ExitStack
    params: Params
    options: PlayOptions
    hardware: HardwareOptions
    logs: Path
    codes: dict[str, int]
    robots_file: str
    url: str = ""  # the emulated radio's serial port, once it runs

    def radio_up(self, extra: tuple[str, ...] = ()) -> str:
        told = replace(self.hardware, emulator_argv=(*self.hardware.emulator_argv, *extra))
        radio = emulated_radio(self.robots_file, told, self.options.python, self.logs, self.codes)
        return self.stack.enter_context(radio)

    def start(self, game: str, endpoint: str, agents: AgentProcesses) -> None:
        """Once the game has its id: the radio that publishes its truth on the game's
        network (if asked), the camera (before the gateway, which it outlives: the last
        checks), the gateway."""
        joins = joins_of(agents, endpoint, GATEWAY)
        if self.hardware.truth:
            truth = joins_of(agents, endpoint, access.EMULATOR)  # its own credential, if any
            self.url = self.radio_up(("--truth", "--game", game, *truth))
        if self.hardware.camera:
            filming = self.camera_argv(game, joins_of(agents, endpoint, CAMERA))
            self.stack.enter_context(camera_process(filming, self.logs, self.codes))
        gateway = self.gateway_argv(game, joins)
        self.stack.enter_context(gateway_process(gateway, self.logs, self.codes))

    def camera_argv(self, game: str, joins: tuple[str, ...]) -> list[str]:
        width, height = self.params.width, self.params.height
        frame = "x".join(map(str, camera_frame_size(width, height)))
        return chaincatch_argv(
            CAMERA, "--source", "synthetic", "--robots", self.robots_file,
            "--width", str(width), "--height", str(height), "--frame-size", frame,
            "--game", game, *joins, *self.hardware.camera_argv, python=self.options.python,
        )  # fmt: skip

    def gateway_argv(self, game: str, joins: tuple[str, ...]) -> list[str]:
        patience = SYNTHETIC_CAMERA_PATIENCE if self.hardware.camera else ()
        return chaincatch_argv(
            GATEWAY, "--port", self.url, "--robots", self.robots_file, "--game", game, *joins,
            *patience, *self.hardware.gateway_argv, python=self.options.python,
        )  # fmt: skip
