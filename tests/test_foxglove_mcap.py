"""MCAP recordings (`--mcap`, `chaincatch export`), read back with the independent `mcap` reader.

Every cycle of the game must be there, in order, on /state and /scene, with the trace's
positions, roles and chain; every catch and rejected catch on /catches in the rules' order;
the result once at the end; the message times on the fixed 0.1 s timeline for `simulate`
and `export`, and increasing wall times for `play`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest
from mcap_cases import Read, check_against_trace, on, read_mcap, topics, trace_lines
from process_cases import run_cli

from chaincatch.cli import main
from chaincatch.errors import ConfigError
from chaincatch.protocol.foxglove_frames import PERIOD_NS, TOPICS, require_foxglove

GAME = ["--agents", "8", "--seed", "5", "--catch-by", "any", "--chain", "variance"]


def simulate(tmp_path: Path, game: list[str]) -> tuple[list[Read], list[dict[str, Any]]]:
    mcap, trace = tmp_path / "game.mcap", tmp_path / "game.jsonl"
    code = main(["simulate", *game, "--quiet", "--mcap", str(mcap), "--trace", str(trace)])
    assert code == 0
    return read_mcap(mcap), trace_lines(trace)


def test_simulate_records_every_cycle_and_catch_in_order_on_a_fixed_timeline(
    tmp_path: Path,
) -> None:
    messages, lines = simulate(tmp_path, GAME)
    assert set(topics(tmp_path / "game.mcap")) == set(TOPICS)
    assert topics(tmp_path / "game.mcap")["/scene"] == ("protobuf", "foxglove.SceneUpdate")
    assert topics(tmp_path / "game.mcap")["/catches"] == ("protobuf", "foxglove.Log")
    check_against_trace(messages, lines)
    assert lines[-1]["catches"], "the case must have catches"
    for read in messages:
        if read.topic in ("/state", "/robots"):
            assert read.log_time == read.body["step"] * PERIOD_NS
    last = lines[-2]["step"]
    assert [m.log_time for m in messages if m.topic == "/result"] == [(last + 1) * PERIOD_NS]
    logs = [m for m in messages if m.topic == "/catches"]
    first = lines[-1]["catches"][0]["step"]
    assert logs[0].log_time == first * PERIOD_NS
    assert logs[0].body.timestamp.seconds * 10**9 + logs[0].body.timestamp.nanos == logs[0].log_time


def test_rejected_catches_are_warnings_in_the_rules_order(tmp_path: Path) -> None:
    messages, lines = simulate(tmp_path, GAME)
    assert lines[-1]["rejected_catches"], "the case must have rejected catches"
    check_against_trace(messages, lines)
    warnings = [log for log in on(messages, "/catches") if log.name == "rejected"]
    assert len(warnings) == len(lines[-1]["rejected_catches"])


def test_the_scene_has_the_walls_the_chain_and_the_leader(tmp_path: Path) -> None:
    messages, lines = simulate(tmp_path, GAME)
    header = lines[0]
    scene = on(messages, "/scene")[-1]
    walls = next(e for e in scene.entities if e.id == "walls")
    sizes = sorted((round(c.size.x), round(c.size.y)) for c in walls.cubes)
    w, h = header["width"], header["height"]
    assert sizes == sorted([(w, 1), (w, 1), (1, h - 2), (1, h - 2)])
    chain = next(e for e in scene.entities if e.id == "chain")
    assert len(chain.lines[0].points) == len(lines[-2]["chain"])  # the chain's line
    assert {e.frame_id for e in scene.entities} == {"arena"}


def test_export_writes_the_same_messages_as_simulate(tmp_path: Path) -> None:
    messages, _ = simulate(tmp_path, GAME)
    exported = tmp_path / "exported.mcap"
    assert main(["export", str(tmp_path / "game.jsonl"), "--mcap", str(exported)]) == 0
    again = read_mcap(exported)

    def plain(reads: list[Read]) -> list[tuple[str, int, Any]]:
        out = []
        for r in reads:
            body = r.body.SerializeToString() if hasattr(r.body, "SerializeToString") else r.body
            if isinstance(body, dict):
                body = {k: v for k, v in body.items() if k != "game"}
            out.append((r.topic, r.log_time, body))
        return out

    assert plain(again) == plain(messages)
    assert {s["game"] for s in on(again, "/state")} == {"game"}  # the trace's file name


@pytest.mark.process
def test_export_of_a_broken_trace_is_one_line_and_exit_2(tmp_path: Path) -> None:
    trace = tmp_path / "broken.jsonl"
    trace.write_text('{"type": "step"}\n')
    run = run_cli("export", str(trace), "--mcap", str(tmp_path / "x"), timeout=60)
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "header" in run.stderr
    assert not (tmp_path / "x").exists()


@pytest.mark.process
def test_an_mcap_file_in_a_missing_folder_is_one_line_and_exit_2(tmp_path: Path) -> None:
    run = run_cli("simulate", "--mcap", str(tmp_path / "no" / "x.mcap"), timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and "folder that exists" in run.stderr
    assert run.stdout == ""


def test_without_foxglove_sdk_the_error_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "foxglove", None)
    with pytest.raises(ConfigError, match=r"chaincatch\[foxglove\]"):
        require_foxglove()


@pytest.mark.integration
def test_play_records_the_live_game_at_wall_time_with_each_robot(tmp_path: Path) -> None:
    mcap, trace = tmp_path / "play.mcap", tmp_path / "play.jsonl"
    run = run_cli(
        "play", *GAME, "--max-steps", "120", "--mcap", str(mcap), "--trace", str(trace), "--json"
    )
    assert run.returncode == 0, run.stderr
    messages, lines = read_mcap(mcap), trace_lines(trace)
    check_against_trace(messages, lines)
    assert json.loads(run.stdout) == {k: v for k, v in lines[-1].items() if k != "type"}
    times = [m.log_time for m in messages if m.topic == "/state"]
    assert times == sorted(times) and times[-1] - times[0] > 0
    assert times[0] > 1_600_000_000 * 10**9  # wall time, not the fixed timeline
    names = [a["name"] for a in lines[0]["agents"]]
    for robots in on(messages, "/robots")[1:]:
        assert [r["name"] for r in robots["robots"]] == names
        assert {r["presence"] for r in robots["robots"]} == {"alive"}
        assert all(isinstance(r["decision_ms"], float) for r in robots["robots"])
