"""Strategy plugins: named by file, module or entry point, checked, and refused clearly."""

from __future__ import annotations

import json
import logging
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gamecases import state
from process_cases import run_cli, same_game_as_simulate, wait_for

from chaincatch.agent import plugins
from chaincatch.agent import strategies as S
from chaincatch.agent.node import AgentSettings, take_strategies
from chaincatch.coordinator.engine import simulate
from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.errors import ConfigError, StrategyError
from chaincatch.experiment.plan import chain_method, parse_names
from chaincatch.protocol.params import ESCAPEE_STRATEGIES, make_params

HERE = Path(__file__).parent
SAMPLE = HERE / "plugins" / "sample.py"
GAME: dict[str, Any] = {"agents": 6, "seed": 3, "max_steps": 200, "width": 30, "height": 30}


def sample(fn: str) -> str:
    return f"{SAMPLE}:{fn}"


def without_names(result: dict[str, Any]) -> dict[str, Any]:
    result = dict(result, escapee="", chain="")
    result["params"] = dict(result["params"], escapee="", chain="")
    return result


def test_a_file_plugin_plays_the_game_of_the_builtin_it_copies() -> None:
    builtin = simulate(make_params(**GAME, escapee="naive"))
    plugged = simulate(make_params(**GAME, escapee=sample("naive_terms")))
    assert plugged["escapee"] == sample("naive_terms")
    assert without_names(plugged) == without_names(builtin)
    assert builtin["catches"]


def test_a_module_plugin_and_a_chain_plugin(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(HERE / "plugins"))
    builtin = simulate(make_params(**GAME, escapee="naive", chain="tagging"))
    plugged = simulate(make_params(**GAME, escapee="naive", chain="sample:tagging_copy"))
    assert without_names(plugged) == without_names(builtin)


def test_a_plugin_may_choose_its_cells() -> None:
    s = state([(10, 10), (13, 10)], "ce")
    chosen = plugins.load(sample("naive_chosen")).costs(S.Candidates(s, np.array([1])))
    assert np.isfinite(chosen).sum() == 1


@pytest.mark.parametrize(
    ("fn", "says"),
    [
        ("raises", "raised RuntimeError: this plugin is broken on purpose"),
        ("wrong_shape", "has shape (1, 3), not (1, 8)"),
        ("nan", "NaN"),
        ("illegal_cell", "not a free neighbour cell"),
        ("nowhere", "has no 'nowhere'"),
    ],
)
def test_a_bad_plugin_is_an_error_that_names_it(fn: str, says: str) -> None:
    s = state([(10, 10), (13, 10)], "ce", escapee=sample(fn))
    with pytest.raises(StrategyError, match="strategy '.*sample.py:" + fn) as err:
        S.decide(s, [1])
    assert says in str(err.value)


@pytest.mark.process
def test_simulate_with_a_bad_plugin_exits_2_with_one_line(tmp_path: Path) -> None:
    done = run_cli("simulate", "--agents", "4", "--escapee", sample("nan"), "--json")
    assert done.returncode == 2
    assert done.stdout == ""
    assert done.stderr.count("\n") == 1 and "sample.py:nan" in done.stderr


@pytest.mark.parametrize(
    ("name", "says"),
    [
        ("no-such-plugin", "unknown escapee strategy 'no-such-plugin'"),
        ("missing.py:fn", "no file missing.py"),
        ("no_such_module:fn", "cannot import no_such_module"),
    ],
)
@pytest.mark.process
def test_unknown_names_exit_2_before_the_game(tmp_path: Path, name: str, says: str) -> None:
    done = run_cli("simulate", "--escapee", name, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert says in done.stderr and "Traceback" not in done.stderr


def test_names_accepted_everywhere_are_builtins_references_or_entry_points() -> None:
    assert make_params(escapee="pkg.mod:fn").escapee == "pkg.mod:fn"
    with pytest.raises(ConfigError, match=r"module:function or path/to/file\.py:function"):
        make_params(chain="nonesuch")
    assert parse_names("naive,x.py:f", ESCAPEE_STRATEGIES, "--escapees", lambda n: ":" in n)
    assert chain_method("x.py:f-any") == ("x.py:f", "any")
    assert chain_method("tagging-ends") == ("tagging", "ends")
    with pytest.raises(ConfigError, match="NAME-ends or NAME-any"):
        chain_method("x.py:f")


def test_an_agent_that_cannot_load_its_strategy_refuses_its_seat() -> None:
    p = make_params(escapee="missing.py:fn")
    with pytest.raises(StrategyError, match=r"robot 'fb1' cannot take its seat: .*missing\.py"):
        take_strategies(AgentSettings("g", "fb1"), p)
    take_strategies(AgentSettings("g", "fb1", escapee="naive"), p)  # its own strategy loads


@pytest.mark.process
def test_play_with_a_plugin_that_does_not_load_stops_before_starting(tmp_path: Path) -> None:
    done = run_cli("play", "--agents", "3", "--escapee", "missing.py:fn", cwd=tmp_path)
    assert done.returncode == 2 and "no file missing.py" in done.stderr


@pytest.mark.integration
def test_play_with_a_plugin_is_the_game_of_simulate(tmp_path: Path) -> None:
    game = ["--agents", "5", "--seed", "2", "--max-steps", "60", "--escapee", sample("naive_terms")]
    played = run_cli("play", *game, "--json", "--trace", str(tmp_path / "play.jsonl"))
    same_game_as_simulate(played, tmp_path / "play.jsonl", *game)


@pytest.mark.integration
def test_play_with_a_raising_plugin_misses_the_moves_and_logs_why(tmp_path: Path) -> None:
    game = ["--agents", "3", "--seed", "1", "--max-steps", "3", "--deadline", "1.5"]
    logs = tmp_path / "logs"
    played = run_cli(
        "play", *game, "--escapee", sample("raises"), "--json", "--agent-logs", str(logs)
    )
    assert played.returncode == 0, played.stderr
    result = json.loads(played.stdout)
    assert result["missed_moves"] == 2 * 3  # both escapees, every cycle
    logged = "".join(p.read_text() for p in logs.glob("*.log"))
    assert "misses its move of cycle 1: strategy" in logged and "raised RuntimeError" in logged


def test_the_agent_logs_a_plugin_error_and_sends_no_move(caplog: pytest.LogCaptureFixture) -> None:
    from chaincatch.agent.node import LastMove, Seat, answer_state
    from chaincatch.protocol.messages import StateMsg, encode, unpack

    p = make_params(agents=2, width=20, height=20, escapee=sample("raises"))
    s = state([(10, 10), (13, 10)], "ce", escapee=sample("raises"))
    sent: list[bytes] = []

    class Publisher:
        def publish(self, key: str, payload: bytes) -> None:
            sent.append(payload)

    seat = Seat(1, "t", p, s.names, "move")
    data = unpack(encode(StateMsg.of("g", s.__class__(p, 1, s.positions, s.roles))))
    with caplog.at_level(logging.WARNING):
        answer_state(Publisher(), seat, AgentSettings("g", "robot-1"), data, LastMove())  # type: ignore[arg-type]
    assert sent == []
    assert "misses its move of cycle" in caplog.text


@pytest.mark.integration
def test_a_robot_whose_plugin_is_missing_refuses_its_seat_over_zenoh(tmp_path: Path) -> None:
    """The coordinator (where the file is) sends the name; the agent (where it is not) refuses."""
    from chaincatch.deploy.processes import free_port

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    plugin_dir = tmp_path / "with"
    plugin_dir.mkdir()
    (plugin_dir / "mine.py").write_text(SAMPLE.read_text())
    elsewhere = tmp_path / "without"
    elsewhere.mkdir()
    game = ["--game", "refuse", "--agents", "2", "--robots", "a,b", "--max-steps", "2"]
    said = tmp_path / "coordinator.err"
    with said.open("wb") as err:
        coordinator = subprocess.Popen(
            chaincatch_argv("coordinator", *game, "--escapee", "mine.py:naive_terms",
                            "--listen", endpoint, "--join-timeout", "20", "--quiet"),
            cwd=plugin_dir, stdout=subprocess.DEVNULL, stderr=err,
        )  # fmt: skip
    try:
        agent = run_cli(
            "agent", "--robot", "b", "--game", "refuse", "--connect", endpoint,
            "--join-timeout", "20", timeout=60, cwd=elsewhere,
        )  # fmt: skip
        wait_for(  # the coordinator hears it, long before its timeout
            lambda: "declined its seat" in said.read_text(), "the declined seat", 10
        )
    finally:
        coordinator.terminate()
        coordinator.wait(timeout=30)
    assert agent.returncode == 2, agent.stderr
    assert "robot 'b' cannot take its seat: strategy 'mine.py:naive_terms'" in agent.stderr
    assert "no file mine.py" in agent.stderr
    assert "robot b declined its seat: robot 'b' cannot take its seat" in said.read_text()


@pytest.mark.process
def test_a_scenario_names_a_plugin(tmp_path: Path) -> None:
    from chaincatch.coordinator.scenario import load_scenario

    scenario = tmp_path / "s.toml"
    scenario.write_text(
        f'[arena]\nwidth = 20\nheight = 20\n[params]\nescapee = "{sample("naive_terms")}"\n'
        '[[agents]]\nx = 5\ny = 5\nrole = "catcher"\n[[agents]]\nx = 9\ny = 5\nrole = "escapee"\n'
    )
    given, _ = load_scenario(scenario)
    assert make_params(**given).escapee == sample("naive_terms")
    done = run_cli("simulate", "--scenario", str(scenario), "--max-steps", "20", "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["escapee"] == sample("naive_terms")
