"""The access rules as data: for every key a game uses, who may publish, subscribe, ask, answer.

The router's ACL (protocol/access.py) is made from these grants; the real-process tests
(test_secure_processes.py) check that the router enforces it.
"""

from __future__ import annotations

import pytest

from chaincatch.protocol import keys
from chaincatch.protocol.access import (
    ACTIONS,
    CAMERA,
    COORDINATOR,
    EMULATOR,
    GATEWAY,
    MONITOR,
    PUT,
    QUERY,
    ROBOT,
    SERVE,
    SUBSCRIBE,
    TOKEN,
    WATCH,
    Part,
    grants_of,
    parts_of,
    zenoh_acl,
)


def may(part: Part, action: str, key: str, game: str) -> bool:
    """Whether `part` may do `action` on `key` (a key, or an expression it declares): the
    grants read back, as the router's rules will apply them."""
    return any(a == action and keys.matches(expr, key) for a, expr in grants_of(part, game))


GAME = "lab"
ROBOTS = ("fb1", "fb2")
C, G, M, CAM = Part(COORDINATOR), Part(GATEWAY), Part(MONITOR), Part(CAMERA)
EMU = Part(EMULATOR)
FB1, FB2 = Part(ROBOT, "fb1"), Part(ROBOT, "fb2")
EVERYONE = (C, FB1, FB2, G, M, CAM, EMU)

# key -> action -> who may do it (everyone else may not)
TABLE: dict[str, dict[str, set[Part]]] = {
    keys.join(GAME, "fb1"): {QUERY: {FB1}, SERVE: {C}},
    keys.joins(GAME): {SERVE: {C}},
    keys.state(GAME): {PUT: {C}, SUBSCRIBE: {FB1, FB2, M}},
    keys.move(GAME, "fb1"): {PUT: {FB1}, SUBSCRIBE: {C}},
    keys.moves(GAME): {SUBSCRIBE: {C}},
    keys.declined(GAME, "fb1"): {PUT: {FB1}, SUBSCRIBE: {C}},
    keys.all_declined(GAME): {SUBSCRIBE: {C}},
    keys.events(GAME): {PUT: {C}, SUBSCRIBE: {FB1, FB2, G, M}},
    keys.monitor(GAME): {PUT: {C}, SUBSCRIBE: {M}},
    keys.monitor_header(GAME): {SERVE: {C}, QUERY: {M}},
    keys.monitor_history(GAME): {SERVE: {C}, QUERY: {M}},
    keys.start(GAME): {PUT: {C}, SERVE: {C}, SUBSCRIBE: {G, EMU}, QUERY: {G, EMU}},
    keys.alive(GAME, "fb1"): {TOKEN: {FB1}, WATCH: {C, M}},
    keys.all_alive(GAME): {WATCH: {C, M}},
    keys.coordinator(GAME): {TOKEN: {C}, WATCH: {FB1, FB2, G, M}},
    keys.gateway_goal(GAME): {PUT: {C}, SUBSCRIBE: {G}},
    keys.gateway_done(GAME): {PUT: {G}, SUBSCRIBE: {C, M}},
    keys.gateway_health(GAME): {PUT: {G}, SUBSCRIBE: {C, M}},
    keys.gateway_alive(GAME): {TOKEN: {G}, WATCH: {C, M}},
    keys.camera_poses(GAME): {PUT: {CAM}, SUBSCRIBE: {C, G, M}},
    keys.camera_image(GAME): {PUT: {CAM}, SUBSCRIBE: {M}},
    keys.emulator_truth(GAME): {PUT: {EMU}, SUBSCRIBE: {CAM}},
}


@pytest.mark.parametrize("key", sorted(TABLE))
@pytest.mark.parametrize("action", ACTIONS)
def test_who_may_do_what_on_every_key(key: str, action: str) -> None:
    allowed = TABLE[key].get(action, set())
    for part in EVERYONE:
        assert may(part, action, key, GAME) is (part in allowed), (part, action, key)


def test_nothing_of_another_game_and_nothing_of_the_whole_tree() -> None:
    for part in EVERYONE:
        for action in ACTIONS:
            assert not may(part, action, keys.state("other"), GAME)
            assert not may(part, action, "chaincatch/**", GAME)
            assert not may(part, action, f"{keys.prefix(GAME)}/**", GAME)


def test_one_credential_per_part_named_by_its_common_name() -> None:
    names = [part.common_name for part in parts_of(ROBOTS)]
    assert names == [
        "coordinator", "robot-fb1", "robot-fb2", "gateway", "monitor", "camera", "emulator"
    ]  # fmt: skip


def _rules_of(acl: dict[str, object], cn: str) -> dict[tuple[str, str], list[str]]:
    rules = {r["id"]: r for r in acl["rules"]}  # type: ignore[attr-defined]
    (policy,) = [p for p in acl["policies"] if p["subjects"] == [cn]]  # type: ignore[attr-defined]
    out = {}
    for rule_id in policy["rules"]:
        rule = rules[rule_id]
        out[rule["flows"][0], rule["messages"][0]] = rule["key_exprs"]
    return out


def test_the_router_acl_denies_by_default_and_knows_each_subject() -> None:
    acl = zenoh_acl(GAME, ROBOTS)
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    assert subjects["robot-fb1"] == ["robot-fb1"]
    assert set(subjects) == {
        "coordinator",
        "robot-fb1",
        "robot-fb2",
        "gateway",
        "monitor",
        "camera",
        "emulator",
    }
    assert len({r["id"] for r in acl["rules"]}) == len(acl["rules"])


def test_a_robot_receives_the_declaration_of_the_coordinators_move_subscriber() -> None:
    """Measured: without it an agent's first move goes out and then nothing more."""
    fb1 = _rules_of(zenoh_acl(GAME, ROBOTS), "robot-fb1")
    assert fb1["ingress", "put"] == [keys.declined(GAME, "fb1"), keys.move(GAME, "fb1")]
    assert keys.moves(GAME) in fb1["egress", "declare_subscriber"]
    assert fb1["ingress", "query"] == [keys.join(GAME, "fb1")]
    assert fb1["egress", "declare_queryable"] == [keys.joins(GAME)]
    assert fb1["ingress", "liveliness_token"] == [keys.alive(GAME, "fb1")]
    assert ("ingress", "declare_queryable") not in fb1
    assert keys.move(GAME, "fb2") not in fb1.get(("egress", "put"), [])


def test_the_monitor_never_receives_a_move_or_a_seat() -> None:
    monitor = _rules_of(zenoh_acl(GAME, ROBOTS), "monitor")
    received = monitor["egress", "put"] + monitor["egress", "reply"]
    assert not any(keys.intersects(k, keys.moves(GAME)) for k in received)
    assert not any(keys.intersects(k, keys.joins(GAME)) for k in received)
    assert not [flow for flow, message in monitor if flow == "ingress" and message == "put"]
