"""The live source: the coordinators' monitor feed, over the in-memory transport and real Zenoh."""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import msgpack
import pytest
from monitor_cases import play_game
from process_cases import finish, router, started, wait_for
from synthetic import synthetic_game

from chaincatch.deploy.processes import free_port
from chaincatch.monitor.frames import Frame
from chaincatch.monitor.hub import Hub
from chaincatch.monitor.replay import read_trace
from chaincatch.monitor.server import MonitorServer
from chaincatch.monitor.zenoh_live import LiveSource, decode_frame, open_live_source
from chaincatch.protocol import keys
from chaincatch.protocol.feed_history import FeedHistory
from chaincatch.protocol.transport import Asked, Inbox, MemoryBus, MemoryTransport, Stop
from chaincatch.protocol.zconfig import ZenohOptions

pytestmark = pytest.mark.timeout(120)


def game_frames(game: str, **options: Any) -> list[Frame]:
    settings = {"agents": 5, "width": 16, "height": 16, "steps": 20, "catch_every": 5}
    return [{**frame, "game": game, "v": 1} for frame in synthetic_game(**{**settings, **options})]


def started_at(frames: list[Frame], at: float) -> list[Frame]:
    """The game as a coordinator publishes it: its header says when it started."""
    return [{**frames[0], "started": at}, *frames[1:]]


class FakeCoordinator:
    """Publishes a game's monitor frames and answers its history query (a thread)."""

    def __init__(self, bus: MemoryBus, frames: list[Frame]) -> None:
        self.transport = bus.transport()
        self.frames = frames
        self.game = frames[0]["game"]
        self.history = FeedHistory()
        self.inbox: Inbox = queue.SimpleQueue()
        self.transport.serve(keys.monitor_history(self.game), self.inbox)
        self.thread = threading.Thread(target=self._answer, daemon=True)
        self.thread.start()

    def _answer(self) -> None:
        while True:
            event = self.inbox.get()
            if not isinstance(event, Asked):
                return
            event.answer(self.history.encode(self.game))

    def publish(self, frames: list[Frame] | None = None) -> None:
        for frame in self.frames if frames is None else frames:
            self.history.add(frame)
            self.transport.publish(keys.monitor(self.game), msgpack.packb(frame))

    def stop(self) -> None:
        self.inbox.put(Stop())


def collect(source: LiveSource, until_results: int = 1) -> tuple[threading.Thread, list[Frame]]:
    """Read `source` in a thread until that many results came (or it is closed)."""
    seen: list[Frame] = []

    def read() -> None:
        for frame in source.frames():
            seen.append(frame)
            if sum(f.get("type") == "result" for f in seen) >= until_results:
                source.close()

    thread = threading.Thread(target=read, daemon=True)  # never holds the run up
    thread.start()
    return thread, seen


def subscribed(bus: MemoryBus, count: int = 1) -> Callable[[], bool]:
    return lambda: sum(expr.endswith("/monitor") for expr, _, _ in bus.subscribers) >= count


@pytest.mark.parametrize("read", [False, True], ids=["never-read", "read-on-a-thread"])
def test_closing_a_source_closes_the_session_it_owns_there_and_then(read: bool) -> None:
    """In the caller's thread, read or not: the frames may be read on a daemon thread, and
    a process that exits while a thread is inside a Zenoh session is aborted."""
    transport = MemoryBus().transport()
    source = LiveSource(transport, "owned", owns_transport=True)
    reader = threading.Thread(target=lambda: list(source.frames()), daemon=True)
    if read:
        reader.start()
    source.close()
    assert transport.closed  # before the reader, if any, has even seen the stop
    if read:
        reader.join(5)
        assert not reader.is_alive()


def test_a_monitor_started_first_gets_every_frame_in_order() -> None:
    bus = MemoryBus()
    coordinator = FakeCoordinator(bus, game_frames("g1"))
    source = LiveSource(bus.transport())
    thread, seen = collect(source)
    wait_for(subscribed(bus), "the subscription")
    coordinator.publish()
    thread.join(10)
    coordinator.stop()
    expected = [{k: v for k, v in f.items() if k != "v"} for f in coordinator.frames]
    assert seen == expected


def test_a_monitor_started_late_gets_the_whole_game_so_far() -> None:
    bus = MemoryBus()
    coordinator = FakeCoordinator(bus, game_frames("g2"))
    coordinator.publish(coordinator.frames[:12])  # nobody listens yet: two catches so far
    source = LiveSource(bus.transport(), game="g2")
    thread, seen = collect(source)
    wait_for(subscribed(bus), "the subscription")
    coordinator.publish(coordinator.frames[12:])
    thread.join(10)
    coordinator.stop()
    assert [f.get("step") for f in seen[1:-1]] == list(range(1, 21))  # each step once
    hub = Hub()
    assert all(hub.publish_or_count(frame) for frame in seen), hub.last_error
    record = hub.games["g2"]
    assert record.over and record.catches == coordinator.frames[-1]["catches"]
    assert len(record.catches) == 4


def test_a_monitor_follows_the_next_game_on_the_same_id() -> None:
    """The same game id, the same options: the next coordinator's header (its start time
    apart) starts the next game, which replaces the last."""
    bus = MemoryBus()
    first = FakeCoordinator(bus, started_at(game_frames("g6"), 1.0))
    source = LiveSource(bus.transport(), game="g6")
    thread, seen = collect(source, until_results=2)
    wait_for(subscribed(bus), "the subscription")
    first.publish()
    first.stop()
    second = FakeCoordinator(bus, started_at(game_frames("g6"), 2.0))
    second.publish()
    thread.join(10)
    second.stop()
    assert [f["type"] for f in seen].count("header") == 2
    hub = Hub()
    assert all(hub.publish_or_count(frame) for frame in seen), hub.last_error
    assert hub.games["g6"].over and hub.games["g6"].step == 20


def test_several_games_are_told_apart() -> None:
    bus = MemoryBus()
    first = FakeCoordinator(bus, game_frames("a", seed=1))
    second = FakeCoordinator(bus, game_frames("b", seed=2, agents=7))
    source = LiveSource(bus.transport())
    thread, seen = collect(source, until_results=2)
    wait_for(subscribed(bus), "the subscription")
    for one, two in zip(first.frames, second.frames, strict=False):
        first.publish([one])
        second.publish([two])
    first.publish(first.frames[len(second.frames) :])
    second.publish(second.frames[len(first.frames) :])
    thread.join(10)
    for coordinator in (first, second):
        coordinator.stop()
    assert {f["game"] for f in seen} == {"a", "b"}
    hub = Hub()
    assert all(hub.publish_or_count(frame) for frame in seen)
    assert [g["agents"] for g in hub.game_list()] == [5, 7]


def test_junk_on_the_feed_is_counted_and_skipped() -> None:
    assert decode_frame(b"\xc1not msgpack") is None
    assert decode_frame(msgpack.packb([1, 2])) is None
    assert decode_frame(msgpack.packb({"type": "step", "v": 99})) is None
    bus = MemoryBus()
    coordinator = FakeCoordinator(bus, game_frames("g3", steps=3))
    source = LiveSource(bus.transport(), game="g3")
    thread, seen = collect(source)
    wait_for(subscribed(bus), "the subscription")
    coordinator.transport.publish(keys.monitor("g3"), b"\xc1junk")
    coordinator.publish()
    thread.join(10)
    coordinator.stop()
    assert source.rejected == 1 and seen[-1]["type"] == "result"


def test_the_server_shows_a_live_game_and_closes_its_source() -> None:
    bus = MemoryBus()
    coordinator = FakeCoordinator(bus, game_frames("g4"))
    transport = bus.transport()
    with MonitorServer(source=LiveSource(transport, owns_transport=True)) as server:
        wait_for(subscribed(bus), "the subscription")
        coordinator.publish()
        wait_for(lambda: "g4" in server.hub.games and server.hub.games["g4"].over, "the game")
    coordinator.stop()
    assert isinstance(transport, MemoryTransport) and transport.closed


def test_a_bad_game_id_is_a_clear_error() -> None:
    from chaincatch.errors import ConfigError

    with pytest.raises(ConfigError, match="game id"):
        LiveSource(MemoryBus().transport(), game="a/b")


@pytest.mark.integration
def test_a_real_play_game_is_followed_over_zenoh(tmp_path: Path) -> None:
    with play_game(tmp_path) as play:
        source = open_live_source(ZenohOptions(connect=(play.endpoint,)), None)
        thread, seen = collect(source)
        assert play.process.wait(timeout=100) == 0
        thread.join(20)
        if thread.is_alive():
            source.close()
            thread.join(5)
        assert play.process.stderr is not None
        # the monitor asked every game's header (`chaincatch/*/monitor/header`): answered,
        # not taken for a malformed join request
        assert "rejected messages" not in play.process.stderr.read()
    trace = read_trace(play.trace)
    hub = Hub()
    assert all(hub.publish_or_count(frame) for frame in seen), hub.last_error
    (record,) = hub.games.values()
    assert record.header["agents"] == trace.header["agents"]
    assert record.latest is not None and record.latest["positions"] == trace.steps[-1]["positions"]
    assert trace.result is not None
    assert record.result is not None and record.result["steps"] == trace.result["steps"]
    assert set(record.latest["presence"].values()) <= {"alive", "missing"}


def test_the_gateways_link_health_is_merged_into_the_next_step_frames() -> None:
    from chaincatch.protocol.keys import gateway_health as health_key
    from chaincatch.protocol.messages import HealthReport, encode

    bus = MemoryBus()
    frames = game_frames("g5")
    coordinator = FakeCoordinator(bus, frames)
    source = LiveSource(bus.transport())
    thread, seen = collect(source)
    wait_for(subscribed(bus), "the subscription")
    coordinator.publish(frames[:3])
    wait_for(lambda: len(seen) >= 3, "the first frames")
    counters = {"sent": 4, "acked": 3, "unreachable": False}
    report = HealthReport("g5", 2, True, {"robot-1": counters})
    coordinator.transport.publish(health_key("g5"), encode(report))
    coordinator.transport.publish(health_key("g5"), b"\x00junk")
    wait_for(lambda: source.rejected >= 1, "the junk report")
    coordinator.publish(frames[3:])
    thread.join(10)
    coordinator.stop()
    steps = [f for f in seen if f.get("type") == "step"]
    assert all("link_health" not in f for f in steps[:2])
    assert steps[-1]["link_health"] == {"robot-1": counters}
    assert source.rejected == 1


GAME_OPTIONS = ("--agents", "3", "--seed", "7", "--width", "20", "--height", "20")


@contextmanager
def coordinated_game(endpoint: str, game: str, trace: Path, rate: str) -> Iterator[Any]:
    """`chaincatch coordinator` and one `chaincatch agent` a robot, on the router."""
    network = ("--game", game, "--connect", endpoint)
    with ExitStack() as stack:
        coordinator = stack.enter_context(
            started("coordinator", *GAME_OPTIONS, *network, "--rate", rate, "--trace", str(trace))
        )
        for robot in range(3):
            stack.enter_context(started("agent", "--robot", f"robot-{robot}", *network))
        yield coordinator


def first_catch_in(trace: Path) -> bool:
    return trace.exists() and '"catches":[{' in trace.read_text()


@pytest.mark.integration
def test_a_late_monitor_gets_the_game_so_far_and_follows_the_next_game(tmp_path: Path) -> None:
    """Real processes on a real router: a monitor started after the first catch shows it,
    and every later one; then the same command line plays the next game on the same id,
    and the monitor follows it there without a frame refused."""
    game = f"late-{free_port()}"
    traces = [tmp_path / "first.jsonl", tmp_path / "second.jsonl"]
    with router() as endpoint, ExitStack() as closing:
        with coordinated_game(endpoint, game, traces[0], "10") as coordinator:
            wait_for(lambda: first_catch_in(traces[0]), "the first catch", 60)
            source = open_live_source(ZenohOptions(connect=(endpoint,)), game)
            closing.callback(source.close)
            hub = Hub()
            thread, seen = collect(source, until_results=2)
            assert finish(coordinator, 60)[0] == 0
        wait_for(lambda: any(f["type"] == "result" for f in seen), "the first result", 30)
        first = [hub.publish_or_count(frame) for frame in list(seen)]
        record = hub.games[game]
        trace = read_trace(traces[0])
        assert trace.result is not None and record.result is not None
        assert record.catches == trace.result["catches"]  # the one before we joined too
        assert record.latest is not None
        assert record.latest["positions"] == trace.steps[-1]["positions"]
        with coordinated_game(endpoint, game, traces[1], "0") as coordinator:
            assert finish(coordinator, 60)[0] == 0
        thread.join(30)
    assert all(first) and all(hub.publish_or_count(frame) for frame in seen[len(first) :])
    assert hub.rejected_frames == 0, hub.last_error
    assert [f["type"] for f in seen].count("header") == 2
    second, shown = read_trace(traces[1]), hub.games[game].result
    assert second.result is not None and shown is not None
    assert shown["steps"] == second.result["steps"]
    assert hub.games[game].catches == second.result["catches"]
