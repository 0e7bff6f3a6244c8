"""A coordinator SIGKILLed mid-game and started again with the same command line resumes it.

Every part is a separate process, as a lab runs them: `chaincatch coordinator --journal`
listening on 127.0.0.1, four `chaincatch agent` processes connected to it. The coordinator
is killed once its trace has 30 cycles, then run again with the very same arguments: it
takes the game up from its journal, the agents (which waited, --coordinator-grace) ask for
their seats again, and the game is played to its end. The finished trace is `simulate`'s,
byte for byte: no step twice, none missing, no move missed.

With `--rate 25` the kill lands almost always between two cycles (while the coordinator
keeps the pace, after the cycle is journaled); with no rate, while a cycle collects its
moves (the agents answer within milliseconds, so a cycle is mostly that).
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from process_cases import expected_trace, trace_steps, wait_for

from chaincatch.coordinator.engine import simulate
from chaincatch.coordinator.journal import read_journal
from chaincatch.deploy.play import PlayOptions, play
from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol import keys
from chaincatch.protocol.feed_history import decode_history
from chaincatch.protocol.params import make_params
from chaincatch.protocol.zconfig import ZenohOptions, build_config
from chaincatch.protocol.zenoh_transport import ZenohTransport

pytestmark = pytest.mark.integration

# A random chain: the game lasts to its cap.
GAME = [
    "--agents",
    "4",
    "--seed",
    "21",
    "--width",
    "30",
    "--height",
    "30",
    "--max-steps",
    "150",
    "--chain",
    "random",
]
KILL_AFTER = 30  # cycles in the trace


def asked_history(endpoint: str, game: str) -> list[dict[str, Any]] | None:
    """The coordinator's monitor history, asked over a real Zenoh session (None: no answer)."""
    config = build_config(ZenohOptions(connect=(endpoint,)))
    with ZenohTransport.open(config, retry_for=5.0) as monitor:
        answers = monitor.ask(keys.monitor_history(game), b"", 5.0)
    return decode_history(answers[0]) if answers else None


def start(argv: list[str], log: Path) -> subprocess.Popen[bytes]:
    with log.open("ab") as err:
        return subprocess.Popen(
            argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err
        )


@pytest.mark.parametrize("rate", ["25", "0"], ids=["between-cycles", "mid-cycle"])
def test_a_killed_coordinator_resumes_the_game_from_its_journal(tmp_path: Path, rate: str) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    trace, journal = tmp_path / "game.jsonl", tmp_path / "game.journal"
    expected = expected_trace(tmp_path, *GAME)
    coordinator = chaincatch_argv(
        "coordinator", "--game", "resume", *GAME, "--listen", endpoint,
        "--trace", str(trace), "--journal", str(journal), "--rate", rate,
    )  # fmt: skip
    log = tmp_path / "coordinator.log"
    first = start(coordinator, log)
    agents = [
        start(chaincatch_argv("agent", "--robot", f"robot-{i}", "--game", "resume",
                              "--connect", endpoint), tmp_path / f"robot-{i}.log")
        for i in range(4)
    ]  # fmt: skip
    try:
        wait_for(
            lambda: trace_steps(trace) >= KILL_AFTER,
            "the game to get going",
            90,
            while_running=first,
        )
        first.send_signal(signal.SIGKILL)
        first.wait(10)
        killed_at = read_journal(journal.read_bytes()).last_step
        restarted = time.monotonic()
        second = start(coordinator, log)
        wait_for(  # fsynced each cycle: no buffer lag
            lambda: read_journal(journal.read_bytes()).last_step > killed_at,
            f"the resumed game to journal cycle {killed_at + 1}",
            90,
            every=0.01,
            while_running=second,
        )
        print(f"\nkilled after cycle {killed_at}; the next cycle {time.monotonic() - restarted:.2f} s "
              "after the restart (process start included)")  # fmt: skip
        history = asked_history(endpoint, "resume")  # what a monitor started now is given
        if rate != "0":  # a paced game is still on (one at full speed may be over by now)
            assert history is not None, log.read_text()
        if history is not None:
            steps = [frame["step"] for frame in history if frame["type"] == "step"]
            assert steps[:killed_at] == list(range(1, killed_at + 1)), steps  # the journal's
        assert second.wait(120) == 0, log.read_text()
        codes = [agent.wait(60) for agent in agents]
    finally:
        for proc in [first, *agents]:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert KILL_AFTER <= killed_at < 150
    assert codes == [0, 0, 0, 0]
    assert trace.read_text() == expected.read_text()
    assert "resumed from its journal at cycle" in log.read_text()


def test_play_with_a_journal_journals_every_cycle_it_plays(tmp_path: Path) -> None:
    """`PlayOptions.journal` (bench_play --journal measures its cost): one record a cycle."""
    params = make_params(agents=3, seed=4, width=20, height=20, max_steps=25, chain="random")
    path = tmp_path / "play.journal"
    outcome, codes = play(params, options=PlayOptions(journal=str(path)))
    journal = read_journal(path.read_bytes())
    assert codes == {f"robot-{i}": 0 for i in range(3)}
    assert outcome.result == simulate(params)
    assert [c["step"] for c in journal.cycles] == list(range(1, outcome.played + 1))
    assert sorted(journal.tokens) == [0, 1, 2]
