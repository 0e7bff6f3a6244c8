"""docs/protocol.md lists every key of `protocol/keys.py` and every message of
`protocol/messages.py`, the gateway's included, and README's table every folder: a key,
message or folder added without its line fails here."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

from chaincatch.protocol import keys, messages

DOC = (Path(__file__).resolve().parent.parent / "docs" / "protocol.md").read_text()


def documented_keys() -> set[str]:
    return set(re.findall(r"^\| `(chaincatch/<game>/[^`]*)` \|", DOC, re.MULTILINE))


def key_functions() -> dict[str, str]:
    """Each key function's key for game `<game>` and robot `<name>` (wildcards aside)."""
    found = {}
    for name, function in inspect.getmembers(keys, inspect.isfunction):
        params = list(inspect.signature(function).parameters)
        if function.__module__ != keys.__name__ or params not in (["game"], ["game", "name"]):
            continue
        key = function(*("GAME", "NAME")[: len(params)])
        if name != "prefix" and not key.endswith("*"):
            found[name] = key.replace("GAME", "<game>").replace("NAME", "<name>")
    return found


def message_kinds() -> dict[str, str]:
    classes = inspect.getmembers(messages, inspect.isclass)
    kinds = {name: getattr(cls, "KIND", None) for name, cls in classes}
    return {name: kind for name, kind in kinds.items() if isinstance(kind, str)}


def test_every_key_has_its_line() -> None:
    wanted = key_functions()
    assert {"start", "gateway_goal", "gateway_done", "gateway_health"} <= set(wanted)
    missing = {name: key for name, key in wanted.items() if key not in documented_keys()}
    assert not missing, f"docs/protocol.md has no line for {missing}"
    assert documented_keys() <= set(wanted.values()), "a documented key that is not in keys.py"


def test_every_message_has_its_line() -> None:
    kinds = message_kinds()
    assert {"GameStart", "CycleGoal", "MovesReport", "HealthReport"} <= set(kinds)
    missing = [
        f"{kind} ({name})" for name, kind in kinds.items() if f"| `{kind}` | `{name}` |" not in DOC
    ]
    assert not missing, f"docs/protocol.md's table of messages lacks {missing}"


def test_a_game_step_by_step_shows_the_start_and_the_goal() -> None:
    steps = DOC.split("## A game, step by step", 1)[1].split("\n## ", 1)[0]
    assert "`GameStart`" in steps and "`CycleGoal`" in steps and "`MovesReport`" in steps


def test_the_readme_table_has_every_folder_of_the_tree() -> None:
    root = Path(__file__).resolve().parent.parent
    readme = (root / "README.md").read_text()
    rows = set(re.findall(r"^\| `([^`]+)/`(?:, `([^`]+)/`)? \|", readme, re.MULTILINE))
    listed = {name for row in rows for name in row if name}
    made = {"build", "__pycache__"}  # made by the tools, never committed
    folders = {
        path.name
        for path in root.iterdir()
        if path.is_dir() and path.name[0] != "." and path.name not in made
        and not path.name.endswith(".egg-info")
    }  # fmt: skip
    assert listed == folders
