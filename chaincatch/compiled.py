"""The compiled kernels of the core (numba, a dependency wherever it has wheels), loaded on
first use, for the games where they pay off.

The strategies and the rules each keep a numpy reference; their kernels modules
(agent/kernels.py, coordinator/kernels.py) import numba, so they are imported only when
they will pay off, and never where numba is missing or CHAINCATCH_CORE=numpy is set.
Importing numba and loading the cached kernels costs a process about 0.7 s, more than the
numpy reference takes for a whole game of fewer than PAYS_OFF_AGENTS agents: such a game
plays on numpy, unless the process pays the start-up once for game after game (`always`:
an experiment's workers, the PettingZoo environment), or CHAINCATCH_CORE=numba asks for the
kernels. `simulate` and `play` choose alike, so that their traces are the same. Both cores play the
very same games (tests/test_fast_core.py).

The compiled functions are cached on disk (numba's cache beside the source, else in the
user's cache folder), so only a machine's first game pays for compiling them. An install
where neither is writable still plays with the compiled core: it caches in a folder of its
own for the process, and so compiles at every start.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import tempfile
from functools import lru_cache
from types import ModuleType

from chaincatch.errors import ConfigError

CORE_ENV = "CHAINCATCH_CORE"  # "numpy": every game on the reference; "numba": on the kernels
# one game of fewer agents plays faster on numpy than with numba's start-up: `simulate`'s
# wall time, numpy over numba, was 0.79 at 250 agents, 0.97 at 400 and 1.50 at 700
# (farm-bench; bench/bench_core_choice.py measures it again)
PAYS_OFF_AGENTS = 400
_always = False  # set by `always`: every game of this process on the kernels


def always() -> None:
    """From now on every game of this process plays on the compiled kernels, whatever its
    size: the process plays game after game, and numba's start-up is paid once for them all."""
    global _always
    _always = True


CHOICES = ("numba", "numpy", "")  # "": the core where it pays off


def chosen() -> str:
    """CHAINCATCH_CORE, checked: "numba", "numpy" or "" (ConfigError for anything else: a
    typo must not choose a core silently)."""
    choice = os.environ.get(CORE_ENV, "")
    if choice not in CHOICES:
        raise ConfigError(
            f"{CORE_ENV}={choice!r}: give numba or numpy, or unset it for the core that "
            "pays off (chaincatch --version says which is installed)"
        )
    return choice


def compiled_for(agents: int | None) -> bool:
    """Whether a game of `agents` agents plays on the compiled kernels here (None: of any
    size, the kernels being asked for by name)."""
    choice = chosen()
    if choice == "numpy" or not _numba_installed():
        return False
    return choice == "numba" or _always or agents is None or agents >= PAYS_OFF_AGENTS


def kernels(module: str, agents: int | None = None) -> ModuleType | None:
    """The kernels module `module` for a game of `agents` agents, or None where the numpy
    reference plays it (`compiled_for`; numba missing)."""
    return _load(module) if compiled_for(agents) else None


@lru_cache(maxsize=1)
def _numba_installed() -> bool:
    return importlib.util.find_spec("numba") is not None


@lru_cache(maxsize=8)
def _load(module: str) -> ModuleType | None:
    try:
        return _import_caching(module)
    except ImportError as e:
        if e.name not in ("numba", "llvmlite"):
            raise
        return None


def _import_caching(module: str) -> ModuleType:
    try:
        return importlib.import_module(module)
    except RuntimeError as e:  # numba: "cannot cache function ...: no locator available"
        if "cannot cache" not in str(e):
            raise
    from numba.core import config

    ours = [m for m in sys.modules if m.startswith("chaincatch.") and m.endswith(".kernels")]
    for name in ours:
        del sys.modules[name]  # half-imported: import them again, caching elsewhere
    setattr(config, "CACHE_DIR", tempfile.mkdtemp(prefix="chaincatch-numba-"))  # noqa: B010 (not in its stubs)
    return importlib.import_module(module)


def core_name(agents: int | None = None) -> str:
    """Which core plays a game of `agents` agents (None: the one installed for the largest):
    "numba" (the compiled kernels) or "numpy" (the reference)."""
    return "numba" if compiled_for(agents) else "numpy"
