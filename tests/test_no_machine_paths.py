"""No path of one machine in the package or the benchmarks (code, docstrings, comments)."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FOLDERS = "chaincatch protocol agent coordinator gateway monitor experiment deploy bench scripts"
MACHINE_PATH = re.compile(r"(?<![\w.~-])/(?:work|home|root|Users|tmp)/")


def machine_paths(text: str) -> list[int]:
    """The numbers of the lines of `text` that name a machine's own directory."""
    return [n for n, line in enumerate(text.splitlines(), 1) if MACHINE_PATH.search(line)]


def test_no_source_names_a_machine_path() -> None:
    found = [
        f"{path.relative_to(ROOT)}:{line}"
        for folder in FOLDERS.split()
        for path in sorted((ROOT / folder).rglob("*"))
        if path.is_file() and path.suffix in (".py", ".js", ".html", ".toml", "")
        for line in machine_paths(path.read_text(errors="replace"))
    ]
    assert found == [], "use a relative path or tempfile instead:\n" + "\n".join(found)


def test_the_check_finds_one() -> None:
    assert machine_paths("ok\n    /work/venv/bin/python bench/x.py\n") == [2]
    assert machine_paths("x = '/tmp/chaincatch-1'") == [1]
    assert machine_paths(".venv/bin/python; /dev/ttyUSB0; src/work/x; ~/tmp/a") == []
