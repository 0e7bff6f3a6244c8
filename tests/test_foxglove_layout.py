"""docs/foxglove-layout.json: valid JSON, generated, naming only what a recording has."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mcap_cases import on, read_mcap, topics

from chaincatch.cli import main
from chaincatch.monitor.foxglove_layout import layout
from chaincatch.protocol.foxglove_frames import SCENE_FRAME

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"


def panels(node: Any) -> Iterator[dict[str, Any]]:
    if isinstance(node, dict):
        if node.get("type") == "panel":
            yield node
        for value in node.values():
            yield from panels(value)
    elif isinstance(node, list):
        for value in node:
            yield from panels(value)


def named_topics(panel: dict[str, Any]) -> set[str]:
    config = panel["config"]
    named = set(config.get("topics", {}))
    if "topicToRender" in config:
        named.add(config["topicToRender"])
    named |= {path["value"].split(".", 1)[0] for path in config.get("paths", [])}
    return named


def test_the_layout_is_json_and_what_the_generator_writes() -> None:
    written = json.loads(LAYOUT.read_text())
    assert written == layout(), (
        "docs/foxglove-layout.json is stale: "
        "python -m chaincatch.monitor.foxglove_layout > docs/foxglove-layout.json"
    )
    kinds = sorted(p["panelType"] for p in panels(written))
    assert kinds == ["Log", "Plot", "Plot", "ThreeDee"]


def test_the_layout_names_only_channels_and_fields_a_recording_has(tmp_path: Path) -> None:
    mcap = tmp_path / "game.mcap"
    assert main(["simulate", "--agents", "6", "--seed", "2", "--quiet", "--mcap", str(mcap)]) == 0
    recorded = topics(mcap)
    written = json.loads(LAYOUT.read_text())
    every = set().union(*(named_topics(p) for p in panels(written)))
    assert every == {"/scene", "/catches", "/state"}
    assert every <= set(recorded)
    state = on(read_mcap(mcap), "/state")[-1]
    for panel in panels(written):
        for path in panel["config"].get("paths", []):
            topic, field = path["value"].split(".", 1)
            assert topic == "/state" and isinstance(state[field], int), path
    three_d = next(p for p in panels(written) if p["panelType"] == "ThreeDee")
    assert three_d["config"]["followTf"] == SCENE_FRAME
    log = next(p for p in panels(written) if p["panelType"] == "Log")
    assert recorded[log["config"]["topicToRender"]] == ("protobuf", "foxglove.Log")
