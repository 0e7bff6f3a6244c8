"""The command table (`chaincatch/cli.py`): no command is silently left out of --help.

A module of ours that cannot be imported is an error; a command whose module needs an
optional extra that is not installed still shows, naming the extra, and says so when run.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import pytest

from chaincatch import cli
from chaincatch.extras import MODULE_EXTRAS, extra_of

ROOT = Path(__file__).resolve().parent.parent
NEEDS_SECURE = """
from cryptography import x509  # the 'secure' extra

def register(sub):
    sub.add_parser("needy", help="a command that needs cryptography").set_defaults(func=run)

def run(args):
    return 0
"""


def command_table(monkeypatch: pytest.MonkeyPatch, table: dict[str, str]) -> None:
    monkeypatch.setattr(cli, "COMMANDS", {**cli.COMMANDS, **table})


def test_every_command_of_the_table_is_in_the_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    shown = capsys.readouterr().out
    assert all(f"\n    {name}" in shown for name in cli.COMMANDS), shown


def test_a_command_module_of_ours_that_is_missing_is_an_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    command_table(monkeypatch, {"ghost": "chaincatch.monitor.ghost_cli"})
    with pytest.raises(ModuleNotFoundError, match=r"chaincatch\.monitor"):
        cli.build_parser()


def test_a_command_whose_module_imports_a_missing_module_of_ours_is_an_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "cc_cmd_broken.py").write_text("import chaincatch.nowhere\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    command_table(monkeypatch, {"broken": "cc_cmd_broken"})
    with pytest.raises(ModuleNotFoundError, match=r"chaincatch\.nowhere"):
        cli.build_parser()


def test_a_command_that_needs_a_missing_extra_says_which_to_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "cc_cmd_needy.py").write_text(NEEDS_SECURE)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "cryptography", None)  # as if it were not installed
    command_table(monkeypatch, {"needy": "cc_cmd_needy"})
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    help_line = next(line for line in capsys.readouterr().out.splitlines() if "needy" in line)
    assert "needs the 'secure' extra: pip install 'chaincatch[secure]'" in help_line
    assert cli.main(["needy", "--any", "thing"]) == 2
    error = capsys.readouterr().err.strip()
    assert error == (
        "chaincatch needy: error: this command needs the 'secure' extra: "
        "pip install 'chaincatch[secure]'"
    )


def test_a_missing_dependency_that_no_extra_brings_is_an_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "cc_cmd_numpy.py").write_text("import numpy\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(sys.modules, "numpy", None)
    command_table(monkeypatch, {"numeric": "cc_cmd_numpy"})
    with pytest.raises(ModuleNotFoundError, match="numpy"):
        cli.build_parser()


def test_the_table_of_extras_names_every_optional_extra_of_pyproject() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = set(project["optional-dependencies"]) - {"dev"}
    assert set(MODULE_EXTRAS.values()) == extras
    assert extra_of("foxglove.websocket") == "foxglove"
    assert extra_of("chaincatch.deploy") is None and extra_of(None) is None


def test_the_version_line_is_made_only_when_it_is_asked_for(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    made: list[str] = []
    real = cli.version_line

    def counted() -> str:
        made.append("made")
        return real()

    monkeypatch.setattr(cli, "version_line", counted)
    parser = cli.build_parser("simulate")
    parser.parse_args(["simulate", "--agents", "5"])
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    assert made == []  # neither building the parser nor another command line made it
    capsys.readouterr()
    with pytest.raises(SystemExit) as stopped:
        parser.parse_args(["--version"])
    assert stopped.value.code == 0 and made == ["made"]
    assert capsys.readouterr().out == real() + "\n"  # as argparse's own version action
