"""The monitor's HTTP server: the page, the event stream, a slow viewer, bad frames, the stop."""

from __future__ import annotations

import gzip
import json
import urllib.error
import urllib.request
from collections.abc import Iterator
from typing import Any

import pytest
from process_cases import wait_for
from synthetic import synthetic_game

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.monitor.frames import Frame
from chaincatch.monitor.replay import compact_trace, parse_trace
from chaincatch.monitor.server import MonitorServer
from chaincatch.monitor.sources import MemorySource, paced
from chaincatch.monitor.sse_client import EventStream

pytestmark = pytest.mark.timeout(60)


def small_game(**options: Any) -> list[Frame]:
    settings = {"agents": 6, "width": 20, "height": 20, "steps": 40, "catch_every": 8}
    return list(synthetic_game(**{**settings, **options}))


def get(url: str, headers: dict[str, str] | None = None) -> tuple[int, dict[str, str], bytes]:
    request = urllib.request.Request(url, headers=headers or {})
    with urllib.request.urlopen(request, timeout=10) as response:
        return response.status, dict(response.headers), response.read()


def until_result(
    events: Iterator[tuple[str, Frame]], limit: int = 100_000
) -> list[tuple[str, Frame]]:
    seen = []
    for kind, frame in events:
        seen.append((kind, frame))
        if kind == "result" or len(seen) >= limit:
            break
    return seen


@pytest.mark.parametrize(
    ("path", "kind"), [("/", "text/html"), ("/app.js", "javascript"), ("/style.css", "text/css")]
)
def test_the_page_and_its_files_are_served(path: str, kind: str) -> None:
    with MonitorServer() as server:
        status, headers, body = get(server.url.rstrip("/") + path)
    assert status == 200 and kind in headers["Content-Type"] and body


def test_the_page_loads_nothing_from_elsewhere() -> None:
    with MonitorServer() as server:
        html = get(server.url)[2].decode()
    assert "http://" not in html and "https://" not in html


def test_an_unknown_path_is_404_and_the_server_goes_on() -> None:
    with MonitorServer() as server:
        with pytest.raises(urllib.error.HTTPError) as error:
            get(server.url + "nothing")
        assert error.value.code == 404
        error.value.close()
        assert json.loads(get(server.url + "api/info")[2])["mode"] == "live"


def test_the_stream_carries_header_steps_and_result() -> None:
    game = small_game()
    source = MemorySource()
    with MonitorServer(source=source) as server, EventStream(server.url + "events") as stream:
        wait_for(lambda: server.hub.viewers == 1, "the viewer to subscribe")
        for frame in game:
            source.push(frame)
        seen = until_result(stream.events())
    kinds = [kind for kind, _ in seen]
    assert kinds[0] == "games" and "header" in kinds and kinds[-1] == "result"
    header = next(frame for kind, frame in seen if kind == "header")
    assert header["agents"] == game[0]["agents"] and header["game"] == DEFAULT_GAME
    steps = [frame for kind, frame in seen if kind == "step"]
    assert steps[-1]["positions"] == game[-2]["positions"]
    catches = [c for step in steps for c in step["catches"]]
    assert catches == game[-1]["catches"]


def test_a_slow_viewer_gets_fewer_cycles_but_every_catch() -> None:
    game = list(synthetic_game(agents=100, width=75, height=75, steps=1500, catch_every=40))
    steps = game[1:-1]
    with (
        MonitorServer() as server,
        EventStream(server.url + "events", receive_buffer=4096) as stream,
    ):
        wait_for(lambda: server.hub.viewers == 1, "the viewer to subscribe")
        for frame in game:  # the viewer reads nothing meanwhile
            server.hub.publish(frame)
        seen = until_result(stream.events())
    received = [frame for kind, frame in seen if kind == "step"]
    assert len(received) < len(steps) / 2, "a viewer that does not read must not get every cycle"
    assert received[-1]["step"] == steps[-1]["step"], "the latest cycle is always sent"
    assert sum(f.get("skipped", 0) for f in received) + len(received) == len(steps)
    assert [c for f in received for c in f["catches"]] == [c for s in steps for c in s["catches"]]
    assert [r for f in received for r in f["rejected"]] == [r for s in steps for r in s["rejected"]]
    assert [kind for kind, _ in seen].count("header") == 1


def test_a_fast_game_is_sent_at_most_max_rate_times_a_second() -> None:
    game = list(synthetic_game(agents=10, width=30, height=30, steps=200, catch_every=10))
    steps = game[1:-1]
    with MonitorServer(max_rate=10.0) as server, EventStream(server.url + "events") as stream:
        wait_for(lambda: server.hub.viewers == 1, "the viewer to subscribe")
        for frame in paced(game, 400.0):  # 0.5 s or more: at most about 5 sends + 3 at once
            server.hub.publish(frame)
        seen = until_result(stream.events())
    received = [frame for kind, frame in seen if kind == "step"]
    assert len(received) < len(steps) / 4
    assert received[-1]["step"] == steps[-1]["step"]
    assert [c for f in received for c in f["catches"]] == [c for s in steps for c in s["catches"]]


def test_a_viewer_joining_late_gets_the_timeline_so_far() -> None:
    game = small_game()
    with MonitorServer() as server:
        for frame in game[:30]:
            server.hub.publish(frame)
        with EventStream(server.url + "events") as stream:
            events = stream.events()
            seen = [next(events) for _ in range(3)]
    assert [kind for kind, _ in seen] == ["games", "header", "step"]
    step = seen[2][1]
    assert step["step"] == 29
    assert step["catches"] == [c for f in game[1:30] for c in f["catches"]]


def test_a_viewer_chooses_its_game() -> None:
    one = small_game()
    two = [{**f, "game": "second"} for f in small_game(agents=4, seed=5)]
    with MonitorServer() as server:
        for frame in one + two:
            server.hub.publish(frame)
        with EventStream(server.url + "events?game=second") as stream:
            seen = until_result(stream.events())
        games = json.loads(get(server.url + "api/games")[2])["games"]
    assert [g["game"] for g in games] == [DEFAULT_GAME, "second"]
    header = next(frame for kind, frame in seen if kind == "header")
    assert header["game"] == "second" and len(header["agents"]) == 4


def test_bad_frames_are_counted_and_the_feed_goes_on() -> None:
    game = small_game()
    junk: Any = "junk"  # not even a dict: the feed must count it and go on
    source = MemorySource([game[0], {"type": "step"}, junk, {"type": "warp"}, *game[1:]])
    with MonitorServer(source=source) as server:
        wait_for(
            lambda: (
                server.hub.games.get(DEFAULT_GAME) is not None
                and server.hub.games[DEFAULT_GAME].over
            ),
            "the game to end",
        )
        info = json.loads(get(server.url + "api/info")[2])
    assert info["rejected_frames"] == 3 and info["last_error"]


def test_a_failing_source_ends_the_feed_not_the_server() -> None:
    class Broken:
        def frames(self) -> Iterator[Frame]:
            yield small_game()[0]
            raise OSError("the network went away")

    with MonitorServer(source=Broken()) as server:
        wait_for(lambda: bool(server.source_error), "the source error")
        info = json.loads(get(server.url + "api/info")[2])
    assert "the network went away" in info["last_error"]


def test_replay_mode_serves_the_compact_trace_gzipped() -> None:
    trace = parse_trace(json.dumps(frame) for frame in small_game())
    with MonitorServer(replay=compact_trace(trace, "g")) as server:
        _, headers, body = get(server.url + "api/replay", {"Accept-Encoding": "gzip"})
        info = json.loads(get(server.url + "api/info")[2])
    assert info["mode"] == "replay" and headers["Content-Encoding"] == "gzip"
    assert json.loads(gzip.decompress(body)) == json.loads(json.dumps(compact_trace(trace, "g")))


def test_stopping_closes_the_streams_of_connected_viewers() -> None:
    with MonitorServer() as server, EventStream(server.url + "events", timeout=10) as stream:
        events = stream.events()
        assert next(events)[0] == "games"
        server.stop()
        assert list(events) == []  # the stream ends


def test_a_port_in_use_is_a_clear_error() -> None:
    from chaincatch.errors import TransportError

    with MonitorServer() as first, pytest.raises(TransportError, match="choose another --port"):
        MonitorServer(port=first.port).start()
