"""The terminal view: the arena in characters (scaled down when small), cycle and catches."""

from __future__ import annotations

import fcntl
import io
import os
import pty
import re
import select
import struct
import subprocess
import termios
from pathlib import Path
from types import SimpleNamespace

import pytest
from synthetic import looping_game, synthetic_game, write_trace

from chaincatch.defaults import DEFAULT_GAME
from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.monitor.hub import Hub
from chaincatch.monitor.record import GameRecord, start_record
from chaincatch.monitor.terminal import choose_scale, colour, follow, render

GAME = list(synthetic_game(agents=8, width=20, height=16, steps=40, catch_every=10, extras=True))


def record_after(count: int) -> GameRecord:
    record = start_record(GAME[0])
    for frame in GAME[1 : count + 1]:
        record.apply(frame)
    return record


def arena_of(lines: list[str], height: int) -> list[str]:
    return lines[3 : 3 + height]


def test_a_roomy_terminal_gets_two_characters_per_cell() -> None:
    record = record_after(12)
    lines = render(record, cols=120, rows=40)
    arena = arena_of(lines, 16)
    assert all(len(row) == 40 for row in arena)
    assert arena[0] == "#" * 40 and arena[-1] == "#" * 40
    frame = record.latest
    assert frame is not None
    for agent, (x, y) in enumerate(frame["positions"]):
        char = arena[16 - 1 - y][2 * x]
        role = frame["roles"][agent]
        expected = {"catcher": "C", "escapee": "e", "chain": "o"}[role]
        if agent == frame["leader"]:
            expected = "L"
        elif agent == frame["target"]:
            expected = "T"
        elif frame["presence"][f"robot-{agent}"] == "missing":
            expected = "?"
        assert char == expected, (agent, x, y)


def test_a_small_terminal_scales_the_arena_down() -> None:
    record = record_after(5)
    lines = render(record, cols=10, rows=14)
    assert all(len(line) <= 10 for line in lines)
    assert choose_scale(20, 16, 10, 6).block == 3
    arena = arena_of(lines, 6)
    assert sum(row.count(c) for row in arena for c in "CeoLT?") >= 1


def test_the_status_shows_cycle_catches_and_the_result() -> None:
    record = start_record(GAME[0])
    for frame in GAME[1:]:
        record.apply(frame)
    text = "\n".join(render(record, cols=100, rows=40))
    last = GAME[-2]["step"]
    assert f"cycle {last}/3000" in text
    assert "GAME OVER" in text
    first = GAME[-1]["catches"][-1]
    assert f"robot-{first['by']} caught robot-{first['caught']}" in text
    assert "rejected" in text


def test_ansi_colours_only_decorate() -> None:
    line = "#  C e o"
    coloured = colour(line)
    assert "\x1b[" in coloured
    assert "".join(part.split("m", 1)[-1] for part in coloured.split("\x1b[")) == line


def test_follow_draws_at_most_fps_and_always_the_end() -> None:
    ticks = iter(i * 0.01 for i in range(10_000))  # 10 ms per clock read
    out = io.StringIO()
    hub = follow(
        GAME,
        out,
        fps=5,
        ansi=False,
        size=lambda: SimpleNamespace(columns=80, lines=30),
        clock=lambda: next(ticks),
    )
    screens = out.getvalue().split("\n\n")
    assert len([s for s in screens if s.strip()]) < len(GAME) / 2
    assert "GAME OVER" in screens[-2] or "GAME OVER" in out.getvalue().rsplit("cycle", 1)[-1]
    assert isinstance(hub, Hub) and hub.games[DEFAULT_GAME].over


def test_follow_waits_politely_for_a_game() -> None:
    out = io.StringIO()
    follow([], out, game="g2", ansi=False, size=lambda: SimpleNamespace(columns=80, lines=30))
    assert "waiting for game 'g2'" in out.getvalue()


def test_the_terminal_says_when_a_game_is_trapped() -> None:
    record = start_record(looping_game()[0])
    for frame in looping_game()[1:]:
        record.apply(frame)
    assert "TRAP: looping between two states since cycle 1" in "\n".join(render(record, 80, 30))


HOSTILE = "\x1b]0;pwned\x07\x1b[2J\x9b31m"  # retitle the window, clear the screen, CSI


def hostile_trace(path: Path) -> Path:
    """A trace whose texts carry escape sequences: a strategy, a robot's name, a reason."""
    frames = list(synthetic_game(agents=6, width=16, height=16, steps=24, catch_every=6))
    frames[0]["params"]["escapee"] = "k-circle" + HOSTILE
    frames[0]["agents"][0]["name"] = "fb1" + HOSTILE
    for frame in frames[1:-1]:
        for event in frame["rejected"]:
            event["reason"] = "broken" + HOSTILE
    return write_trace(path, frames)


@pytest.mark.process
def test_replay_in_a_terminal_prints_no_control_character_of_the_trace(tmp_path: Path) -> None:
    """`replay --terminal` in a real pty (so it draws with its own colours): the trace's
    escape sequences reach the terminal as '?', never as themselves."""
    trace = hostile_trace(tmp_path / "hostile.jsonl")
    command = chaincatch_argv("replay", str(trace), "--terminal")
    out = run_in_pty([*command, "--speed", "0"])
    assert "GAME OVER" in out and "k-circle?]0;pwned?" in out
    assert "\x1b]" not in out and "\x07" not in out and "\x1b[2J" not in out
    assert "\x9b" not in out
    own = re.sub(r"\x1b\[(\?25[lh]|[0-9;]*[mHKJ])", "", out)  # the view's own sequences
    assert "\x1b" not in own


def run_in_pty(command: list[str]) -> str:
    """What `command` writes to a real terminal (a pty), read until it exits."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    process = subprocess.Popen(command, stdin=follower, stdout=follower, stderr=follower)
    os.close(follower)
    chunks = []
    try:
        while True:
            ready, _, _ = select.select([leader], [], [], 30)
            if not ready:
                raise AssertionError("the terminal view wrote nothing for 30 s")
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the pty closed: the process is gone
                break
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(leader)
        if process.poll() is None:
            process.kill()
        process.wait(10)
    assert process.returncode == 0
    return b"".join(chunks).decode("utf-8", "replace")
