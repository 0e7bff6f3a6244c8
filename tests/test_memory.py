"""The memory an arena needs is counted from the arrays the engine allocates
(protocol/memory.py), not guessed: a real `simulate` process on a large arena takes no more
than the count says, and (with the compiled kernels, which allocate every array the count
lists) not much less. The peak RSS (VmHWM) of a 2500 x 2500 game above the RSS before it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from chaincatch.compiled import kernels
from chaincatch.errors import ConfigError
from chaincatch.protocol.memory import simulate_bytes
from chaincatch.protocol.params import make_params

pytestmark = pytest.mark.process  # every test here starts the command as a process

# In one process: a small game first (the imports, the compiled kernels' compilation), then
# the peak RSS reset (clear_refs 5, Linux) and the large game: its peak above the RSS before.
PEAK = """
import sys
from chaincatch.cli import main

def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024

def game(side):
    side = str(side)
    main(["simulate", "--width", side, "--height", side, "--max-steps", "3", "--quiet"])

game(int(sys.argv[2]))
before = status("VmRSS")
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")
game(int(sys.argv[1]))
print(status("VmHWM") - before)
"""
BIG, SMALL = 2500, 20


def game_bytes(core: str) -> int:
    """The peak memory a BIG x BIG game takes above a process that played a small one."""
    env = {**os.environ, "CHAINCATCH_CORE": core}
    run = subprocess.run(
        [sys.executable, "-c", PEAK, str(BIG), str(SMALL)],
        capture_output=True,
        text=True,
        timeout=300,
        check=True,
        env=env,
    )
    return int(run.stdout.splitlines()[-1])


def counted(side: int) -> int:
    return simulate_bytes(make_params(width=side, height=side))


@pytest.mark.parametrize("core", ["numpy", "numba"])
def test_a_game_takes_no_more_memory_than_its_arena_is_counted(core: str) -> None:
    measured = game_bytes(core)
    count = counted(BIG) - counted(SMALL)
    print(f"{core}: measured {measured / 2**20:.0f} MiB, counted {count / 2**20:.0f} MiB")
    assert measured <= count
    if core == "numba" and kernels("chaincatch.coordinator.kernels") is not None:
        assert measured >= count / 3, "the count is far above what a game takes"


def test_the_default_limit_lets_the_default_arena_and_refuses_a_huge_one() -> None:
    from chaincatch.protocol.memory import DEFAULT_LIMIT, check_memory

    assert check_memory(make_params(), DEFAULT_LIMIT, "play") < DEFAULT_LIMIT / 100
    with pytest.raises(ConfigError, match=r"needs 260\.8 GiB"):
        check_memory(make_params(width=100_000, height=100_000), DEFAULT_LIMIT, "simulate")
