"""The robot config file: the shipped example loads, every mistake is a ConfigError that says
what to fix, and `chaincatch emulate-radio` serves it and stops on SIGINT/SIGTERM."""

from __future__ import annotations

import signal
from pathlib import Path
from typing import Any

import pytest
from process_cases import run_cli, started

from chaincatch.errors import ConfigError
from chaincatch.gateway.config import MAX_ROBOTS, load_radio_config, radio_config_from_dict
from chaincatch.gateway.gateway import Gateway

EXAMPLE = Path(__file__).resolve().parents[1] / "deploy" / "robots.example.toml"


def test_the_shipped_example_loads() -> None:
    cfg = load_radio_config(EXAMPLE)
    assert [r.name for r in cfg.robots] == [f"robot-{i}" for i in range(6)]
    assert cfg.frames == "series1" and cfg.baud == 9600
    fb = cfg.robot("robot-0")
    assert fb.driver == "firebird" and fb.address16 == 1 and fb.calibration.cell_cm == 2.93
    grid = cfg.robot("robot-5")
    assert grid.driver == "grid" and grid.address64 == 0x0013A20040A1B206


def good() -> dict[str, Any]:
    return {"robots": {"a": {"driver": "grid", "address16": 1}}}


def many(n: int) -> dict[str, Any]:
    """n more robots, each with an address of its own (good()'s is 1)."""
    return {f"r{i}": {"driver": "grid", "address16": i + 2} for i in range(n)}


def test_a_gateway_takes_as_many_robots_as_its_reports_are_built_for() -> None:
    data = good()
    data["robots"].update(many(MAX_ROBOTS - 1))
    assert len(radio_config_from_dict(data).robots) == MAX_ROBOTS


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(robots={}), "no robots"),
        (lambda d: d.update(extra=1), "unknown key"),
        (lambda d: d["robots"]["a"].update(drvier="grid"), "drvier"),
        (lambda d: d["robots"]["a"].pop("driver"), "needs driver"),
        (lambda d: d["robots"]["a"].update(driver="roomba"), "roomba"),
        (lambda d: d["robots"]["a"].pop("address16"), "address64 and/or address16"),
        (lambda d: d["robots"]["a"].update(address16="xyz"), "not a hex address"),
        (lambda d: d["robots"]["a"].update(address16=0x10000), "16 bits"),
        (lambda d: d["robots"]["a"].update(heading=9), "heading"),
        (lambda d: d["robots"]["a"].update(calibration={"speed_cm_s": 0}), "speed_cm_s"),
        (lambda d: d["robots"]["a"].update(calibration={"sped": 1}), "sped"),
        (lambda d: d["robots"].update(b={"driver": "grid", "address16": 1}), "share address16"),
        (lambda d: d.update(radio={"frames": "wifi"}), "series1"),
        (lambda d: d.update(radio={"max_attempts": 0}), "max_attempts"),
        (lambda d: d.update(radio={"retries": 3}), "retries"),
        (lambda d: d["robots"].update(many(1000)), "1001 robots; a game's one gateway drives"),
    ],
)
def test_mistakes_say_what_to_fix(change: Any, message: str) -> None:
    data = good()
    change(data)
    with pytest.raises(ConfigError, match=message):
        radio_config_from_dict(data)


def test_a_missing_or_broken_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_radio_config(tmp_path / "nope.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[robots\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_radio_config(broken)


def test_an_unknown_robot_name_is_refused() -> None:
    cfg = radio_config_from_dict(good())
    with pytest.raises(ConfigError, match=r"add \[robots.zz\]"):
        cfg.robot("zz")


@pytest.mark.timeout(30)
@pytest.mark.parametrize(
    ("where", "stop"), [(["--tcp", "0"], signal.SIGINT), (["--pty"], signal.SIGTERM)]
)
@pytest.mark.process
def test_emulate_radio_prints_its_url_serves_and_stops_on_a_signal(
    where: list[str], stop: signal.Signals
) -> None:
    argv = ["emulate-radio", "--robots", str(EXAMPLE), "--baud", "115200", *where]
    with started(*argv) as proc:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:") if "--tcp" in where else url
        cfg = load_radio_config(EXAMPLE)
        with Gateway.open(url, cfg, baud=115200) as gateway:
            gateway.start_game([("robot-4", 4, 5, 5, "escapee")])
            gateway.wait_cycle(0, timeout_s=10, robots=["robot-4"])
            assert ("robot-4", 0) in gateway.moves
        proc.send_signal(stop)
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert "emulated radio stopped" in err


@pytest.mark.process
def test_emulate_radio_refuses_a_bad_probability(tmp_path: Path) -> None:
    done = run_cli(
        "emulate-radio", "--robots", str(EXAMPLE), "--loss", "1.5", "--duration", "0.1", timeout=30
    )
    assert done.returncode == 2
    assert "not a probability" in done.stderr
