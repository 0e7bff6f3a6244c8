"""The page never runs what it shows, and no forged frame freezes it (headless Chromium).

A trace or a feed is data from anywhere: a file someone sent, or a publisher on a router
without access rules. Markup in any of its texts must be shown as text, a frame that fails
its checks must be dropped (by the server, and by the page for whatever reaches it), and
a forged result must not stop the page from following the real game.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest
from monitor_cases import BROWSER, browser_fixture, live_monitor, page_fixture, put  # noqa: F401
from process_cases import run_cli, wait_for
from synthetic import synthetic_game, write_trace

from chaincatch.deploy.processes import free_port
from chaincatch.monitor.frames import Frame
from chaincatch.monitor.replay import Trace, TraceError, compact_trace, read_trace
from chaincatch.monitor.server import MonitorServer

if TYPE_CHECKING:
    from playwright.sync_api import Page

WAIT_MS = 20_000
TITLE = "chaincatch monitor"
SCRIPT = "<img src=x onerror=\"document.title='pwned';alert('pwned')\">"

pytestmark = [*BROWSER, pytest.mark.timeout(120)]


def game(game_id: str = "hostile", steps: int = 30) -> list[Frame]:
    frames = list(synthetic_game(agents=6, width=16, height=16, steps=steps, catch_every=5))
    return [{**frame, "game": game_id} for frame in frames]


def ran_no_script(page: Page) -> None:
    """The markup stayed text: the title is the page's own, and no element of it exists."""
    page.wait_for_timeout(200)  # an image's onerror fires once its load fails: give it time
    assert page.title() == TITLE
    assert page.locator("#result img, #timeline img, #robots img, #strategies img").count() == 0


def test_the_issues_trace_is_refused_by_replay(tmp_path: Path) -> None:
    frames = game()
    frames[-1]["missed_moves"] = SCRIPT
    trace = write_trace(tmp_path / "forged.jsonl", frames)
    with pytest.raises(TraceError, match="'missed_moves' must be an integer"):
        read_trace(trace)
    done = run_cli("replay", str(trace), timeout=60)
    assert done.returncode == 2, done.stderr
    assert "missed_moves" in done.stderr and "Traceback" not in done.stderr


def test_the_page_checks_a_trace_itself_and_runs_none_of_it(page: Page) -> None:
    """The same trace served unchecked (as a server of an older release would): the page
    refuses it with its reason, and runs nothing."""
    frames = game()
    result = {**frames[-1], "missed_moves": SCRIPT}
    unchecked = Trace(header=frames[0], steps=frames[1:-1], result=result)
    with MonitorServer(replay=compact_trace(unchecked, "forged")) as server:
        page.goto(server.url)
        page.wait_for_function(
            "document.querySelector('#status').textContent.includes('cannot be shown')",
            timeout=WAIT_MS,
        )
        assert "missed_moves" in page.inner_text("#status")
        ran_no_script(page)
        assert page.locator("#result").is_hidden()


def test_markup_in_a_trace_is_shown_as_text(page: Page, tmp_path: Path) -> None:
    """Texts a trace may well carry (a robot's name, a strategy, a reason): as they are."""
    frames = game()
    frames[0]["agents"][1]["name"] = SCRIPT
    frames[0]["params"]["escapee"] = SCRIPT
    for frame in frames[1:-1]:
        for event in frame["rejected"]:
            event["reason"] = SCRIPT
    trace = read_trace(write_trace(tmp_path / "markup.jsonl", frames))
    with MonitorServer(replay=compact_trace(trace, "markup")) as server:
        page.goto(server.url)
        page.wait_for_function("window.chaincatch.replay.frames.length > 1", timeout=WAIT_MS)
        page.locator("#slider").fill(str(trace.last_step))
        page.wait_for_selector("#result", state="visible", timeout=WAIT_MS)
        assert SCRIPT in page.inner_text('#robots tr[data-agent-id="1"]')
        assert SCRIPT in page.inner_text("#strategies")
        assert SCRIPT in page.inner_text("#timeline")
        ran_no_script(page)


# --- live, over a real router without access rules ----------------------------------------


def cycle_shown(page: Page, cycle: int) -> None:
    page.wait_for_function(
        f"document.querySelector('#cycle').textContent === '{cycle}'", timeout=WAIT_MS
    )


def forged_results(real: Frame, last: int) -> list[dict[str, Any]]:
    """The issue's forgery (markup in a field the page shows), and one that passes every
    check: a plausible "chain complete" at the latest cycle."""
    markup = {**copy.deepcopy(real), "missed_moves": SCRIPT}
    plausible = {**copy.deepcopy(real), "finished": True, "steps": last, "catches": []}
    return [markup, plausible]


@pytest.mark.integration
def test_a_forged_result_live_runs_no_script_and_freezes_nothing(page: Page) -> None:
    game_id = f"forged-{free_port()}"
    frames = game(game_id, steps=30)
    header, steps, result = frames[0], frames[1:-1], frames[-1]
    with live_monitor(page, header) as (forger, server, _):
        for frame in steps[:10]:
            put(forger, frame)
        cycle_shown(page, 10)
        for forged in forged_results(result, 10):
            put(forger, forged)
        wait_for(lambda: server.hub.rejected_frames >= 1, "the markup result refused")
        for frame in steps[10:]:
            put(forger, frame)
        cycle_shown(page, steps[-1]["step"])  # every real step after the forgery drawn
        assert page.locator("#result").is_hidden()
        put(forger, result)
        page.wait_for_selector("#result", state="visible", timeout=WAIT_MS)
        assert json.dumps(result["steps"]) in page.inner_text("#result")
        ran_no_script(page)
        assert server.hub.games[game_id].result == result
