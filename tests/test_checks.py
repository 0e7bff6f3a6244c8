"""The validation layer (chaincatch/checks.py) and the TOML reader (chaincatch/tomlfile.py)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from chaincatch import checks
from chaincatch.errors import ConfigError
from chaincatch.tomlfile import load_toml


@pytest.mark.parametrize("text", ["5.9", "1e3", "", "seven", "0x10", "true", "9" * 40])
def test_an_integer_option_takes_decimal_digits_only(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="integer"):
        checks.integer()(text)


def test_an_integer_option_is_kept_in_its_range() -> None:
    seed = checks.integer(0, checks.INT64_MAX)
    assert seed("7") == 7 and seed(str(checks.INT64_MAX)) == checks.INT64_MAX
    for text in ("-1", str(checks.INT64_MAX + 1), "99999999999999999999999"):
        with pytest.raises(argparse.ArgumentTypeError, match="from 0 to"):
            seed(text)


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "NaN", "1e999", "x"])
def test_a_number_option_is_finite(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="finite number"):
        checks.number()(text)


def test_seconds_are_more_than_zero() -> None:
    assert checks.seconds("0.5") == 0.5
    for text in ("0", "-1", "nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="> 0"):
            checks.seconds(text)


@pytest.mark.parametrize("name", ["a/b*", "", "a b", "x$", "#", "a?b", "@", "**", "é", "a" * 65])
def test_a_name_is_one_chunk_of_a_zenoh_key(name: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="Zenoh key"):
        checks.key_name()(name)
    with pytest.raises(ConfigError, match="a name is"):
        checks.exact_name(name, "f:1: name")


@pytest.mark.parametrize("value", [5.9, 5.0, True, "7", None, [1]])
def test_a_file_integer_is_an_integer_and_nothing_else(value: object) -> None:
    with pytest.raises(ConfigError, match="give an integer"):
        checks.exact_int(value, "f:1: x")


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, True, "1.5"])
def test_a_file_number_is_finite_and_not_a_bool_or_a_string(value: object) -> None:
    with pytest.raises(ConfigError, match="finite number"):
        checks.exact_number(value, "f:1: k")


def test_an_int_is_a_number() -> None:
    assert checks.exact_number(3, "k") == 3.0 and type(checks.exact_number(3, "k")) is float


def test_unknown_keys_are_named_with_the_known_ones() -> None:
    with pytest.raises(ConfigError, match=r"f:3: arena.widht: unknown key; known: height, width"):
        checks.only_keys({"widht": 1}, ("width", "height"), lambda k: f"f:3: arena.{k}")


@pytest.mark.parametrize(
    ("text", "size"), [("2GiB", 2 * 2**30), ("512MiB", 512 * 2**20), ("3GB", 3 * 10**9)]
)
def test_sizes_take_units(text: str, size: int) -> None:
    assert checks.byte_size(text) == size


@pytest.mark.parametrize("text", ["", "2 parsecs", "-1GiB", "0"])
def test_a_size_is_a_positive_number_of_bytes(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="not a size"):
        checks.byte_size(text)


def test_an_existing_output_is_kept_without_force(tmp_path: Path) -> None:
    old = tmp_path / "trace.jsonl"
    old.write_text("mine\n")
    with pytest.raises(ConfigError, match=r"--trace .*exists; give --force"):
        checks.new_file(old, "--trace")
    checks.new_file(old, "--trace", force=True)
    with pytest.raises(ConfigError, match="is a directory"):
        checks.new_file(tmp_path, "--json", force=True)
    with pytest.raises(ConfigError, match="no folder"):
        checks.new_file(tmp_path / "no" / "t.jsonl", "--trace")
    with pytest.raises(ConfigError, match="is a file, not a directory"):
        checks.out_dir(old)
    assert old.read_text() == "mine\n"


LAB = """\
# a deployment
[game]
id = "lab"

[coordinator]
host = "base"
deadline = 10

[[robots]]
name = "a"

[[robots]]
name = "b"
host = "pi"
[robots.extra]
"quoted key" = 1
"""


def test_the_line_of_every_key_is_kept(tmp_path: Path) -> None:
    path = tmp_path / "lab.toml"
    path.write_text(LAB)
    doc = load_toml(path, "deployment file")
    assert doc.at("coordinator", "deadline") == f"{path}:7: coordinator.deadline"
    assert doc.at("robots", 1, "host") == f"{path}:14: robots[1].host"
    assert doc.at("robots", 1) == f"{path}:12: robots[1]"
    assert doc.at("robots", 0, "nothing") == f"{path}:9: robots[0].nothing"
    assert doc.line("robots", 1, "extra", "quoted key") == 16
    assert doc.at() == str(path)


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b"a = 1\nb = \xff\n", ":2: the scenario file is not UTF-8 text (byte 0xff)"),
        (b"a = 1\n\nb = = 2\n", ":3: the scenario file is not valid TOML: "),
        (b"a = 1\na = 2\n", ":2: the scenario file is not valid TOML: "),
    ],
)
def test_file_errors_name_the_file_and_line(tmp_path: Path, content: bytes, needle: str) -> None:
    path = tmp_path / "s.toml"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as caught:
        load_toml(path, "scenario file")
    assert str(caught.value).startswith(f"{path}{needle}")
    assert "\n" not in str(caught.value)


@given(st.text(max_size=200))
def test_any_text_is_read_or_refused_in_one_line(text: str) -> None:
    from chaincatch.tomlfile import key_lines

    key_lines(text)  # never raises: the line finder reads anything


def every_option() -> list[tuple[str, argparse.Action]]:
    from chaincatch.cli import build_parser

    parser = build_parser()
    commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [
        (f"{name} {'/'.join(action.option_strings) or action.dest}", action)
        for name, sub in commands.choices.items()
        for action in sub._actions
    ]


def test_every_number_option_of_every_command_is_checked() -> None:
    """No bare int or float: each number goes through chaincatch/checks.py (exact, finite,
    in range), so that NaN, inf, 5.9 or 1e3 is one line and exit 2 everywhere."""
    bare = [name for name, action in every_option() if action.type in (int, float)]
    assert bare == []
    assert len(every_option()) > 150  # every command's parser was read
