"""Helpers of the monitor tests: a real `chaincatch play` game to follow, a Zenoh session
of our own that publishes monitor frames (`publisher`, `put`) to a monitor that follows
them live (`live_monitor`), and the headless Chromium fixtures (`browser`, `page`: a page that fails its test if it raised, or if anything opened
a dialog on it)."""

from __future__ import annotations

import re
import subprocess
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import msgpack
import pytest
from process_cases import router, wait_for

from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.monitor.browser import CHROMIUM, launch
from chaincatch.monitor.frames import Frame
from chaincatch.monitor.server import MonitorServer
from chaincatch.monitor.zenoh_live import LiveSource, open_live_source
from chaincatch.protocol import keys
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

if TYPE_CHECKING:  # imported by the fixture, which skips without playwright
    from playwright.sync_api import Browser, Dialog, Page

# The marks of a module of tests in Chromium (with its own timeout beside).
BROWSER = [
    pytest.mark.browser,
    pytest.mark.skipif(
        not CHROMIUM.exists(),
        reason="needs Debian's chromium at /usr/bin/chromium (apt-get install chromium)",
    ),
]


@contextmanager
def publisher(endpoint: str) -> Iterator[ZenohTransport]:
    """A Zenoh session of our own on the router: anyone may publish on the monitor key."""
    config = build_config(ZenohOptions(connect=(endpoint,)))
    with ZenohTransport.open(config, retry_for=10) as transport:
        yield transport


def put(transport: ZenohTransport, frame: Frame) -> str:
    """Publish a monitor frame as a game's coordinator would; its game."""
    packed = msgpack.packb({**frame, "v": 1}, use_bin_type=True)
    transport.publish(keys.monitor(frame["game"]), packed)
    return str(frame["game"])


@contextmanager
def live_monitor(
    page: Page, header: Frame
) -> Iterator[tuple[ZenohTransport, MonitorServer, LiveSource]]:
    """A router; a monitor server that follows the game of `header` live, `page` on it; and
    a `publisher` of that game's frames, whose header the monitor has: (publisher, server,
    the server's live source)."""
    with router() as endpoint, publisher(endpoint) as transport:
        source = open_live_source(ZenohOptions(connect=(endpoint,)), str(header["game"]))
        with MonitorServer(source=source) as server:
            page.goto(server.url)
            # the header again until the monitor has it (it subscribes as it starts)
            wait_for(lambda: put(transport, header) in server.hub.games, "the header")
            yield transport, server, source


@dataclass
class PlayGame:
    """A `chaincatch play` game running in its own processes, and where to follow it."""

    process: subprocess.Popen[str]
    endpoint: str
    trace: Path


@contextmanager
def play_game(
    tmp_path: Path, agents: int = 4, seed: int = 2, max_steps: int = 400, *extra: str
) -> Iterator[PlayGame]:
    """Start `chaincatch play` (coordinator + one process per agent); killed on exit if alive."""
    trace = tmp_path / "play.jsonl"
    process = subprocess.Popen(
        chaincatch_argv(
            "play",
            "--agents",
            str(agents),
            "--seed",
            str(seed),
            "--max-steps",
            str(max_steps),
            "--trace",
            str(trace),
            "--quiet",
            "--json",
            *extra,
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield PlayGame(process, play_endpoint(process), trace)
    finally:
        stop_process(process)


def stop_process(process: subprocess.Popen[str]) -> None:
    """Kill `process` if it still runs, and close its pipes."""
    if process.poll() is None:
        process.kill()
        process.wait(10)
    for stream in (process.stdout, process.stderr):
        if stream is not None:
            stream.close()


def play_endpoint(process: subprocess.Popen[str]) -> str:
    """The coordinator's endpoint, from play's first lines on stderr."""
    assert process.stderr is not None
    for _ in range(50):
        found = re.search(r" on (tcp/\S+)", process.stderr.readline())
        if found:
            return found.group(1)
    raise AssertionError("chaincatch play printed no endpoint")


@pytest.fixture(scope="module", name="browser")
def browser_fixture() -> Iterator[Browser]:
    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="needs playwright (pip install playwright)"
    )
    with sync_api.sync_playwright() as playwright:
        chromium = launch(playwright)
        yield chromium
        chromium.close()


@pytest.fixture(name="page")
def page_fixture(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 860})
    page = context.new_page()
    errors: list[str] = []
    dialogs: list[str] = []

    def on_dialog(dialog: Dialog) -> None:
        dialogs.append(dialog.message)
        dialog.dismiss()

    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("dialog", on_dialog)
    yield page
    context.close()
    assert not errors, f"the page raised: {errors}"
    assert not dialogs, f"something opened a dialog on the page: {dialogs}"
