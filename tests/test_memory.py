"""Issue 12: the memory an arena needs is counted from the arrays the engine allocates
(protocol/memory.py), not guessed: a real `simulate` process on a large arena takes no more
than the count says, and (with the compiled kernels, which allocate every array the count
lists) not much less. Peak RSS (ru_maxrss) of a 2500 x 2500 game minus a 20 x 20 one."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from chaincatch.compiled import kernels
from chaincatch.errors import ConfigError
from chaincatch.protocol.memory import simulate_bytes
from chaincatch.protocol.params import make_params

PEAK = (
    "import resource, sys\n"
    "from chaincatch.cli import main\n"
    "code = main(sys.argv[1:])\n"
    "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024)\n"
    "sys.exit(code)\n"
)
BIG, SMALL = 2500, 20


def peak_bytes(side: int, core: str) -> int:
    argv = ["simulate", "--width", str(side), "--height", str(side), "--max-steps", "3"]
    env = {**os.environ, "CHAINCATCH_CORE": core}
    run = subprocess.run(
        [sys.executable, "-c", PEAK, *argv, "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env=env,
    )
    return int(run.stdout.splitlines()[-1])


def counted(side: int) -> int:
    return simulate_bytes(make_params(width=side, height=side))


@pytest.mark.parametrize("core", ["numpy", "auto"])
def test_a_game_takes_no_more_memory_than_its_arena_is_counted(core: str) -> None:
    measured = peak_bytes(BIG, core) - peak_bytes(SMALL, core)
    count = counted(BIG) - counted(SMALL)
    print(f"{core}: measured {measured / 2**20:.0f} MiB, counted {count / 2**20:.0f} MiB")
    assert measured <= count
    if core == "auto" and kernels("chaincatch.coordinator.kernels") is not None:
        assert measured >= count / 3, "the count is far above what a game takes"


def test_the_default_limit_lets_the_default_arena_and_refuses_a_huge_one() -> None:
    from chaincatch.protocol.memory import DEFAULT_LIMIT, check_memory

    assert check_memory(make_params(), DEFAULT_LIMIT, "play") < DEFAULT_LIMIT / 100
    with pytest.raises(ConfigError, match=r"needs 260\.8 GiB"):
        check_memory(make_params(width=100_000, height=100_000), DEFAULT_LIMIT, "simulate")
