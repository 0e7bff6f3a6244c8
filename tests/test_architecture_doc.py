"""docs/architecture.md stays true: every `module.function` its walk-through of a move names
exists, and its table of who may import whom is the one tests/test_layers.py enforces."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

from test_layers import MAY_IMPORT

DOC = (Path(__file__).resolve().parent.parent / "docs" / "architecture.md").read_text()
PARTS = ("protocol", "agent", "coordinator", "gateway", "monitor", "experiment", "deploy", "camera")


def section(name: str) -> str:
    """The text between `<!-- NAME: ... -->` and `<!-- end NAME -->`."""
    found = re.search(rf"<!-- {name}:.*?-->(.*?)<!-- end {name} -->", DOC, re.DOTALL)
    assert found, f"docs/architecture.md has no {name} section"
    return found.group(1)


def named_functions(text: str) -> list[str]:
    """Every `part.module.name` in backticks, in the order written."""
    dotted = re.findall(r"`([a-z_]+(?:\.[A-Za-z_][A-Za-z0-9_]*)+)`", text)
    return [name for name in dotted if name.split(".")[0] in PARTS]


def resolve(dotted: str) -> object:
    """The object `chaincatch.<dotted>` names: the longest importable module, then attributes."""
    names = dotted.split(".")
    for cut in range(len(names), 0, -1):
        try:
            found: object = importlib.import_module("chaincatch." + ".".join(names[:cut]))
        except ModuleNotFoundError:
            continue
        for attribute in names[cut:]:
            found = getattr(found, attribute)
        return found
    raise ModuleNotFoundError(dotted)


def layers_table() -> dict[str, frozenset[str]]:
    rows = re.findall(r"^\| (\w+) \| ([^|]+) \|$", section("layers"), re.MULTILINE)
    table = {}
    for part, allowed in rows:
        if part == "part":
            continue
        names = allowed.strip()
        table[part] = frozenset() if names == "nothing of ours" else frozenset(names.split(", "))
    return table


def test_the_walk_names_functions_that_exist() -> None:
    names = named_functions(section("walk"))
    assert len(names) >= 20, names
    missing = []
    for name in names:
        try:
            if not callable(resolve(name)):
                missing.append(f"{name} (not a function)")
        except (ModuleNotFoundError, AttributeError):
            missing.append(name)
    assert not missing, f"docs/architecture.md names what does not exist: {missing}"


def test_the_walk_goes_from_the_agent_to_the_radio_and_back() -> None:
    names = named_functions(section("walk"))
    assert names[0].startswith("agent.") and "gateway.xbee.encode" in names
    assert names[-1].startswith("protocol.messages.StateMsg")
    assert names.index("gateway.xbee.encode") < names.index("gateway.xbee.StreamDecoder.feed")


def test_the_layers_table_is_the_one_enforced() -> None:
    assert layers_table() == MAY_IMPORT


def test_a_name_that_is_gone_is_found() -> None:
    assert callable(resolve("coordinator.rules.apply_cycle"))
    try:
        resolve("coordinator.rules.no_such_function")
    except AttributeError:
        return
    raise AssertionError("a missing function resolved")
