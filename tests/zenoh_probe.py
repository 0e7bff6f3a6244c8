"""One Zenoh action from a process of its own, for the attack tests (test_secure_processes.py).

    python tests/zenoh_probe.py CONFIG ACTION KEY SECONDS [PAYLOAD_HEX]

ACTION is one of put, sub, query, serve, token, watch. The probe opens a session with the
Zenoh config file CONFIG (one of `chaincatch secure`, or one without a credential), prints
`{"ready": true}` once its declaration is made, does its action for SECONDS, and prints one
last JSON line: `{"opened": bool, "count": n}` (samples, replies, queries or tokens seen; for
put and token, how many were sent). A session that cannot be opened prints opened false;
SIGTERM ends the action early (the last line is still printed).
"""

from __future__ import annotations

import json
import signal
import sys
import time
from typing import Any

import zenoh


def say(**fields: Any) -> None:
    print(json.dumps(fields), flush=True)


def act(session: zenoh.Session, action: str, key: str, seconds: float, payload: bytes) -> int:
    seen: list[object] = []
    keep: Any = None
    if action == "sub":
        keep = session.declare_subscriber(key, seen.append)
    elif action == "serve":

        def on_query(query: zenoh.Query) -> None:
            seen.append(query)
            query.reply(query.key_expr, payload)

        keep = session.declare_queryable(key, on_query)
    elif action == "watch":
        keep = session.liveliness().declare_subscriber(key, seen.append, history=True)
    elif action == "token":
        keep = session.liveliness().declare_token(key)
        seen.append(keep)
    stopping: list[int] = []
    signal.signal(signal.SIGTERM, lambda signum, frame: stopping.append(signum))
    say(ready=True)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not stopping:
        if action == "put":
            session.put(key, payload)
            seen.append(1)
        elif action == "query":
            seen += [r for r in session.get(key, payload=payload, timeout=0.5) if r.ok]
        time.sleep(0.1)
    del keep
    return len(seen)


def main(argv: list[str]) -> int:
    config_path, action, key, seconds = argv[:4]
    payload = bytes.fromhex(argv[4]) if len(argv) > 4 else b"probe"
    config = zenoh.Config.from_file(config_path)
    try:
        session = zenoh.open(config)
    except zenoh.ZError:
        say(opened=False, count=0)
        return 0
    with session:
        count = act(session, action, key, float(seconds), payload)
        say(opened=True, count=count)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
