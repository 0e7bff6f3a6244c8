"""Six firmware robots in simavr behind the real gateway: `play --hardware emulated
--firmware` plays the game `simulate` plays, and every robot's true pose at the end is within
half a cell of its game cell; then the same with faults mid-game (an MCU reset, a program
that hangs until its watchdog resets it, lost frames so that DONEs are lost and MOVEs
retried, bursts of noise on the robots' UARTs).

Every process is real (coordinator, agents, gateway, emulated radio, six gridbot-sim), every
byte goes through the gateway's XBee API frames, and simulated time keeps to wall time.
"""

from __future__ import annotations

import re
from itertools import pairwise
from pathlib import Path

import pytest
from firmware_cases import built_firmware
from process_cases import run_cli

from chaincatch.coordinator.engine import simulate
from chaincatch.coordinator.rules import Cycle
from chaincatch.deploy.hardware_play import (
    HardwareOptions,
    play_with_emulated_radio,
    robots_toml,
)
from chaincatch.deploy.play import PlayOptions
from chaincatch.protocol.params import Params
from chaincatch.protocol.state import GameState

pytestmark = pytest.mark.integration

GAME = Params(agents=6, width=10, height=10, seed=2, max_steps=40)  # 4 cycles
STANDS = re.compile(
    r"robot (\S+): at \((\d+), (\d+)\), (\d+) DONE\(s\) sent, firmware in simavr, "
    r"stands at \((-?[\d.]+), (-?[\d.]+)\), (\d+) HELLO\(s\), (\d+) DONE\(s\) since the last, (\d+) watchdog"
)


def play_firmware(
    tmp_path: Path, faults: tuple[str, ...] = (), rebooted: tuple[str, ...] = ()
) -> tuple[str, dict[str, int], dict[str, tuple[int, int, int]]]:
    """The game with firmware robots, checked: simulate's game, every robot (but those
    reset mid-move: no one knows where they stopped) on its game cell by its own word and
    by its true pose. Returns the emulator's log, each robot's DONEs beyond its moves
    (DONEs answered again to a MOVE retried after its DONE was lost), and its boots (HELLOs,
    DONEs since the last, watchdog resets)."""
    build = built_firmware()
    positions: list[list[list[int]]] = []

    def on_start(state: GameState) -> None:
        positions.append(state.positions.tolist())

    def on_cycle(cycle: Cycle) -> None:
        positions.append(cycle.state.positions.tolist())

    hardware = HardwareOptions(
        firmware=str(build.elf),
        emulator_argv=("--wheel-error", "0.05", "--seed", "7", *faults),
        log_dir=str(tmp_path),
    )
    outcome, codes = play_with_emulated_radio(
        GAME, None, PlayOptions(), on_start, on_cycle, hardware=hardware
    )
    assert all(code == 0 for code in codes.values()), codes
    assert outcome.result == simulate(GAME)
    log = (tmp_path / "emulate-radio.log").read_text(encoding="utf-8")
    stood = {m[0]: m for m in STANDS.findall(log)}
    assert len(stood) == GAME.agents, log
    final = positions[-1]
    again, boots = {}, {}
    for i in range(GAME.agents):
        name, x, y, dones, sx, sy, hellos, since, watchdog = stood[f"robot-{i}"]
        boots[name] = (int(hellos), int(since), int(watchdog))
        moves = sum(a[i] != b[i] for a, b in pairwise(positions))
        again[name] = int(dones) - moves
        if name in rebooted:
            continue
        assert [int(x), int(y)] == final[i], (name, log)  # the firmware's own word
        off = ((float(sx) - final[i][0]) ** 2 + (float(sy) - final[i][1]) ** 2) ** 0.5
        assert off < 0.5, (name, off, log)  # and where it really stands
    return log, again, boots


def test_six_firmware_robots_play_the_game_simulate_plays(tmp_path: Path) -> None:
    _, again, boots = play_firmware(tmp_path)
    assert all(hellos == 1 for hellos, _, _ in boots.values()), boots  # power-on alone
    assert set(again.values()) == {0}, again  # one DONE a move


def test_the_game_goes_on_through_a_reset_a_hang_lost_dones_and_uart_noise(
    tmp_path: Path,
) -> None:
    faults: tuple[str, ...] = ("--reboot", "robot-2@2.5", "--hang", "robot-4@3.5")
    faults += ("--loss", "0.2", "--uart-noise", "0.3")
    log, again, boots = play_firmware(tmp_path, faults, rebooted=("robot-2", "robot-4"))
    hellos, since, watchdog = boots["robot-2"]
    assert hellos >= 2 and since > 0, boots  # reset (and HELLO to a MOVE), started, played on
    assert watchdog == 0, boots  # its reset pin, not its watchdog
    hellos, since, watchdog = boots["robot-4"]
    assert watchdog == 1 and hellos >= 2 and since > 0, boots  # the watchdog, then played on
    del again["robot-2"], again["robot-4"]
    assert max(again.values()) > 0, again  # a DONE was lost, the MOVE retried: moved once
    lost = re.search(r"lost_to_host=(\d+)", log)
    assert lost and int(lost[1]) > 0, log  # some statuses and DONEs never came back


def test_firmware_robots_filmed_by_the_synthetic_camera_play_the_game(tmp_path: Path) -> None:
    """The radio's truth of a firmware robot is its body in simavr (the simulator's last
    pose): the camera films it and the game is simulate's."""
    pytest.importorskip("cv2", reason="the synthetic camera needs the 'camera' extra")
    build = built_firmware()
    observed: list[dict[str, object]] = []
    hardware = HardwareOptions(
        firmware=str(build.elf), truth=True, camera=True, log_dir=str(tmp_path)
    )
    options = PlayOptions(on_observed=observed.append)
    outcome, codes = play_with_emulated_radio(GAME, None, options, hardware=hardware)
    assert all(code == 0 for code in codes.values()), (codes, tail(tmp_path))
    assert outcome.result == simulate(GAME)
    assert observed, tail(tmp_path)  # the camera saw the robots, and the trace says where


def tail(logs: Path) -> str:
    return "\n".join(f"{p.name}: {p.read_text()[-1500:]}" for p in sorted(logs.glob("*.log")))


def test_a_missing_firmware_is_one_line_and_exit_2(tmp_path: Path) -> None:
    robots = tmp_path / "robots.toml"
    robots.write_text(robots_toml(["robot-0"]), encoding="utf-8")
    missing = tmp_path / "gridbot.elf"
    for argv in (
        ["emulate-radio", "--robots", str(robots), "--tcp", "0", "--firmware", str(missing)],
        ["play", "--agents", "2", "--hardware", "emulated", "--firmware", str(missing)],
        ["play", "--agents", "2", "--firmware", str(missing)],
    ):
        done = run_cli(*argv, timeout=60)
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
        assert "make -C firmware" in lines[0] or "--hardware emulated" in lines[0], lines
