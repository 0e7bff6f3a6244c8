"""Issue 12, as a property: any scenario or robot file a user may write (random TOML keys,
values of any type, NaN and infinities, stray bytes) gives either one line on stderr and
exit code 2, or a valid game (a result) or a running emulated radio — never a traceback.

The commands run in this process through `chaincatch.cli.main` (the same code as the
command line, without a Python start per example); an exception that is not one line and
exit code 2 fails the test with its traceback.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from chaincatch.cli import main
from chaincatch.protocol.params import Params

NAMES = ["catcher", "escapee", "k-circle", "naive", "ends", "any", "a/b*", "fb1", "", "grid"]
SCALARS = st.one_of(
    st.integers(-3, 25),
    st.integers(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.sampled_from(NAMES),
    st.text(max_size=6),
)
VALUES = st.one_of(SCALARS, st.lists(st.integers(-2, 20), max_size=3))


def toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        return ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return str(value)


def toml_string(text: str) -> str:
    """A TOML basic string: quotes, backslashes and control characters escaped."""
    escaped = "".join(
        f"\\u{ord(c):04x}" if ord(c) < 0x20 or ord(c) == 0x7F or c in '"\\' else c for c in text
    )
    return f'"{escaped}"'


def toml_key(key: str) -> str:
    return (
        key
        if key.replace("_", "").replace("-", "").isalnum() and key.isascii()
        else json.dumps(key)
    )


def toml_document(top: dict[str, Any]) -> str:
    """Scalars first, then [tables] (nested ones as [a.b]), then [[arrays of tables]]."""
    lines: list[str] = []
    tables: list[tuple[str, dict[str, Any]]] = []
    for key, value in top.items():
        if isinstance(value, dict):
            tables.append((toml_key(key), value))
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            tables += [(f"[{toml_key(key)}]", v) for v in value]  # [[key]]
        else:
            lines.append(f"{toml_key(key)} = {toml_value(value)}")
    for name, table in tables:
        lines.append(f"[{name}]")
        nested = [(k, v) for k, v in table.items() if isinstance(v, dict)]
        lines += [
            f"{toml_key(k)} = {toml_value(v)}" for k, v in table.items() if not isinstance(v, dict)
        ]
        for key, sub in nested:
            lines.append(f"[{name}.{toml_key(key)}]")
            lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in sub.items()]
    return "\n".join(lines) + "\n"


def table(keys: list[str]) -> st.SearchStrategy[dict[str, Any]]:
    return st.dictionaries(st.sampled_from(keys), VALUES, max_size=len(keys))


PARAM_KEYS = [f.name for f in Params.__dataclass_fields__.values()] + ["bogus"]
GOOD_PARAMS = st.fixed_dictionaries(
    {},
    optional={
        "diameter": st.integers(1, 3),
        "escapee": st.sampled_from(["k-circle", "naive", "random", "sliding-slope"]),
        "chain": st.sampled_from(["tagging", "variance", "random"]),
        "catch_by": st.sampled_from(["ends", "any"]),
        "seed": st.integers(0, 2**63 - 1),
        "k": st.floats(0, 50),
        "allow_stay": st.booleans(),
    },
)


@st.composite
def good_scenario(draw: st.DrawFn) -> dict[str, Any]:
    """A scenario that plays: an arena, a few parameters, 2-4 agents on distinct free cells."""
    width, height = draw(st.integers(5, 16)), draw(st.integers(5, 16))
    cells = st.tuples(st.integers(1, width - 2), st.integers(1, height - 2))
    placed = draw(st.lists(cells, min_size=2, max_size=4, unique=True))
    agents: list[dict[str, Any]] = [{"x": x, "y": y} for x, y in placed]
    agents[0]["role"] = "catcher"
    return {
        "arena": {"width": width, "height": height},
        "params": draw(GOOD_PARAMS),
        "agents": agents,
    }


@st.composite
def mutated(
    draw: st.DrawFn, good: st.SearchStrategy[dict[str, Any]], keys: list[str]
) -> dict[str, Any]:
    """`good`, then 0-2 changes: a value of any type anywhere, a key dropped, a key unknown."""
    doc = draw(good)
    for _ in range(draw(st.integers(0, 2))):
        tables = [doc] + [v for v in doc.values() if isinstance(v, dict)]
        tables += [a for v in doc.values() if isinstance(v, list) for a in v if isinstance(a, dict)]
        where = draw(st.sampled_from(tables))
        how = draw(st.sampled_from(["value", "drop", "unknown"]))
        if how == "drop" and where:
            del where[draw(st.sampled_from(sorted(where)))]
        else:
            key = (
                draw(st.sampled_from(keys))
                if how == "value"
                else draw(st.sampled_from(["widht", "rol", "x2"]))
            )
            where[key] = draw(VALUES)
    return doc


SCENARIO_KEYS = [
    "width",
    "height",
    "x",
    "y",
    "role",
    "name",
    *PARAM_KEYS,
    "arena",
    "params",
    "agents",
]
SCENARIO = mutated(good_scenario(), SCENARIO_KEYS)
ROBOT = st.fixed_dictionaries(
    {"driver": st.sampled_from(["grid", "firebird", "roomba"])},
    optional={
        "address16": st.one_of(st.sampled_from(["0001", "FFFF", "FFFE", "0x7e11", "xyz"]), SCALARS),
        "address64": st.one_of(st.sampled_from(["0013A20040A1B2C3", "000000000000FFFF"]), SCALARS),
        "heading": SCALARS,
        "calibration": table(
            ["cell_cm", "speed_cm_s", "turn_deg_s", "settle_s", "reverse", "sped"]
        ),
        "bogus": SCALARS,
    },
)
RADIO_KEYS = ["frames", "baud", "status_timeout_s", "max_attempts", "backoff_s", "queue_limit", "x"]
GOOD_ROBOT = st.fixed_dictionaries(
    {"driver": st.sampled_from(["grid", "firebird"])},
    optional={"heading": st.integers(0, 7)},
)


@st.composite
def good_robots(draw: st.DrawFn) -> dict[str, Any]:
    names = draw(
        st.lists(st.sampled_from(["a", "b", "fb1", "robot-0"]), min_size=1, max_size=3, unique=True)
    )
    robots = {
        name: {**draw(GOOD_ROBOT), "address16": f"{i + 1:04X}"} for i, name in enumerate(names)
    }
    return {"radio": {"baud": 9600}, "robots": robots}


ROBOT_KEYS = [
    "driver",
    "address16",
    "address64",
    "heading",
    "calibration",
    "robots",
    "radio",
    *RADIO_KEYS,
]
ROBOTS_FILE = st.one_of(
    mutated(good_robots(), ROBOT_KEYS),
    st.fixed_dictionaries(
        {
            "robots": st.one_of(
                st.dictionaries(st.sampled_from([*NAMES, "a", "b"]), ROBOT, max_size=3), SCALARS
            )
        },
        optional={"radio": st.one_of(table(RADIO_KEYS), SCALARS)},
    ),
)


@st.composite
def file_bytes(draw: st.DrawFn, document: st.SearchStrategy[dict[str, Any]]) -> bytes:
    """A document as TOML, sometimes with a stray byte in it, sometimes only random bytes."""
    raw = toml_document(draw(document)).encode("utf-8")
    how = draw(st.sampled_from(["as is"] * 6 + ["a byte", "noise"]))
    if how == "a byte":
        at = draw(st.integers(0, len(raw)))
        raw = raw[:at] + bytes([draw(st.integers(0, 255))]) + raw[at:]
    elif how == "noise":
        raw = draw(st.binary(max_size=64))
    return raw


def run_with(raw: bytes, folder: Path, *argv: str) -> tuple[int, str]:
    """Write `raw` to FILE in `folder`, run `argv` (FILE in it: the file) in this process;
    its exit code and stdout, once its stderr is checked: empty or one error line."""
    path = folder / "file.toml"
    path.write_bytes(raw)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(path) if a == "FILE" else a for a in argv])
        except SystemExit as exit_:
            code = exit_.code if isinstance(exit_.code, int) else 1
    assert code in (0, 2), err.getvalue()
    if code == 2:
        line = err.getvalue()
        assert line.count("\n") == 1 and line.startswith(f"chaincatch {argv[0]}: error: "), line
    return code, out.getvalue()


EXAMPLES = settings(
    max_examples=80,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


# the file, the command that reads it (FILE: the file's path), and what its stdout starts with
COMMANDS = {
    "scenario": (
        SCENARIO,
        ["simulate", "--scenario", "FILE", "--max-steps", "5", "--json", "--quiet"],
        '{"finished": ',
    ),
    "robot file": (
        ROBOTS_FILE,
        ["emulate-radio", "--robots", "FILE", "--tcp", "0", "--duration", "0"],
        "socket://127.0.0.1:",
    ),
}


@pytest.mark.parametrize("kind", sorted(COMMANDS))
@EXAMPLES
@given(data=st.data())
def test_any_file_is_one_line_and_exit_2_or_a_game(
    kind: str, data: st.DataObject, tmp_path: Path
) -> None:
    document, argv, started = COMMANDS[kind]
    code, out = run_with(data.draw(file_bytes(document)), tmp_path, *argv)
    assert code == 2 or out.startswith(started), out
