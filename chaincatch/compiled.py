"""The compiled kernels of the core (the `fast` extra: numba), loaded on first use.

The strategies and the rules each keep a numpy reference; their kernels modules
(agent/kernels.py, coordinator/kernels.py) import numba, so they are imported only when
they will pay off, and never where numba is missing or CHAINCATCH_CORE=numpy is set.
"""

from __future__ import annotations

import importlib
import os
from functools import lru_cache
from types import ModuleType

CORE_ENV = "CHAINCATCH_CORE"  # "numpy": play every game with the numpy reference


@lru_cache(maxsize=8)
def kernels(module: str) -> ModuleType | None:
    """The kernels module `module`, or None without numba or with CHAINCATCH_CORE=numpy."""
    if os.environ.get(CORE_ENV, "") == "numpy":
        return None
    try:
        return importlib.import_module(module)
    except ImportError as e:
        if e.name not in ("numba", "llvmlite"):
            raise
        return None
