"""--rate: a watchable pace that changes only the time, never the game.

`play --rate 20` must give simulate's trace and result byte for byte, and its cycles
must take at least 1/20 s each: the recording's wall times (`--mcap`, stamped when each
cycle's monitor frame goes out) span at least 29 periods over 30 cycles.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
from mcap_cases import read_mcap
from process_cases import run_cli, same_game_as_simulate

from chaincatch.cli import build_parser
from chaincatch.deploy.play_cli import pace

pytestmark = pytest.mark.integration

GAME = ["--agents", "5", "--seed", "4", "--max-steps", "30"]
RATE = 20.0


def test_a_paced_game_is_the_same_game_with_cycles_at_least_one_period_apart(
    tmp_path: Path,
) -> None:
    paced = tmp_path / "paced.jsonl"
    mcap = tmp_path / "paced.mcap"
    played = run_cli(
        "play", *GAME, "--rate", f"{RATE:g}", "--trace", str(paced), "--mcap", str(mcap), "--json"
    )
    same_game_as_simulate(played, paced, *GAME)
    times = [m.log_time for m in read_mcap(mcap) if m.topic == "/state"][1:]  # cycles 1..30
    assert len(times) == 30
    period = 1e9 / RATE
    # cycle k's frame goes out once cycle k+1's state is due: so from frame 1 to frame 30
    # at least 29 periods pass (less only the time to send frame 1), and no two frames
    # come together (a frame's own sending time shifts each one a little)
    assert times[-1] - times[0] >= 29 * period - 0.02e9, (times[-1] - times[0]) / 1e6
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert min(gaps) >= period / 2, f"two cycles {min(gaps) / 1e6:.1f} ms apart"


@pytest.mark.parametrize("command", ["play", "coordinator"])
@pytest.mark.parametrize("rate", ["-1", "nan", "inf"])
def test_a_rate_that_is_not_a_rate_is_one_line_and_exit_2(command: str, rate: str) -> None:
    done = run_cli(command, "--rate", rate)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "--rate" in done.stderr and "as fast as" in done.stderr


@pytest.mark.parametrize(
    ("args", "rate"),
    [
        ([], 0.0),
        (["--monitor"], 10.0),
        (["--monitor", "--rate", "0"], 0.0),
        (["--monitor", "--rate", "2.5"], 2.5),
        (["--monitor", "--hardware", "emulated"], 0.0),  # the robots set the pace
        (["--hardware", "emulated", "--rate", "4"], 4.0),
    ],
)
def test_play_paces_a_watched_game_at_10_by_default(args: list[str], rate: float) -> None:
    parsed = build_parser("play").parse_args(["play", *args])
    assert pace(parsed) == rate
