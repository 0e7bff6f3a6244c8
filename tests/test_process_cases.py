"""The tests' one poller, `process_cases.wait_for`: it gives back what it waited for, and
fails saying what that was, at its deadline or as soon as the process it watches is gone;
`wait_for_event`, the same over an inbox.
And `one_error_line`, the check of a bad input's one line; `same_game_as_simulate`, the
check that a game played is simulate's."""

from __future__ import annotations

import queue
import subprocess
import sys
from itertools import count
from pathlib import Path

import pytest
from process_cases import (
    expected_game,
    one_error_line,
    same_game_as_simulate,
    wait_for,
    wait_for_event,
)

from chaincatch.protocol.transport import Inbox, Received


def test_it_returns_the_first_true_value_of_the_condition() -> None:
    polls = count(1)

    def third() -> int | None:
        n = next(polls)
        return n if n >= 3 else None

    assert wait_for(third, "the third poll", 5, every=0.01) == 3


def test_at_its_deadline_it_fails_naming_what_it_waited_for() -> None:
    with pytest.raises(AssertionError, match=r"timed out after 0\.05 s waiting for a miracle"):
        wait_for(lambda: False, "a miracle", 0.05, every=0.01)


def test_what_is_said_only_when_it_fails() -> None:
    said: list[str] = []

    def what() -> str:
        said.append("asked")
        return "the tail of a log"

    assert wait_for(lambda: True, what, 5)
    assert said == []
    with pytest.raises(AssertionError, match="waiting for the tail of a log"):
        wait_for(lambda: False, what, 0.01, every=0.01)
    assert said == ["asked"]


@pytest.mark.process
def test_it_fails_at_once_when_the_process_it_watches_has_exited() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    proc.wait(timeout=60)
    # a deadline far away: only the exit can end this wait
    with pytest.raises(AssertionError, match=r"the process exited \(3\) while waiting for x"):
        wait_for(lambda: False, "x", 600, while_running=proc)


@pytest.mark.process
def test_a_condition_met_by_a_process_that_then_exited_still_counts() -> None:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait(timeout=60)
    assert wait_for(lambda: "done", "its last word", 5, while_running=proc) == "done"


def test_one_error_line_is_the_line_and_holds_every_word() -> None:
    said = "chaincatch play: error: --drift 1.5: give a fraction from 0 to 1\n"
    assert one_error_line(said, "--drift 1.5", "fraction") == said
    progress = "waiting for 3 robots\nchaincatch coordinator: error: disk full\n"
    assert one_error_line(progress, "disk full", among="error:") == progress.splitlines()[1]


@pytest.mark.parametrize(
    ("stderr", "words", "among"),
    [
        ("chaincatch: error: one\nchaincatch: error: two\n", (), None),  # two lines
        ("chaincatch: error: no end of line", (), None),
        ("Traceback (most recent call last): error:\n", (), None),
        ("chaincatch: error: disk full\n", ("--journal",), None),  # a word missing
        ("waiting\nchaincatch: error: one\n", (), None),  # more said, no `among`
        ("a: error: one\nb: error: two\n", (), "error:"),
        ("waiting for 3 robots\n", (), "error:"),
    ],
)
def test_one_error_line_fails_on_anything_else(
    stderr: str, words: tuple[str, ...], among: str | None
) -> None:
    with pytest.raises(AssertionError):
        one_error_line(stderr, *words, among=among)


@pytest.mark.process
def test_same_game_as_simulate_holds_for_simulates_game_and_for_no_other(tmp_path: Path) -> None:
    game = ["--agents", "3", "--max-steps", "4", "--seed", "2"]
    simulated = expected_game(tmp_path, *game, name="played.jsonl")
    played = subprocess.CompletedProcess(["play"], 0, simulated.result, "")
    same_game_as_simulate(played, simulated.trace, *game)
    said_otherwise = subprocess.CompletedProcess(["play"], 0, simulated.result + " ", "")
    with pytest.raises(AssertionError):  # the same trace, another result line
        same_game_as_simulate(said_otherwise, simulated.trace, *game)
    with pytest.raises(AssertionError):  # a game that did not end well
        same_game_as_simulate(subprocess.CompletedProcess(["play"], 1, "", ""), simulated.trace)
    simulated.trace.write_bytes(simulated.trace.read_bytes().replace(b"}", b" }", 1))
    with pytest.raises(AssertionError):  # a byte off in the trace
        same_game_as_simulate(played, simulated.trace, *game)


def test_wait_for_event_gives_the_first_event_that_matches_and_drops_those_before() -> None:
    inbox: Inbox = queue.SimpleQueue()
    for payload in (b"1", b"2", b"3"):
        inbox.put(Received("k", payload))
    later = wait_for_event(inbox, lambda e: isinstance(e, Received) and e.payload >= b"2", "2")
    assert later == Received("k", b"2")
    assert inbox.get_nowait() == Received("k", b"3")
    with pytest.raises(AssertionError, match=r"timed out after 0\.05 s waiting for a 4"):
        wait_for_event(inbox, lambda e: True, "a 4", 0.05)
