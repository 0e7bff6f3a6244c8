"""A path longer than the system allows, and a TOML file nested thousands of levels deep:
one line and exit code 2 wherever they can reach, never a traceback.

- `checks.path_problem` agrees with the system (Hypothesis: it refuses a path exactly
  when `stat` would say "File name too long", for paths of names the system takes);
- every command that takes a path, as an option or inside a file, refuses a long one in
  one line (a table, run through `chaincatch.cli.main`, plus a real process);
- every TOML reader (scenario, robot file, deployment file) refuses a deep file in one
  line, and none reads TOML but through chaincatch/tomlfile.py.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from process_cases import one_error_line, run_cli

from chaincatch import checks
from chaincatch.cli import main
from chaincatch.coordinator.scenario import load_scenario
from chaincatch.deploy.deployment import load_deployment
from chaincatch.errors import ConfigError
from chaincatch.gateway.config import load_radio_config

pytestmark = pytest.mark.process  # these tests run the command as a process

ROOT = Path(__file__).resolve().parents[1]
LONG_NAME = "n" * 300  # one name longer than NAME_MAX
LONG_PATH = "/tmp/" + "/".join(["p" * 200] * 25)  # every name fine, the whole too long
DEEP = "x = " + "[" * 3000 + "]" * 3000 + "\n"
DEEP_TABLE = "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n"


def stat_says_too_long(path: str) -> bool:
    try:
        os.stat(path)
    except OSError as exc:
        return exc.errno == errno.ENAMETOOLONG
    return False


names = st.text(alphabet="aé€_", min_size=1, max_size=85)  # at most 255 bytes: a fine name


@settings(max_examples=60, deadline=None)
@given(parts=st.lists(names, min_size=1, max_size=80))
def test_a_path_of_fine_names_is_refused_exactly_when_the_system_would(
    tmp_path_factory: pytest.TempPathFactory, parts: list[str]
) -> None:
    base = str(tmp_path_factory.getbasetemp())
    path = os.path.join(base, *parts)
    assert bool(checks.path_problem(path)) == stat_says_too_long(path), len(os.fsencode(path))


@given(length=st.integers(1, 600))
def test_a_name_is_refused_exactly_when_the_system_would(length: int) -> None:
    path = f"/tmp/{'é' * (length // 2)}{'a' * (length % 2)}"
    assert bool(checks.path_problem(path)) == stat_says_too_long(path)


def one_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    return one_error_line(err)


@pytest.fixture
def trace(tmp_path: Path) -> Path:
    path = tmp_path / "game.jsonl"
    assert main(["simulate", "--quiet", "--max-steps", "3", "--trace", str(path)]) == 0
    return path


def commands(long: str, trace: Path, tmp_path: Path) -> list[list[str]]:
    """Every command with a path option, given `long` for it."""
    game = ["--agents", "3", "--max-steps", "3", "--quiet"]
    return [
        ["simulate", *game, "--trace", long],
        ["simulate", *game, "--mcap", long],
        ["simulate", *game, "--scenario", long],
        ["simulate", *game, "--escapee", f"{long}.py:f"],
        ["check-strategy", f"{long}.py:f"],
        ["experiment", *game, "--experiments", "1", "--out", long],
        ["experiment", *game, "--experiments", "1", "--out", str(tmp_path / "r"),
         "--escapees", f"{long}.py:f"],
        ["replay", "--terminal", long],
        ["export", str(trace), "--mcap", long],
        ["export", long, "--mcap", str(tmp_path / "x.mcap")],
        ["launch", long, "--dry-run"],
        ["secure", long],
        ["secure", str(ROOT / "deploy" / "lab.toml"), "--out", long],
        ["gateway", "--robots", long, "--port", "emulated"],
        ["emulate-radio", "--robots", long],
        ["play", *game, "--trace", long],
        ["play", *game, "--agent-logs", long],
        ["router", "--config", long],
        ["coordinator", "--journal", long, "--agents", "3", "--connect", "tcp/127.0.0.1:1"],
        ["coordinator", "--trace", long, "--agents", "3", "--connect", "tcp/127.0.0.1:1"],
    ]  # fmt: skip


@pytest.mark.parametrize("long", [f"/tmp/{LONG_NAME}", LONG_PATH], ids=["name", "whole"])
@pytest.mark.parametrize("index", range(20))
def test_every_path_option_refuses_a_path_too_long_in_one_line(
    capsys: pytest.CaptureFixture[str], trace: Path, tmp_path: Path, long: str, index: int
) -> None:
    capsys.readouterr()
    argv = commands(long, trace, tmp_path)[index]
    err = one_line(capsys, argv)
    assert re.search(r"long|cannot read", err), err


@pytest.mark.parametrize(
    "key, line",
    [
        ("[security]\ndir", 'dir = "lab-creds"'),
        ("[gateway] robots", 'robots = "lab-robots.toml"'),
        ("[coordinator] trace", 'trace = "lab-trace.jsonl"'),
        ("[hosts.pi-b] config", 'config = "configs/client.json5"'),
    ],
)
@pytest.mark.parametrize("command", ["launch", "secure"])
def test_a_path_too_long_inside_a_deployment_file_is_one_line_naming_its_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, key: str, line: str, command: str
) -> None:
    text = (ROOT / "deploy" / "lab.toml").read_text()
    assert line in text
    name, _ = line.split(" = ")
    deployment = tmp_path / "lab.toml"
    deployment.write_text(text.replace(line, f'{name} = "{LONG_NAME}"'))
    argv = [command, str(deployment)] + (
        ["--host", "base", "--dry-run"] if command == "launch" else []
    )
    err = one_line(capsys, argv)
    assert f"{deployment}:" in err and "a name in this path is 300 bytes long" in err


@pytest.mark.parametrize("text", [DEEP, DEEP_TABLE], ids=["arrays", "tables"])
@pytest.mark.parametrize(
    "load, what",
    [
        (load_scenario, "scenario file"),
        (load_radio_config, "robot file"),
        (load_deployment, "deployment file"),
    ],
)
def test_every_toml_reader_refuses_a_file_nested_thousands_deep(
    tmp_path: Path, text: str, load: object, what: str
) -> None:
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        load(path)  # type: ignore[operator]
    assert str(caught.value).startswith(f"{path}: the {what} nests arrays or tables too deeply")


def test_nothing_reads_toml_but_the_one_reader() -> None:
    readers = []
    for path in ROOT.rglob("*.py"):
        if {".venv", "build", "tests", ".tools"} & set(path.relative_to(ROOT).parts):
            continue
        if re.search(r"^\s*(import|from)\s+(tomllib|tomli|toml)\b", path.read_text(), re.M):
            readers.append(str(path.relative_to(ROOT)))
    assert readers == ["chaincatch/tomlfile.py"]


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "--scenario", "deep.toml"],
        ["launch", "deep.toml", "--host", "base"],
        ["gateway", "--robots", "deep.toml", "--port", "emulated"],
        ["simulate", "--trace", LONG_PATH],
    ],
)
def test_a_real_process_says_one_line_and_exits_2(tmp_path: Path, argv: list[str]) -> None:
    (tmp_path / "deep.toml").write_text(DEEP)
    done = run_cli(*argv, timeout=60, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "Traceback" not in done.stderr
