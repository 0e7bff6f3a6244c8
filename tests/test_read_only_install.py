"""An install where nothing is writable still plays with the compiled core.

numba caches compiled functions beside their source, else in the user's cache folder; where
neither is writable it refuses to compile a cached function at all ("cannot cache
function"), which would stop every game at import. chaincatch/compiled.py then caches in a
folder of its own. Tried for real: the install's folder and HOME mounted read-only in a
mount namespace of the test's own (unshare -m, as root).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import chaincatch

TREE = Path(chaincatch.__file__).parent.parent  # the folder the package imports from
pytestmark = [
    pytest.mark.process,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("unshare") is None, reason="needs root and unshare -m"
    ),
]


def read_only(home: Path, command: str) -> subprocess.CompletedProcess[str]:
    script = (
        f"mount --bind {TREE} {TREE} && mount -o remount,bind,ro {TREE} && "
        f"mount --bind {home} {home} && mount -o remount,bind,ro {home} && {command}"
    )
    env = {**os.environ, "HOME": str(home), "XDG_CACHE_HOME": str(home / ".cache")}
    env.pop("NUMBA_CACHE_DIR", None)
    return subprocess.run(
        ["unshare", "-m", "sh", "-c", script],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
        cwd=home,
    )


def test_a_read_only_install_plays_with_the_compiled_core(tmp_path: Path) -> None:
    bare = read_only(tmp_path, f"{sys.executable} -c 'import chaincatch.agent.kernels'")
    if "mount" in bare.stderr and "permission denied" in bare.stderr.lower():
        pytest.skip(f"mount namespaces are not allowed here: {bare.stderr.strip()}")
    assert "cannot cache function" in bare.stderr  # numba alone fails there
    played = read_only(
        tmp_path,
        f"{sys.executable} -m chaincatch simulate --agents 400 --max-steps 5 --seed 3 --json",
    )
    assert played.returncode == 0, played.stderr
    result = json.loads(played.stdout)
    assert result["core"] == "numba" and result["agents"] == 400
