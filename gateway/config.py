"""The robot config file: which radio address, driver and calibration each robot has.

A TOML file (read with `tomllib`; `deploy/robots.example.toml` is a commented example)::

    [radio]                    # optional: the base station and the link's patience
    frames = "series1"         # "series1" (802.15.4: 0x00/0x01/0x89) or "zigbee" (0x10/0x8B)
    baud = 9600
    status_timeout_s = 1.0     # no transmit status by then: the attempt failed
    max_attempts = 4           # attempts per transmission before the robot is unreachable
    backoff_s = 0.05           # first retry delay, doubled each retry up to backoff_max_s
    backoff_max_s = 1.0
    reply_timeout_s = 2.0      # grid robots: DONE expected by then after the radio ack
    job_timeout_s = 30.0       # a start or move that takes longer is reported failed
    queue_limit = 4            # moves waiting per robot

    [robots.fb1]
    driver = "firebird"        # or "grid"
    address64 = "0013A20040A1B2C3"   # hex string or integer; a 64- and/or a 16-bit address
    address16 = "0001"
    heading = 0                # start heading in 45° steps counter-clockwise from +x

    [robots.fb1.calibration]   # firebird only; docs/robots.md says how to measure
    cell_cm = 2.93
    speed_cm_s = 20.0
    turn_deg_s = 90.0

Unknown keys are errors (a typo must not be ignored); every error says what to fix.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, cast

from chaincatch.errors import ConfigError
from chaincatch.gateway.drivers import DRIVER_NAMES, Calibration, DriverName

FrameFlavour = Literal["series1", "zigbee"]
FRAME_FLAVOURS: tuple[FrameFlavour, ...] = ("series1", "zigbee")


@dataclass(frozen=True)
class RetryPolicy:
    """How patient the radio link is with one transmission, one reply and one move."""

    status_timeout_s: float = 1.0
    max_attempts: int = 4
    backoff_s: float = 0.05
    backoff_max_s: float = 1.0
    reply_timeout_s: float = 2.0
    job_timeout_s: float = 30.0
    queue_limit: int = 4

    def __post_init__(self) -> None:
        for f in fields(self):
            if not getattr(self, f.name) > 0:
                raise ConfigError(f"radio {f.name} must be > 0, got {getattr(self, f.name)}")

    def backoff(self, failures: int) -> float:
        """The delay before the retry that follows the `failures`-th failed attempt."""
        return float(min(self.backoff_s * 2 ** max(failures - 1, 0), self.backoff_max_s))


@dataclass(frozen=True)
class RobotConfig:
    """One robot behind the radio: its name in the game, address, driver and calibration."""

    name: str
    driver: DriverName
    address64: int | None = None
    address16: int | None = None
    heading: int = 0
    calibration: Calibration = field(default_factory=Calibration)

    def __post_init__(self) -> None:
        if self.address64 is None and self.address16 is None:
            raise ConfigError(f"robot {self.name!r} needs address64 and/or address16")
        if self.driver not in DRIVER_NAMES:
            raise ConfigError(
                f"robot {self.name!r}: driver {self.driver!r} is unknown, use one of "
                + ", ".join(DRIVER_NAMES)
            )
        if not 0 <= self.heading <= 7:
            raise ConfigError(f"robot {self.name!r}: heading must be 0..7 (45° steps)")


@dataclass(frozen=True)
class RadioConfig:
    """The whole file: the base station's settings and every robot."""

    robots: tuple[RobotConfig, ...]
    frames: FrameFlavour = "series1"
    baud: int = 9600
    policy: RetryPolicy = RetryPolicy()

    def robot(self, name: str) -> RobotConfig:
        for robot in self.robots:
            if robot.name == name:
                return robot
        raise ConfigError(f"robot {name!r} is not in the robot config file: add [robots.{name}]")


_RADIO_KEYS = {"frames", "baud"} | {f.name for f in fields(RetryPolicy)}
_ROBOT_KEYS = {"driver", "address64", "address16", "heading", "calibration"}


def _reject_unknown(where: str, table: dict[str, Any], known: set[str]) -> None:
    unknown = sorted(set(table) - known)
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )


def parse_address(where: str, value: Any, bits: int) -> int:
    """An address given as an integer or a hex string ("0013A200...", "0x0001")."""
    try:
        number = int(value, 16) if isinstance(value, str) else int(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {value!r} is not a hex address") from None
    if isinstance(value, bool) or not 0 <= number < 2**bits:
        raise ConfigError(f"{where}: {value!r} does not fit in {bits} bits")
    return number


def _calibration(name: str, table: Any) -> Calibration:
    if not isinstance(table, dict):
        raise ConfigError(f"robots.{name}.calibration must be a table")
    known = {f.name for f in fields(Calibration)}
    _reject_unknown(f"robots.{name}.calibration", table, known)
    try:
        return Calibration(**table)
    except TypeError as exc:
        raise ConfigError(f"robots.{name}.calibration: {exc}") from None


def _robot(name: str, table: Any) -> RobotConfig:
    if not isinstance(table, dict):
        raise ConfigError(f"robots.{name} must be a table, e.g. [robots.{name}]")
    _reject_unknown(f"robots.{name}", table, _ROBOT_KEYS)
    if "driver" not in table:
        raise ConfigError(f'robots.{name} needs driver = "firebird" or "grid"')
    addresses = {
        key: parse_address(f"robots.{name}.{key}", table[key], bits)
        for key, bits in (("address64", 64), ("address16", 16))
        if key in table
    }
    return RobotConfig(
        name=name,
        driver=table["driver"],
        heading=int(table.get("heading", 0)),
        calibration=_calibration(name, table.get("calibration", {})),
        **addresses,
    )


def radio_config_from_dict(data: dict[str, Any]) -> RadioConfig:
    """Validate a parsed robot config file."""
    _reject_unknown("robot config", data, {"radio", "robots"})
    radio = data.get("radio", {})
    _reject_unknown("[radio]", radio, _RADIO_KEYS)
    robots_table = data.get("robots", {})
    if not robots_table:
        raise ConfigError("robot config has no robots: add a [robots.NAME] table per robot")
    robots = tuple(_robot(name, table) for name, table in robots_table.items())
    _check_unique_addresses(robots)
    frames = radio.get("frames", "series1")
    if frames not in FRAME_FLAVOURS:
        raise ConfigError(f'[radio] frames = {frames!r}: use "series1" or "zigbee"')
    policy_keys = {f.name for f in fields(RetryPolicy)}
    try:
        policy = RetryPolicy(**{k: v for k, v in radio.items() if k in policy_keys})
    except TypeError as exc:
        raise ConfigError(f"[radio]: {exc}") from None
    return RadioConfig(robots, cast(FrameFlavour, frames), int(radio.get("baud", 9600)), policy)


def _check_unique_addresses(robots: tuple[RobotConfig, ...]) -> None:
    for key in ("address64", "address16"):
        seen: dict[int, str] = {}
        for robot in robots:
            address = getattr(robot, key)
            if address is None:
                continue
            if address in seen:
                raise ConfigError(
                    f"robots {seen[address]!r} and {robot.name!r} share {key} {address:x}: "
                    "every robot needs its own radio address"
                )
            seen[address] = robot.name


def load_radio_config(path: str | Path) -> RadioConfig:
    """Read and validate a robot config file."""
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(f"robot config file {path} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"robot config file {path} is not valid TOML: {exc}") from None
    return radio_config_from_dict(data)
