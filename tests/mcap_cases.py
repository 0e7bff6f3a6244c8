"""Reading an MCAP recording back with the `mcap` library (not the writer's), for the tests.

Each message is decoded by its channel's own encoding and schema: JSON as JSON, protobuf
through the FileDescriptorSet the file carries (google.protobuf), so the checks see what
Foxglove would see.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message
from mcap.reader import make_reader
from mcap.records import Schema


@dataclass(frozen=True)
class Read:
    """One message of a recording: its topic, schema name, log time and decoded body."""

    topic: str
    schema: str
    log_time: int
    body: Any  # a dict (JSON) or a protobuf Message


def protobuf_class(schema: Schema) -> type[Message]:
    files = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    cls: type[Message] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
    return cls


def read_mcap(path: Path) -> list[Read]:
    """Every message of the file in log-time order (ties in file order)."""
    classes: dict[int, type[Message]] = {}
    out = []
    with path.open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
            name = schema.name if schema is not None else ""
            if channel.message_encoding == "json":
                body: Any = json.loads(message.data)
            else:
                assert channel.message_encoding == "protobuf" and schema is not None
                if schema.id not in classes:
                    classes[schema.id] = protobuf_class(schema)
                body = classes[schema.id].FromString(message.data)
            out.append(Read(channel.topic, name, message.log_time, body))
    return out


def topics(path: Path) -> dict[str, tuple[str, str]]:
    """topic -> (message encoding, schema name) of every channel in the file."""
    with path.open("rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None, f"{path} has no summary: the writer was not closed"
    return {
        c.topic: (c.message_encoding, summary.schemas[c.schema_id].name)
        for c in summary.channels.values()
    }


def on(messages: list[Read], topic: str) -> list[Any]:
    return [m.body for m in messages if m.topic == topic]


def trace_lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def expected_catches(steps: list[dict[str, Any]], names: list[str]) -> list[tuple[int, str]]:
    """(level, text) of every catch, then every rejected catch, of each cycle in order."""
    out: list[tuple[int, str]] = []
    for s in steps:
        out += [
            (2, f"cycle {s['step']}: {names[c['by']]} caught {names[c['caught']]}")
            for c in s["catches"]
        ]
        out += [
            (
                3,
                f"cycle {s['step']}: {names[r['by']]} did not catch {names[r['caught']]} "
                f"({r['reason']})",
            )
            for r in s["rejected"]
        ]
    return out


def check_against_trace(messages: list[Read], lines: list[dict[str, Any]]) -> None:
    """Each cycle and catch of the trace is in the recording, in order."""
    header, steps, result = lines[0], lines[1:-1], lines[-1]
    names = [a["name"] for a in header["agents"]]
    states = on(messages, "/state")
    assert [s["step"] for s in states] == list(range(len(steps) + 1))
    assert states[0]["positions"] == [[a["x"], a["y"]] for a in header["agents"]]
    for state, step in zip(states[1:], steps, strict=True):
        assert state["positions"] == step["positions"]
        assert state["roles"] == step["roles"]
        assert state["chain"] == step["chain"]
        assert state["chain_length"] == len(step["chain"])
        assert state["leader"] == step["leader"] and state["target"] == step["target"]
    scenes = on(messages, "/scene")
    assert len(scenes) == len(states)
    for scene, state in zip(scenes, states, strict=True):
        agents = next(e for e in scene.entities if e.id == "agents")
        drawn = [[round(c.pose.position.x), round(c.pose.position.y)] for c in agents.cylinders]
        assert drawn == state["positions"]
        assert [t.text for t in agents.texts] == names
    logs = on(messages, "/catches")
    assert [(int(log.level), log.message) for log in logs] == expected_catches(steps, names)
    assert len([log for log in logs if log.name == "catch"]) == len(result["catches"])
    assert on(messages, "/result") == [{**result, "game": on(messages, "/result")[0]["game"]}]
    robots = on(messages, "/robots")
    assert [r["step"] for r in robots] == [s["step"] for s in states]
    assert [sum(r["missed_total"] for r in m["robots"]) for m in robots] == [
        s["missed_total"] for s in states
    ]
