"""Who may do what on a game's keys: the access rules as data, and the router's ACL from them.

Every process of a secured game holds one credential, a certificate whose common name says
which part it is (`coordinator`, `gateway`, `monitor`, `camera`, `emulator`, `robot-NAME`).
`GRANTS` lists, for
every key of `protocol/keys.py` (and the gateway's), which part may publish it, subscribe
to it, ask it, answer it, hold its liveliness token or watch it; `{name}` in a robot's
grant is that robot's own name. Everything not granted is denied at the router.

`zenoh_acl` turns the grants into Zenoh's `access_control` section (deny by default,
subjects by certificate common name). Zenoh judges each message that crosses the router
(ingress: from the part; egress: to it), and each declaration too, so one grant becomes
several rules. Measured on eclipse-zenoh 1.10 (tests/test_secure_processes.py):

- a publisher must also receive the declarations of the subscribers it publishes to, and
  the rule must include the subscriber's own expression (`move/*`, not `move/fb1`):
  without it the agent's first move goes out and then nothing more, silently;
- a key rule allows a message when the rule's expression includes the message's key (a
  declaration of `move/*` needs a rule of `move/*` or `move/**`).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from chaincatch.protocol import keys

PUT, SUBSCRIBE, QUERY, SERVE, TOKEN, WATCH = "put", "subscribe", "query", "serve", "token", "watch"
ACTIONS = (PUT, SUBSCRIBE, QUERY, SERVE, TOKEN, WATCH)
COORDINATOR, ROBOT, GATEWAY, MONITOR = "coordinator", "robot", "gateway", "monitor"
CAMERA = "camera"
EMULATOR = "emulator"  # `chaincatch emulate-radio --truth`: a lab tests without robots
CREDENTIAL_METADATA = "chaincatch"  # a credential's Zenoh `metadata` entry: {game, part}


@dataclass(frozen=True)
class Grant:
    """`part` may do `action` on `key` (relative to `chaincatch/<game>/`)."""

    part: str
    action: str
    key: str


def _grants(part: str, action: str, *keys_: str) -> tuple[Grant, ...]:
    return tuple(Grant(part, action, key) for key in keys_)


GRANTS: tuple[Grant, ...] = (
    # the coordinator: the only one to seat robots and to say what the game is
    *_grants(COORDINATOR, SERVE, "join/*", "monitor/header", "monitor/history", "start"),
    *_grants(COORDINATOR, PUT, "state", "events", "monitor", "start", "gateway/goal"),
    *_grants(COORDINATOR, SUBSCRIBE, "move/*", "declined/*", "gateway/done", "gateway/health"),
    *_grants(COORDINATOR, SUBSCRIBE, "camera/poses"),  # hardware mode: the trace's "observed"
    *_grants(COORDINATOR, TOKEN, "coordinator"),
    *_grants(COORDINATOR, WATCH, "alive/*", "gateway/alive"),
    # a robot's agent: its own seat, its own moves, its own presence; it reads the game
    *_grants(ROBOT, QUERY, "join/{name}"),
    *_grants(ROBOT, PUT, "move/{name}", "declined/{name}"),
    *_grants(ROBOT, TOKEN, "alive/{name}"),
    *_grants(ROBOT, SUBSCRIBE, "state", "events"),
    *_grants(ROBOT, WATCH, "coordinator"),
    # the XBee gateway: the coordinator's start and goals in, its reports out
    *_grants(GATEWAY, SUBSCRIBE, "start", "gateway/goal", "events"),
    *_grants(GATEWAY, SUBSCRIBE, "camera/poses"),  # where its robots really are: strays back
    *_grants(GATEWAY, QUERY, "start"),
    *_grants(GATEWAY, PUT, "gateway/done", "gateway/health"),
    *_grants(GATEWAY, TOKEN, "gateway/alive"),
    *_grants(GATEWAY, WATCH, "coordinator"),
    # the overhead camera (`chaincatch camera`): its poses and images out; the emulated
    # radio's true poses in, for `--source synthetic`
    *_grants(CAMERA, PUT, "camera/poses", "camera/image"),
    *_grants(CAMERA, SUBSCRIBE, "emulator/truth"),
    # the emulated radio (`chaincatch emulate-radio --truth`): its robots' true poses out;
    # the game's start in (the arena its robots stand in)
    *_grants(EMULATOR, PUT, "emulator/truth"),
    *_grants(EMULATOR, SUBSCRIBE, "start"),
    *_grants(EMULATOR, QUERY, "start"),
    # a monitor: watches; never a move (a move carries its robot's token) nor a seat
    *_grants(MONITOR, SUBSCRIBE, "state", "events", "monitor", "gateway/done", "gateway/health"),
    *_grants(MONITOR, SUBSCRIBE, "camera/poses", "camera/image"),
    *_grants(MONITOR, QUERY, "monitor/header", "monitor/history"),
    *_grants(MONITOR, WATCH, "alive/*", "coordinator", "gateway/alive"),
)


@dataclass(frozen=True)
class Part:
    """One credential holder of a deployment: a role, and a robot's name for a robot."""

    role: str
    name: str = ""

    @property
    def common_name(self) -> str:
        """The certificate's common name, which the router's rules match on."""
        return f"robot-{self.name}" if self.role == ROBOT else self.role


def config_file(part: Part) -> str:
    """The name of `part`'s Zenoh config in the directory of `chaincatch secure`."""
    return f"{part.common_name}.json5"


def parts_of(robots: Sequence[str]) -> tuple[Part, ...]:
    """Every credential of a game with these robots."""
    named = tuple(Part(ROBOT, keys.check_name(name)) for name in robots)
    return (
        Part(COORDINATOR), *named, Part(GATEWAY), Part(MONITOR), Part(CAMERA), Part(EMULATOR)
    )


def grants_of(part: Part, game: str) -> list[tuple[str, str]]:
    """`(action, key expression)` of everything `part` may do in `game`."""
    base = keys.prefix(game)
    return [
        (grant.action, f"{base}/{grant.key.format(name=part.name)}")
        for grant in GRANTS
        if grant.part == part.role
    ]


# --- Zenoh's access_control section ---------------------------------------------------------

Flows = dict[tuple[str, str], set[str]]  # (flow, zenoh message) -> key expressions


def zenoh_acl(game: str, robots: Sequence[str]) -> dict[str, Any]:
    """The router's `access_control`: deny by default, one policy per credential."""
    parts = parts_of(robots)
    everyone = [(a, k) for part in parts for a, k in grants_of(part, game)]
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for part in parts:
        cn = part.common_name
        flows = zenoh_flows(grants_of(part, game), everyone)
        ids = []
        for (flow, message), exprs in sorted(flows.items()):
            ids.append(f"{cn}/{flow}/{message}")
            rules.append(_rule(ids[-1], flow, message, exprs))
        subjects.append({"id": cn, "cert_common_names": [cn]})
        policies.append({"id": cn, "rules": ids, "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _rule(rule_id: str, flow: str, message: str, exprs: Iterable[str]) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": [message],
        "flows": [flow],
        "permission": "allow",
        "key_exprs": sorted(exprs),
    }


def zenoh_flows(mine: Iterable[tuple[str, str]], everyone: Sequence[tuple[str, str]]) -> Flows:
    """The messages one part's grants let through the router, each way."""
    flows: Flows = defaultdict(set)

    def others(action: str, key: str) -> set[str]:  # what the far side declares
        return {k for a, k in everyone if a == action and keys.intersects(k, key)}

    for action, key in mine:
        if action == PUT:
            flows["ingress", "put"].add(key)
            flows["egress", "declare_subscriber"] |= others(SUBSCRIBE, key)
        elif action == SUBSCRIBE:
            flows["ingress", "declare_subscriber"].add(key)
            flows["egress", "put"].add(key)
        elif action == QUERY:
            flows["ingress", "query"].add(key)
            flows["egress", "reply"].add(key)
            flows["egress", "declare_queryable"] |= others(SERVE, key)
        elif action == SERVE:
            flows["ingress", "declare_queryable"].add(key)
            flows["ingress", "reply"].add(key)
            flows["egress", "query"].add(key)
        elif action == TOKEN:
            flows["ingress", "liveliness_token"].add(key)
            flows["egress", "declare_liveliness_subscriber"] |= others(WATCH, key)
        elif action == WATCH:
            for message in ("declare_liveliness_subscriber", "liveliness_query"):
                flows["ingress", message].add(key)
            for message in ("liveliness_token", "reply"):
                flows["egress", message].add(key)
    return {k: v for k, v in flows.items() if v}
