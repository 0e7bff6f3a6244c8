"""The monitor page in a real browser (headless Chromium through Playwright).

Replay of a real game (`chaincatch simulate --seed 1 --agents 10 --trace FILE`): the page
shows every agent with its role, the slider shows the positions of any cycle k, play
advances the cycles and the result shows at the end. Live: a game pushed through an
in-memory frame source appears, moves on, and a second game can be chosen.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
from monitor_cases import BROWSER, browser_fixture, page_fixture, play_game  # noqa: F401 (fixtures)
from process_cases import expected_trace, wait_for
from synthetic import looping_game, synthetic_game

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.monitor.replay import Trace, compact_trace, read_trace
from chaincatch.monitor.server import MonitorServer
from chaincatch.monitor.sources import MemorySource, paced
from chaincatch.monitor.zenoh_live import open_live_source
from chaincatch.protocol.zconfig import ZenohOptions

if TYPE_CHECKING:  # imported by the fixture, which skips without playwright
    from playwright.sync_api import Page

WAIT_MS = 20_000

pytestmark = [*BROWSER, pytest.mark.timeout(180)]


@pytest.fixture(scope="module")
def real_trace(tmp_path_factory: pytest.TempPathFactory) -> Trace:
    folder = tmp_path_factory.mktemp("replay")
    return read_trace(expected_trace(folder, "--seed", "1", "--agents", "10", name="seed1.jsonl"))


@pytest.fixture
def replay_page(page: Page, real_trace: Trace) -> Iterator[Page]:
    with MonitorServer(replay=compact_trace(real_trace, "seed1")) as server:
        page.goto(server.url)
        page.wait_for_function(
            "window.chaincatch && window.chaincatch.replay.frames.length > 1", timeout=WAIT_MS
        )
        yield page


def role_counts(page: Page) -> dict[str, int]:
    return {
        role: int(page.inner_text(f'.count[data-role="{role}"]'))
        for role in ("catcher", "escapee", "chain")
    }


def seek(page: Page, cycle: int) -> None:
    page.locator("#slider").fill(str(cycle))
    page.wait_for_function(
        f"document.querySelector('#cycle').textContent === '{cycle}'", timeout=WAIT_MS
    )


def expected_counts(roles: list[str]) -> dict[str, int]:
    counts = Counter(roles)
    return {role: counts[role] for role in ("catcher", "escapee", "chain")}


def test_replay_shows_every_agent_with_its_role(replay_page: Page, real_trace: Trace) -> None:
    agents = real_trace.header["agents"]
    assert replay_page.inner_text("#agent-count") == str(len(agents)) == "10"
    assert role_counts(replay_page) == {"catcher": 1, "escapee": 9, "chain": 0}
    rows = replay_page.locator("#robots tbody tr")
    assert rows.count() == 10
    assert [rows.nth(i).get_attribute("data-role") for i in range(10)] == [
        a["role"] for a in agents
    ]
    assert replay_page.locator("#replay-controls").is_visible()


def test_the_slider_shows_the_positions_of_cycle_k(replay_page: Page, real_trace: Trace) -> None:
    first_catch = real_trace.result["catches"][0]["step"] if real_trace.result else 1
    for k in (1, 17, first_catch, real_trace.last_step // 2, real_trace.last_step):
        seek(replay_page, k)
        step = real_trace.steps[k - 1]
        assert step["step"] == k
        state = replay_page.evaluate("window.chaincatch.state")
        assert state["step"] == k
        assert state["positions"] == step["positions"]
        assert state["roles"] == step["roles"] and state["chain"] == step["chain"]
        cells = replay_page.eval_on_selector_all(
            "#robots tbody tr", "rows => rows.map(r => [Number(r.dataset.x), Number(r.dataset.y)])"
        )
        assert cells == step["positions"]
        assert role_counts(replay_page) == expected_counts(step["roles"])
        catches = sum(1 for s in real_trace.steps[:k] for _ in s["catches"] + s["rejected"])
        assert replay_page.locator("#timeline li").count() == catches


def test_play_advances_the_cycles_and_pause_stops_them(replay_page: Page) -> None:
    seek(replay_page, 0)
    replay_page.select_option("#speed", "250")
    replay_page.click("#play")
    replay_page.wait_for_function("window.chaincatch.state.step >= 30", timeout=WAIT_MS)
    replay_page.click("#pause")
    paused_at = replay_page.evaluate("window.chaincatch.state.step")
    replay_page.wait_for_timeout(300)
    assert replay_page.evaluate("window.chaincatch.state.step") == paused_at
    assert replay_page.inner_text("#cycle") == str(paused_at)


def test_the_result_is_shown_at_the_end(replay_page: Page, real_trace: Trace) -> None:
    assert real_trace.result is not None
    seek(replay_page, real_trace.last_step - 15)
    assert replay_page.locator("#result").is_hidden()
    replay_page.select_option("#speed", "50")
    replay_page.click("#play")
    replay_page.wait_for_selector("#result", state="visible", timeout=WAIT_MS)
    text = replay_page.inner_text("#result")
    assert f"Tc = {real_trace.result['steps']}" in text
    assert f"{len(real_trace.result['catches'])} catches" in text
    assert replay_page.inner_text("#cycle") == str(real_trace.last_step)


def test_a_timeline_entry_takes_the_replay_to_its_cycle(
    replay_page: Page, real_trace: Trace
) -> None:
    seek(replay_page, real_trace.last_step)
    replay_page.locator("#timeline li").last.click()
    first = real_trace.result["catches"][0]["step"] if real_trace.result else 0
    replay_page.wait_for_function(f"window.chaincatch.state.step === {first}", timeout=WAIT_MS)


def test_a_live_game_appears_moves_on_and_ends(page: Page) -> None:
    game = list(
        synthetic_game(
            agents=20,
            width=40,
            height=40,
            steps=120,
            catch_every=12,
            extras=True,
            escapee="sliding-slope",
        )
    )
    source = MemorySource()
    with MonitorServer(source=source) as server:
        page.goto(server.url)
        page.wait_for_function("window.chaincatch.view.mode === 'live'", timeout=WAIT_MS)
        for frame in game[:11]:
            source.push(frame)
        page.wait_for_function(
            "document.querySelector('#cycle').textContent === '10'", timeout=WAIT_MS
        )
        assert page.inner_text("#agent-count") == "20"
        for frame in game[11:]:
            source.push(frame)
        page.wait_for_selector("#result", state="visible", timeout=WAIT_MS)
        last = game[-2]
        assert page.inner_text("#cycle") == str(last["step"])
        assert page.evaluate("window.chaincatch.state.positions") == last["positions"]
        events = sum(len(f["catches"]) + len(f["rejected"]) for f in game[1:-1])
        assert page.locator("#timeline li").count() == events
        assert page.locator("#timeline li.rejected").count() >= 1
        _check_robot_columns(page, last)


def _check_robot_columns(page: Page, last: dict[str, Any]) -> None:
    presence = page.eval_on_selector_all(
        "#robots td.presence", "cells => cells.map(c => c.textContent)"
    )
    assert presence == [last["presence"][f"robot-{i}"] for i in range(len(presence))]
    decision = page.inner_text('#robots tr[data-agent-id="0"] td.decision')
    assert decision.endswith("ms")
    assert page.inner_text('#robots tr[data-agent-id="1"] td.link') == "degraded"


def test_the_page_lets_the_user_choose_among_games(page: Page) -> None:
    first = list(synthetic_game(agents=6, width=20, height=20, steps=5))
    second = [
        {**f, "game": "arena-2"} for f in synthetic_game(agents=9, width=30, height=30, steps=5)
    ]
    with MonitorServer() as server:
        for frame in first + second:
            server.hub.publish(frame)
        page.goto(server.url)
        page.wait_for_function(
            "document.querySelectorAll('#game option').length === 2", timeout=WAIT_MS
        )
        page.wait_for_function(
            "document.querySelector('#agent-count').textContent === '9'", timeout=WAIT_MS
        )  # the newest game first
        assert page.eval_on_selector("#game", "select => select.value") == "arena-2"
        page.select_option("#game", DEFAULT_GAME)
        page.wait_for_function(
            "document.querySelector('#agent-count').textContent === '6'", timeout=WAIT_MS
        )
        page.select_option("#game", "arena-2")
        page.wait_for_function(
            "document.querySelector('#agent-count').textContent === '9'", timeout=WAIT_MS
        )


def test_a_trapped_game_is_flagged(page: Page) -> None:
    with MonitorServer(source=MemorySource(looping_game())) as server:
        page.goto(server.url)
        page.wait_for_selector("#trap", state="visible", timeout=WAIT_MS)
        assert "since cycle 1" in page.inner_text("#trap")


@pytest.mark.integration
def test_the_page_follows_a_real_play_game(page: Page, tmp_path: Path) -> None:
    with play_game(tmp_path, agents=6, seed=3) as play:
        source = open_live_source(ZenohOptions(connect=(play.endpoint,)), None)
        with MonitorServer(source=source) as server:
            page.goto(server.url)
            page.wait_for_function("window.chaincatch.view.header !== null", timeout=60_000)
            assert page.inner_text("#agent-count") == "6"
            seen = page.evaluate("window.chaincatch.state.step")
            page.wait_for_function(f"window.chaincatch.state.step > {seen}", timeout=60_000)
            page.wait_for_selector("#result", state="visible", timeout=100_000)
            assert play.process.wait(timeout=60) == 0
            trace = read_trace(play.trace)
            assert (
                page.evaluate("window.chaincatch.state.positions") == trace.steps[-1]["positions"]
            )
            assert role_counts(page) == expected_counts(trace.steps[-1]["roles"])
            assert trace.result is not None
            assert (
                f"Tc = {trace.result['steps']}" in page.inner_text("#result")
                or not trace.result["finished"]
            )
            presence = page.eval_on_selector_all(
                "#robots td.presence", "c => c.map(x => x.textContent)"
            )
            assert set(presence) <= {"alive", "missing"} and len(presence) == 6


def test_a_100_agent_game_at_50_cycles_per_second(page: Page) -> None:
    game = list(synthetic_game(agents=100, width=75, height=75, steps=100, catch_every=10))
    with MonitorServer() as server:
        page.goto(server.url)
        page.wait_for_function("window.chaincatch.view.mode === 'live'", timeout=WAIT_MS)
        wait_for(lambda: server.hub.viewers == 1, "the page to subscribe")
        for frame in paced(game, 50.0):
            server.hub.publish(frame)
        page.wait_for_selector("#result", state="visible", timeout=WAIT_MS)
        view = page.evaluate(
            "({step: window.chaincatch.state.step, drawn: window.chaincatch.view.drawn,"
            " received: window.chaincatch.view.received})"
        )
    assert view["step"] == game[-2]["step"]
    assert (
        0 < view["drawn"] <= view["received"] + 2
    )  # one draw per frame at most (+ header, result)
    events = sum(len(f["catches"]) + len(f["rejected"]) for f in game[1:-1])
    assert page.locator("#timeline li").count() == events


@pytest.mark.parametrize(
    ("extra", "shown"),
    [
        ({"rate": 10.0, "hardware": False}, "at most 10 cycles/s"),
        ({"rate": 0.0, "hardware": False}, "as fast as possible"),
        ({"rate": 0.0, "hardware": True}, "the robots set the pace"),
        ({}, ""),  # a trace's header: no pace
    ],
)
def test_the_page_shows_the_pace_of_a_live_game(
    page: Page, extra: dict[str, Any], shown: str
) -> None:
    game = list(synthetic_game(agents=5, width=20, height=20, steps=3))
    game[0] = {**game[0], **extra}
    with MonitorServer(source=MemorySource(game)) as server:
        page.goto(server.url)
        page.wait_for_function("window.chaincatch.view.header !== null", timeout=WAIT_MS)
        assert page.inner_text("#pace") == shown


def test_the_page_says_how_many_events_a_history_had_no_room_for(page: Page) -> None:
    game = list(synthetic_game(agents=5, width=20, height=20, steps=3))
    game[1] = {**game[1], "skipped": 40, "dropped": 7}  # a history answer folded and cut
    with MonitorServer(source=MemorySource(game)) as server:
        page.goto(server.url)
        page.wait_for_function("window.chaincatch.view.dropped === 7", timeout=WAIT_MS)
        page.wait_for_function(
            "document.querySelector('#drops').textContent.includes('7 events')", timeout=WAIT_MS
        )
        assert "not in the timeline" in page.inner_text("#drops")
