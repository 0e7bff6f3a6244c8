"""`chaincatch replay` and `chaincatch monitor`: options, serving until stopped, exit codes."""

from __future__ import annotations

import io
import json
import signal
import subprocess
import threading
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from monitor_cases import stop_process
from process_cases import wait_for
from synthetic import synthetic_game, write_trace

from chaincatch.cli import build_parser, main
from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.monitor import cli as monitor_cli
from chaincatch.monitor.replay_cli import replay
from chaincatch.monitor.sources import MemorySource
from chaincatch.stopping import set_on_signals

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def trace(tmp_path: Path) -> Path:
    return write_trace(
        tmp_path / "game.jsonl",
        synthetic_game(agents=5, width=16, height=16, steps=30, catch_every=10),
    )


class Output(io.StringIO):
    """Captures what a command prints and lets a test wait for its first line."""

    def __init__(self) -> None:
        super().__init__()
        self.line = threading.Event()

    def write(self, text: str) -> int:
        if "\n" in text:
            self.line.set()
        return super().write(text)

    def url(self) -> str:
        assert self.line.wait(10), "the command printed no URL"
        return next(word for word in self.getvalue().split() if word.startswith("http://"))


def serve_in_thread(
    target: Callable[..., object], **kwargs: Any
) -> tuple[threading.Thread, Output, threading.Event]:
    out, stop = Output(), threading.Event()
    thread = threading.Thread(target=target, kwargs={**kwargs, "out": out, "stop": stop})
    thread.start()
    return thread, out, stop


def get_json(url: str) -> dict[str, Any]:
    with urllib.request.urlopen(url, timeout=10) as response:
        info: dict[str, Any] = json.loads(response.read())
    return info


def test_the_replay_and_monitor_options() -> None:
    args = build_parser("replay").parse_args(["replay", "t.jsonl", "--port", "8123", "--open"])
    assert (args.trace, args.port, args.open_browser, args.func.__module__) == (
        "t.jsonl",
        8123,
        True,
        "chaincatch.monitor.replay_cli",
    )
    args = build_parser("monitor").parse_args(
        ["monitor", "--connect", "tcp/127.0.0.1:7447", "--game", "g1", "--terminal"]
    )
    assert (args.connect, args.game, args.terminal, args.port, args.open_browser) == (
        ["tcp/127.0.0.1:7447"],
        "g1",
        True,
        0,
        False,
    )
    with pytest.raises(SystemExit):
        build_parser("replay").parse_args(["replay", "t.jsonl", "--open", "--no-browser"])


def test_replay_serves_the_trace_until_stopped(trace: Path) -> None:
    thread, out, stop = serve_in_thread(replay, trace_path=trace)
    try:
        url = out.url()
        assert get_json(url + "api/info")["mode"] == "replay"
        compact = get_json(url + "api/replay")
        assert compact["game"] == "game" and len(compact["steps"]) == 30
    finally:
        stop.set()
        thread.join(10)
    assert not thread.is_alive()


def test_a_broken_trace_exits_2_naming_the_line(
    tmp_path: Path, trace: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = trace.read_text().splitlines()
    lines[4] = lines[4][:20]
    broken = tmp_path / "broken.jsonl"
    broken.write_text("\n".join(lines) + "\n")
    assert main(["replay", str(broken)]) == 2
    assert "broken.jsonl line 5: not JSON" in capsys.readouterr().err


def test_replay_in_the_terminal(trace: Path) -> None:
    out = io.StringIO()
    assert replay(trace, terminal=True, speed=0, out=out) == 0
    assert "GAME OVER" in out.getvalue() and "cycle 30/3000" in out.getvalue()


def test_monitor_serves_a_live_source(trace: Path) -> None:
    source = MemorySource(synthetic_game(agents=5, width=16, height=16, steps=10))
    thread, out, stop = serve_in_thread(monitor_cli.monitor, source=source)
    try:
        url = out.url()
        wait_for(lambda: get_json(url + "api/games")["games"], "the game list")
        games = get_json(url + "api/games")["games"]
        assert games and games[0]["agents"] == 5
    finally:
        stop.set()
        thread.join(10)
    assert not thread.is_alive()


def test_monitor_in_the_terminal_closes_its_source() -> None:
    source = MemorySource(synthetic_game(agents=4, width=12, height=12, steps=5))
    source.end()
    out = io.StringIO()
    assert monitor_cli.monitor(source, terminal=True, out=out) == 0
    assert "GAME OVER" in out.getvalue()


@pytest.mark.integration
@pytest.mark.parametrize("sigint_ignored", [False, True], ids=["foreground", "background"])
def test_the_replay_command_stops_cleanly_on_ctrl_c(trace: Path, sigint_ignored: bool) -> None:
    """Also when started as a script's background job, which inherits SIGINT ignored (so
    Python never raises KeyboardInterrupt): `kill -INT` still stops it, with exit code 0."""
    argv = chaincatch_argv("replay", str(trace), "--port", "0")
    if sigint_ignored:
        argv = ["sh", "-c", 'trap "" INT; exec "$@"', "sh", *argv]
    process = subprocess.Popen(
        argv,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout is not None
        line = process.stdout.readline()
        url = next(word for word in line.split() if word.startswith("http://"))
        with urllib.request.urlopen(url, timeout=10) as response:
            assert b"chaincatch monitor" in response.read()
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=10) == 0
    finally:
        stop_process(process)


def test_the_monitor_gives_back_the_signal_handlers_it_took() -> None:
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    stop = threading.Event()
    with set_on_signals(stop):
        signal.raise_signal(signal.SIGINT)
        assert stop.is_set()
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
