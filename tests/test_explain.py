"""`--explain`: every agent's decision term by term, in the trace and in the replay page."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from gamecases import state
from process_cases import run_cli

from chaincatch.agent import strategies as S
from chaincatch.agent.explain import cost_terms, explain
from chaincatch.coordinator.engine import start_game
from chaincatch.coordinator.rules import apply_cycle
from chaincatch.monitor.browser import CHROMIUM, launch
from chaincatch.monitor.replay import compact_trace, read_trace
from chaincatch.monitor.server import MonitorServer
from chaincatch.protocol.params import CHAIN_STRATEGIES, ESCAPEE_STRATEGIES, make_params
from chaincatch.protocol.state import CATCHER, CHAIN, ESCAPEE, GameState

if TYPE_CHECKING:  # the page fixture skips without playwright
    from playwright.sync_api import Page

SAMPLE = Path(__file__).parent / "plugins" / "sample.py"
GAME = ["--agents", "6", "--seed", "1", "--max-steps", "40", "--width", "30", "--height", "30"]
SPEC_STEP_KEYS = {"type", "step", "positions", "roles", "chain", "catches", "rejected", "missed"}


def states_of(**given: Any) -> list[GameState]:
    s = start_game(make_params(agents=12, width=30, height=30, seed=2, **given))
    out = [s]
    for _ in range(60):
        s = apply_cycle(s, S.decide(s, np.arange(s.n))).state
        out.append(s)
    return out


@pytest.mark.parametrize("escapee", ESCAPEE_STRATEGIES)
@pytest.mark.parametrize("chain", CHAIN_STRATEGIES)
def test_the_terms_add_up_to_the_cost_and_the_choice_is_decides(escapee: str, chain: str) -> None:
    for s in states_of(escapee=escapee, chain=chain, catch_by="any")[::6]:
        cands = S.Candidates(s, np.arange(s.n))
        for role in (CATCHER, ESCAPEE, CHAIN):
            rows = np.flatnonzero(s.roles == role)
            if rows.size:
                sub = cands.subset(rows)
                fn = S.cost_function(role, escapee, chain)
                assert np.array_equal(S.total(cost_terms(role, escapee, chain, sub)), fn(sub))
        explained = explain(s)
        assert [e["chosen"] for e in explained] == S.decide(s, np.arange(s.n)).tolist()


def test_k_circle_names_its_terms_and_says_why() -> None:
    # an escapee with a fellow near: both K circle terms; a unique cheapest cell
    s = state([(10, 10), (13, 14), (15, 15)], "cee", nsd=4.0)
    e = explain(s)[1]
    assert e["strategy"] == "k-circle"
    assert set(e["terms"]) == {"|K - CD|", "NSD - NND"}
    assert e["why"] == "cheapest"
    cells = [tuple(c) for c in e["cells"]]
    i = cells.index((14, 15))
    assert e["terms"]["NSD - NND"][i] == pytest.approx(4 - np.sqrt(1 + 0))
    # the distances the terms are made of: CD to the catcher, NND to the fellow at (15, 15)
    assert e["measures"]["CD"][i] == pytest.approx(np.sqrt(16 + 25))
    assert e["measures"]["NND"][i] == pytest.approx(1.0)
    assert e["terms"]["|K - CD|"][i] == pytest.approx(abs(5 - np.sqrt(41)))
    random_e = explain(state([(10, 10), (5, 5)], "ce", escapee="random"))[1]
    assert random_e["why"] == "tie drawn" and random_e["terms"] == {"random": [0.0] * 8}
    boxed = explain(state([(1, 1), (2, 1), (1, 2), (2, 2)], "ceee"))[0]
    assert boxed["why"] == "blocked" and boxed["chosen"] == [1, 1]


def test_a_plugin_names_its_own_terms() -> None:
    s = state([(10, 10), (13, 10)], "ce", escapee=f"{SAMPLE}:naive_terms")
    e = explain(s)[1]
    assert set(e["terms"]) == {"maxconstant", "away"}


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.mark.process
def test_simulate_explain_adds_one_key_and_changes_nothing_else(tmp_path: Path) -> None:
    plain, explained = tmp_path / "plain.jsonl", tmp_path / "explained.jsonl"
    assert run_cli("simulate", *GAME, "--trace", str(plain)).returncode == 0
    done = run_cli("simulate", *GAME, "--trace", str(explained), "--explain")
    assert done.returncode == 0, done.stderr
    a, b = lines(plain), lines(explained)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert {k: v for k, v in y.items() if k != "explain"} == x
        if x["type"] == "step":
            assert set(y) >= SPEC_STEP_KEYS and len(y["explain"]) == 6
            assert {e["why"] for e in y["explain"]} <= {"cheapest", "tie drawn", "blocked"}
    alone = run_cli("simulate", "--explain")
    assert alone.returncode == 2 and "give --trace FILE too" in alone.stderr


@pytest.mark.integration
def test_play_explain_writes_the_trace_of_simulate_explain(tmp_path: Path) -> None:
    played = run_cli("play", *GAME, "--trace", str(tmp_path / "p"), "--explain")
    assert played.returncode == 0, played.stderr
    assert run_cli("simulate", *GAME, "--trace", str(tmp_path / "s"), "--explain").returncode == 0
    assert (tmp_path / "p").read_bytes() == (tmp_path / "s").read_bytes()


# --- the replay page, in headless Chromium ----------------------------------------------


@pytest.fixture
def page(tmp_path: Path) -> Iterator[Page]:
    if not CHROMIUM.exists():
        pytest.skip("needs Debian's chromium at /usr/bin/chromium (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="needs playwright")
    trace = tmp_path / "explained.jsonl"
    assert run_cli("simulate", *GAME, "--trace", str(trace), "--explain").returncode == 0
    errors: list[str] = []
    with (
        sync_api.sync_playwright() as playwright,
        MonitorServer(replay=compact_trace(read_trace(trace), "explained")) as server,
    ):
        browser = launch(playwright)
        page = browser.new_page(viewport={"width": 1280, "height": 860})
        page.on("pageerror", lambda error: errors.append(str(error)))
        page.goto(server.url)
        page.wait_for_function(
            "window.chaincatch && window.chaincatch.replay.frames.length > 1", timeout=20_000
        )
        page.trace_lines = lines(trace)  # type: ignore[attr-defined]
        yield page
        browser.close()
    assert not errors, f"the page raised: {errors}"


@pytest.mark.browser
def test_clicking_an_agent_shows_its_candidates_and_terms(page: Page) -> None:
    cycle = 5
    page.locator("#slider").fill(str(cycle))
    page.wait_for_function(f"document.querySelector('#cycle').textContent === '{cycle}'")
    trace_lines = page.trace_lines  # type: ignore[attr-defined]
    step = next(x for x in trace_lines if x.get("step") == cycle)
    agent = 2
    x, y = step["positions"][agent]
    px, py = page.evaluate(
        f"(() => {{ const g = window.chaincatch.view.layout; "
        f"return [g.cx({x}) / g.ratio, g.cy({y}) / g.ratio]; }})()"
    )
    page.locator("#arena").click(position={"x": px, "y": py})
    page.wait_for_selector("#explain:not([hidden])")
    e = step["explain"][agent]
    head = page.inner_text("#explain-head")
    # one name for a robot everywhere: its name first, its id beside it
    assert f"robot-{agent} (id {agent})" in head and e["strategy"] in head and e["why"] in head
    assert f"chose ({e['chosen'][0]}, {e['chosen'][1]})" in head
    headers = page.eval_on_selector_all("#explain-terms th", "ths => ths.map(t => t.textContent)")
    assert headers == ["cell", "cost", *e["terms"], *e["measures"]]
    assert page.locator("#explain-terms tr.candidate").count() == len(e["cells"])
    assert page.locator("#explain-terms tr.chosen").count() == 1
    # the candidate cells are coloured on the arena: cheapest green, dearest red
    free = [i for i, b in enumerate(e["blocked"]) if not b and e["cost"][i] is not None]
    cheap = min(free, key=lambda i: e["cost"][i])
    dear = max(free, key=lambda i: e["cost"][i])
    colour = """([x, y]) => { const g = window.chaincatch.view.layout;
        const ctx = document.querySelector('#arena').getContext('2d');
        const d = ctx.getImageData(Math.round(g.ex(x) + 2), Math.round(g.ey(y + 1) + 2), 1, 1).data;
        return [d[0], d[1], d[2]]; }"""
    r1, g1, _ = page.evaluate(colour, e["cells"][cheap])
    r2, g2, _ = page.evaluate(colour, e["cells"][dear])
    if e["cost"][cheap] != e["cost"][dear]:
        assert g1 > r1 and r2 > g2
    page.locator("#arena").click(position={"x": 3, "y": 3})  # a wall: nobody selected
    page.wait_for_selector("#explain", state="hidden")
