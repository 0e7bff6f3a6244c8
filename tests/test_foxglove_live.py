"""`chaincatch monitor --foxglove`: live games to Foxglove over its WebSocket protocol.

A real WebSocket client (tests/foxglove_client.py, on `websockets`) connects to
foxglove-sdk's server, gets the server info and the channel advertisements, subscribes,
and decodes what it is sent: in process from an in-memory frame source, and end to end
from a real `chaincatch play` game followed by a real `chaincatch monitor` process.
"""

from __future__ import annotations

import base64
import json
import re
import subprocess
import threading
from pathlib import Path
from typing import Any

import pytest
from foxglove_client import FoxgloveClient
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from monitor_cases import play_game, stop_process
from process_cases import run_cli, wait_for
from synthetic import synthetic_game

from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.errors import TransportError
from chaincatch.monitor.foxglove_live import FoxgloveFeed, FoxgloveServer
from chaincatch.monitor.sources import MemorySource
from chaincatch.protocol.foxglove_frames import CAMERA_TOPICS, TOPICS

pytestmark = pytest.mark.timeout(240)


def frames_of(game: str, **options: Any) -> list[dict[str, Any]]:
    settings = {"agents": 6, "width": 20, "height": 20, "steps": 40, "catch_every": 8}
    return [{**f, "game": game} for f in synthetic_game(**{**settings, **options})]


def decoder(channel: dict[str, Any]) -> Any:
    """The protobuf class of an advertised channel, from its own schema (base64 descriptors)."""
    assert channel["schemaEncoding"] == "protobuf"
    files = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for file in files.file:
        pool.Add(file)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def feed_through(
    server: FoxgloveServer, frames: list[dict[str, Any]], game: str | None = None
) -> FoxgloveFeed:
    """Every frame through a FoxgloveFeed, read to the end on a thread (as the pump reads it)."""
    source = MemorySource(frames)
    source.end()
    feed = FoxgloveFeed(source, server.channels, game)
    reader = threading.Thread(target=lambda: list(feed.frames()), daemon=True)
    reader.start()
    reader.join(timeout=60)
    assert not reader.is_alive(), "the feed blocked"
    return feed


@pytest.fixture
def server() -> Any:
    served = FoxgloveServer(port=0)
    yield served
    served.stop()


def connected(server: FoxgloveServer) -> FoxgloveClient:
    client = FoxgloveClient(server.url)
    assert client.wait_for(lambda: set(TOPICS) <= set(client.channels), 10), client.channels
    return client


def test_a_client_gets_the_server_info_the_channels_and_every_cycle(server: FoxgloveServer) -> None:
    frames = frames_of("g1", extras=True)
    steps = [f for f in frames if f["type"] == "step"]
    with connected(server) as client:
        assert (
            client.server_info["op"] == "serverInfo" and client.server_info["name"] == "chaincatch"
        )
        assert client.channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
        assert client.channels["/state"]["encoding"] == "json"
        client.subscribe(*TOPICS)
        client.receive(0.5)  # the subscription is taken before the game goes on
        feed_through(server, frames)
        assert client.wait_for(lambda: len(client.on("/result")) == 1, 10)
        states = client.on("/state")
        assert [s["step"] for s in states] == [0] + [s["step"] for s in steps]
        assert [s["positions"] for s in states[1:]] == [s["positions"] for s in steps]
        scene_class = decoder(client.channels["/scene"])
        scenes = [scene_class.FromString(p) for p in client.on("/scene")]
        agents = next(e for e in scenes[-1].entities if e.id == "agents")
        drawn = [[round(c.pose.position.x), round(c.pose.position.y)] for c in agents.cylinders]
        assert drawn == steps[-1]["positions"]
        log_class = decoder(client.channels["/catches"])
        logs = [log_class.FromString(p) for p in client.on("/catches")]
        catches = [c for s in steps for c in s["catches"]]
        assert len([log for log in logs if log.name == "catch"]) == len(catches)
        robots = client.on("/robots")[-1]["robots"]
        last = steps[-1]
        assert {r["name"]: r["presence"] for r in robots} == last["presence"]
        assert {r["name"]: r["decision_ms"] for r in robots} == last["decision_ms"]
        assert any("link_health" in r for r in robots)


def test_one_game_is_shown_the_one_asked_for_or_the_newest(server: FoxgloveServer) -> None:
    first, second = frames_of("g1"), frames_of("g2", seed=3)
    mixed = [f for pair in zip(first, second, strict=False) for f in pair]
    with connected(server) as client:
        client.subscribe("/state")
        client.receive(0.5)
        feed_through(server, mixed, game="g1")
        assert client.wait_for(lambda: len(client.on("/state")) == 1 + len(first) - 2, 10)
        assert {s["game"] for s in client.on("/state")} == {"g1"}
        client.messages.clear()
        feed_through(server, frames_of("g3", seed=4) + frames_of("g4", seed=5, steps=5))
        client.receive(1.0)
        assert {s["game"] for s in client.on("/state")} == {"g3", "g4"}
        assert client.on("/state")[-1]["game"] == "g4"


def test_a_client_that_reads_nothing_never_holds_the_feed_back(server: FoxgloveServer) -> None:
    frames = frames_of("big", agents=100, width=60, height=60, steps=400, catch_every=50)
    steps = [f for f in frames if f["type"] == "step"]
    with connected(server) as slow, connected(server) as reader:
        slow.subscribe(*TOPICS)  # and never reads again
        reader.subscribe("/state")
        reader.receive(0.5)
        feed_through(server, frames)  # fails if logging waited for the slow client
        assert reader.wait_for(
            lambda: any(s["step"] == steps[-1]["step"] for s in reader.on("/state")), 30
        )
        seen = [s["step"] for s in reader.on("/state")]
        assert seen == sorted(seen)


def test_a_taken_port_is_a_clear_error(server: FoxgloveServer) -> None:
    with pytest.raises(TransportError, match="--foxglove-port"):
        FoxgloveServer(port=server.port)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--no-page"], "--no-page needs --foxglove"),
        (["--foxglove", "--foxglove-port", "70000"], "--foxglove-port: 70000 is out of range"),
        (["--foxglove", "--no-page", "--terminal"], "exclude each other"),
    ],
)
@pytest.mark.process
def test_bad_foxglove_options_are_one_line_and_exit_2(args: list[str], message: str) -> None:
    run = run_cli("monitor", *args, timeout=60)
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and message in run.stderr


@pytest.mark.integration
def test_a_live_play_game_reaches_a_websocket_client_through_the_monitor(tmp_path: Path) -> None:
    with play_game(tmp_path, 6, 5, 100, "--rate", "25") as game:  # 4 s: time to watch
        monitor = subprocess.Popen(
            chaincatch_argv(
                "monitor",
                "--foxglove",
                "--foxglove-port",
                "0",
                "--no-page",
                "--connect",
                game.endpoint,
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            assert monitor.stdout is not None
            url = re.search(r"ws://127\.0\.0\.1:\d+", monitor.stdout.readline())
            assert url, "the monitor printed no Foxglove URL"
            with FoxgloveClient(url.group(0)) as client:
                assert client.wait_for(lambda: "/state" in client.channels, 20)
                client.subscribe("/state", "/robots")
                wait_for(lambda: game.process.poll() is not None, "the game's end", 200)
                assert game.process.returncode == 0
                lines = [json.loads(x) for x in game.trace.read_text().splitlines()]
                last = lines[-2]["step"]
                assert client.wait_for(
                    lambda: any(s["step"] == last for s in client.on("/state")), 20
                )
                by_step = {line["step"]: line for line in lines[1:-1]}
                states = [s for s in client.on("/state") if s["step"] > 0]
                assert len(states) >= 50
                assert [s["step"] for s in states] == sorted({s["step"] for s in states})
                for state in states:
                    assert state["positions"] == by_step[state["step"]]["positions"]
                    assert state["chain"] == by_step[state["step"]]["chain"]
                robots = client.on("/robots")[-1]["robots"]
                assert {r["presence"] for r in robots} == {"alive"}
        finally:
            monitor.terminate()
            monitor.wait(20)
            stop_process(monitor)


def test_the_cameras_image_and_poses_reach_foxglove(server: FoxgloveServer) -> None:
    """The camera's channels appear with its first frame; then each image is a
    foxglove.CompressedImage of the JPEG, each poses a PosesInFrame and a JSON detail."""
    frames = frames_of("cam", steps=3)
    names = [a["name"] for a in frames[0]["agents"]]
    jpeg = base64.b64encode(b"\xff\xd8\xff\xe0fake-but-signed").decode()
    robots = {
        name: {"seen": i != 1, "x": 3.5 + i, "y": 4.5, "heading": 90.0, "confidence": 0.9}
        for i, name in enumerate(names)
    }

    def camera(number: int) -> list[dict[str, Any]]:
        common = {"game": "cam", "frame": number, "time": number / 30}
        return [
            {"type": "image", **common, "jpeg": jpeg},
            {"type": "poses", **common, "robots": robots},
        ]

    with connected(server) as client:
        feed_through(server, [*frames[:-1], *camera(1)])
        assert client.wait_for(lambda: set(CAMERA_TOPICS) <= set(client.channels), 10)
        assert client.channels["/camera/image"]["schemaName"] == "foxglove.CompressedImage"
        client.subscribe(*CAMERA_TOPICS)
        client.receive(0.5)
        feed_through(server, [frames[0], *camera(2)])
        assert client.wait_for(lambda: len(client.on("/camera/robots")) == 1, 10)
        image_class = decoder(client.channels["/camera/image"])
        image = image_class.FromString(client.on("/camera/image")[-1])
        assert image.format == "jpeg" and image.data == base64.b64decode(jpeg)
        poses_class = decoder(client.channels["/camera/poses"])
        poses = poses_class.FromString(client.on("/camera/poses")[-1])
        assert [round(p.position.x, 1) for p in poses.poses] == [
            3.0 + i for i in range(len(names)) if i != 1
        ]
        detail = client.on("/camera/robots")[-1]
        assert detail["frame"] == 2 and [r["seen"] for r in detail["robots"]][:2] == [True, False]
