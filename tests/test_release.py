"""The release: `python -m build` makes an sdist and a wheel that `twine check` passes, and
the wheel, installed (not editable) in a clean virtualenv, plays, simulates and serves the
monitor's page from its own files.

The clean virtualenv gets its dependencies at the versions of uv.lock (`uv export`), from
uv's cache when bootstrap filled it, so the test neither waits on the network nor tests
other versions than the rest of the suite.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
import urllib.request
import zipfile
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
UV = ROOT / ".tools" / "bin" / "uv"
pytestmark = pytest.mark.integration

# what a user of the wheel needs besides the code: the page, the Zenoh configs, the examples
DATA = [
    "chaincatch/monitor/static/index.html",
    "chaincatch/monitor/static/app.js",
    "chaincatch/monitor/static/style.css",
    "chaincatch/deploy/configs/client.json5",
    "chaincatch/deploy/configs/router.json5",
    "chaincatch/deploy/lab.toml",
    "chaincatch/deploy/lab-robots.toml",
    "chaincatch/deploy/robots.example.toml",
]


def run(*argv: str | Path, timeout: float = 240, cwd: Path | None = None) -> str:
    """Run argv away from the checkout (whose folders `python -c` would import first)."""
    done = subprocess.run(
        [str(a) for a in argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or tempfile.gettempdir(),
    )
    assert done.returncode == 0, f"{argv}: {done.stdout[-2000:]}{done.stderr[-2000:]}"
    return done.stdout


@pytest.fixture(scope="module")
def dist(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The sdist and wheel, built from the files git has (tracked, or new and not ignored),
    as a fresh clone would: a build of the checkout itself takes in what earlier builds left
    in build/ and *.egg-info, and so hides a package missing from pyproject."""
    tree = tmp_path_factory.mktemp("tree")
    files = run("git", "ls-files", "-z", "--cached", "--others", "--exclude-standard", cwd=ROOT)
    for name in filter(None, files.split("\0")):
        if (ROOT / name).is_file():
            (tree / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, tree / name)
    out = tmp_path_factory.mktemp("dist")
    run(sys.executable, "-m", "build", "--no-isolation", "--outdir", out, tree)
    return out


@pytest.fixture(scope="module")
def installed(dist: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A clean virtualenv with the wheel and its locked dependencies: its bin folder."""
    if not UV.exists():
        pytest.skip("no .tools/bin/uv: run scripts/bootstrap first")
    venv = tmp_path_factory.mktemp("venv") / "v"
    pins = venv.parent / "pins.txt"
    run(UV, "export", "--frozen", "--no-emit-project", "--no-hashes", "-o", pins, cwd=ROOT)
    run(UV, "venv", "--quiet", "--python", sys.executable, venv)
    wheel = next(dist.glob("*.whl"))
    run(UV, "pip", "install", "--quiet", "--python", venv / "bin" / "python", "-c", pins, wheel)
    yield venv / "bin"


def test_both_archives_pass_twine_check(dist: Path) -> None:
    archives = sorted(p.name for p in dist.iterdir())
    assert any(a.endswith(".whl") for a in archives), archives
    assert any(a.endswith(".tar.gz") for a in archives), archives
    out = run(sys.executable, "-m", "twine", "check", "--strict", *sorted(dist.iterdir()))
    assert out.count("PASSED") == 2, out


def test_the_wheel_carries_the_page_the_configs_and_the_examples(dist: Path) -> None:
    names = set(zipfile.ZipFile(next(dist.glob("*.whl"))).namelist())
    assert not [d for d in DATA if d not in names], sorted(names)
    generic = {n.split("/")[0] for n in names} - {"chaincatch"}
    assert all(g.startswith("chaincatch-") for g in generic), generic  # only the dist-info


def test_the_wheel_carries_every_module_of_the_checkout(dist: Path) -> None:
    """Every .py of every package folder (a sub-package left out of `packages` is not)."""
    names = set(zipfile.ZipFile(next(dist.glob("*.whl"))).namelist())
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    missing = []
    for package, folder in tool["package-dir"].items():
        for path in (ROOT / folder).rglob("*.py"):
            inside = path.relative_to(ROOT / folder).as_posix()
            if "__pycache__" in inside:
                continue
            where = f"{package.replace('.', '/')}/{inside}"
            if where not in names:
                missing.append(where)
    assert not missing, f"not in the wheel (add their packages to pyproject): {missing}"


def test_the_installed_command_says_its_version_and_core(installed: Path) -> None:
    out = run(installed / "chaincatch", "--version")
    version = re.fullmatch(r"chaincatch (\S+) \(core: (numba|numpy) \S+\)\n", out)
    assert version, out
    assert version[1] == _project_version()
    assert version[2] == "numba"  # a dependency wherever numba has wheels, as here


def test_the_installed_wheel_simulates_with_the_compiled_core(installed: Path) -> None:
    # a game large enough for the kernels to pay off (chaincatch/compiled.py)
    result = json.loads(
        run(installed / "chaincatch", "simulate", "--agents", "400", "--max-steps", "5", "--json")
    )
    assert result["finished"] in (True, False) and result["agents"] == 400
    assert result["core"] == "numba"
    where = run(installed / "python", "-c", "import chaincatch.agent as a; print(a.__file__)")
    assert where.startswith(str(installed.parent)), where  # not the checkout


def test_the_installed_wheel_plays_over_zenoh(installed: Path, tmp_path: Path) -> None:
    trace = tmp_path / "play.jsonl"
    argv: list[str | Path] = ["play", "--agents", "4", "--max-steps", "30", "--json"]
    argv += ["--trace", trace]
    out = run(installed / "chaincatch", *argv, cwd=tmp_path)
    result = json.loads(out)
    assert result["agents"] == 4
    assert json.loads(trace.read_text().splitlines()[0])["type"] == "header"


def test_the_installed_wheel_serves_the_monitor_page_from_its_files(
    installed: Path, tmp_path: Path
) -> None:
    trace = tmp_path / "game.jsonl"
    run(installed / "chaincatch", "simulate", "--agents", "4", "--trace", trace)
    static = Path(
        run(
            installed / "python",
            "-c",
            "import chaincatch.monitor, pathlib; "
            "print(pathlib.Path(chaincatch.monitor.__file__).parent / 'static')",
        ).strip()
    )
    assert static.is_relative_to(installed.parent), static
    replay = subprocess.Popen(
        [installed / "chaincatch", "replay", trace, "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=tmp_path,
    )
    try:
        assert replay.stdout is not None
        line = replay.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert url, line
        for name in ("", "app.js", "style.css"):
            with urllib.request.urlopen(url[0] + name, timeout=10) as page:
                body = page.read()
            assert body == (static / (name or "index.html")).read_bytes()
    finally:
        replay.terminate()
        replay.communicate(timeout=10)


def _project_version() -> str:
    return str(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"])


def test_the_changelog_starts_with_this_release() -> None:
    changelog = (ROOT / "CHANGELOG.md").read_text()
    first = re.search(r"^## (\S+)", changelog, re.M)
    assert first and first[1] == _project_version(), "CHANGELOG.md: add the release on top"
