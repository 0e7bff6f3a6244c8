"""The lab of docs/deploy.md and docs/security.md over three Linux network namespaces.

Namespace A is the base station (router, coordinator, an emulated gateway), B and C the
robot hosts, three robots each; B reaches A over one veth link (10.77.1.0/24), C over
another (10.77.2.0/24). As the docs say: `chaincatch secure` on the base station, then
each host's own folder gets the deployment file and its robots' credentials only, each
robot host's `launch` is started once, and the base station's `launch` twice: two games in
a row, each equal to `simulate`. A monitor on robot host B, with the monitor's credential,
started after game 1's first catch, serves every catch of game 1 and follows into game 2
(its page's event stream, read inside B, where its page listens on 127.0.0.1). The addresses exist only inside the namespaces this test creates, and
the namespaces (with their links) are deleted at the end, whatever happens. Skipped where
`ip netns add` is not permitted (CI needs root, or CAP_SYS_ADMIN and CAP_NET_ADMIN, and
iproute2).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from process_cases import expected_trace, trace_steps, wait_for

from chaincatch.deploy.hardware_play import robots_toml
from chaincatch.deploy.processes import chaincatch_argv, stop_all

pytestmark = pytest.mark.integration

TAG = f"cc{os.getpid() % 100000}"
A, B, C = f"{TAG}a", f"{TAG}b", f"{TAG}c"
LINKS = [(A, B, "10.77.1"), (A, C, "10.77.2")]


def ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


def must(*args: str) -> None:
    done = ip(*args)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)}: {done.stderr.strip()}")


@pytest.fixture
def namespaces() -> Iterator[None]:
    if shutil.which("ip") is None:
        pytest.skip("iproute2 (the `ip` command) is not installed")
    made: list[str] = []
    try:
        for ns in (A, B, C):
            done = ip("netns", "add", ns)
            if done.returncode != 0:
                pytest.skip(f"cannot create network namespaces here: {done.stderr.strip()}")
            made.append(ns)
            must("-n", ns, "link", "set", "lo", "up")
        for index, (left, right, net) in enumerate(LINKS):
            ends = (f"{TAG}v{index}x", f"{TAG}v{index}y")
            must("link", "add", ends[0], "type", "veth", "peer", "name", ends[1])
            for ns, end, host in ((left, ends[0], 1), (right, ends[1], 2)):
                must("link", "set", end, "netns", ns)
                must("-n", ns, "addr", "add", f"{net}.{host}/24", "dev", end)
                must("-n", ns, "link", "set", end, "up")
        yield
    finally:
        for index in range(len(LINKS)):
            ip("link", "del", f"{TAG}v{index}x")  # only if it never left the root namespace
        for ns in made:
            ip("netns", "del", ns)


NAMES = [f"robot-{i}" for i in range(6)]
HOSTS = {A: "base", B: "pi-a", C: "pi-b"}
# A game with its first catch early and 84 cycles after it: time for a monitor to start.
GAME = {"seed": 2, "width": 40, "height": 40, "max_steps": 150, "escapee": '"k-circle-rotation"'}


def lab_toml() -> str:
    """docs/deploy.md's lab: its tables, these namespaces' addresses."""
    robots = "".join(
        f'[[robots]]\nname = "{name}"\nhost = "{"pi-a" if i < 3 else "pi-b"}"\n\n'
        for i, name in enumerate(NAMES)
    )
    game = "\n".join(f"{key} = {value}" for key, value in GAME.items())
    return f"""
[game]
id = "lab"
{game}

[security]
dir = "lab-creds"

[router]
host = "base"
listen = ["tcp/0.0.0.0:7447"]

[coordinator]
host = "base"
connect = ["tcp/127.0.0.1:7447"]
join_timeout = 90
trace = "lab-trace.jsonl"

[gateway]
host = "base"
connect = ["tcp/127.0.0.1:7447"]
port = "emulated"
robots = "lab-robots.toml"

[hosts.pi-a]
connect = ["tcp/10.77.1.1:7447"]

[hosts.pi-b]
connect = ["tcp/10.77.2.1:7447"]

{robots}"""


def chaincatch(ns: str, *args: str) -> list[str]:
    return ["ip", "netns", "exec", ns, *chaincatch_argv(*args)]


def spread(tmp: Path) -> dict[str, Path]:
    """Each host's folder, with the files docs/deploy.md's table gives it (`secure` run on
    the base station; the robot hosts get the deployment file and their robots' files)."""
    folders = {ns: tmp / host for ns, host in HOSTS.items()}
    base = folders[A] / "deploy"
    base.mkdir(parents=True)
    (base / "lab.toml").write_text(lab_toml(), encoding="utf-8")
    (base / "lab-robots.toml").write_text(robots_toml(NAMES), encoding="utf-8")
    subprocess.run(chaincatch(A, "secure", "deploy/lab.toml"), cwd=folders[A], check=True)
    for ns, mine in ((B, NAMES[:3]), (C, NAMES[3:])):
        creds = folders[ns] / "deploy" / "lab-creds"
        creds.mkdir(parents=True, mode=0o700)
        shutil.copy(base / "lab.toml", folders[ns] / "deploy" / "lab.toml")
        for name in mine:
            shutil.copy(base / "lab-creds" / f"robot-{name}.json5", creds)
    shutil.copy(base / "lab-creds" / "monitor.json5", folders[B] / "monitor.json5")
    return folders


def launch(ns: str, folder: Path, log: Path, *more: str) -> subprocess.Popen[str]:
    with log.open("a") as sink:
        return subprocess.Popen(
            chaincatch(ns, "launch", "deploy/lab.toml", "--host", HOSTS[ns], *more),
            cwd=folder,
            stdout=sink,
            stderr=subprocess.STDOUT,
            text=True,
        )


# Inside robot host B: the monitor page's event stream, one JSON line per event, to a file;
# started beside the monitor, it tries until the page listens (at most a minute).
READ_EVENTS = """
import json, signal, sys, time
from chaincatch.monitor.sse_client import EventStream
signal.signal(signal.SIGINT, lambda *_: sys.exit(0))  # the test's stop: no traceback
deadline = time.monotonic() + 60
while True:
    try:
        stream = EventStream(sys.argv[1] + "events", timeout=60).__enter__()
        break
    except OSError:
        if time.monotonic() > deadline:
            raise
        time.sleep(0.05)
with open(sys.argv[2], "w") as out:
    for kind, frame in stream.events():
        out.write(json.dumps({"kind": kind, "frame": frame}) + "\\n")
        out.flush()
"""
PAGE_PORT = 8000  # in robot host B's own namespace, made by this test: nothing else is there


@dataclass
class Game:
    """One game as a monitor's page was sent it."""

    catches: list[list[int]] = field(default_factory=list)  # [cycle, by, caught]
    over_at: int | None = None


def whole_lines(path: Path) -> list[Any]:
    """The JSON lines a file being written holds so far (not the one still being written)."""
    text = path.read_text() if path.exists() else ""
    return [json.loads(line) for line in text.split("\n")[:-1]]


def catches_in_trace(trace: Path) -> list[list[int]]:
    """Every catch of a trace (so far), in order: [cycle, by, caught]."""
    steps = whole_lines(trace)
    return [
        [c["step"], c["by"], c["caught"]]
        for step in steps if step["type"] == "step" for c in step["catches"]
    ]  # fmt: skip


def games_served(events: Path) -> list[Game]:
    """The games a monitor's page was sent, in order (a header with a new "started" begins
    the next game): each one's catches, in order, and the cycle its result gives."""
    games: list[Game] = []
    started = None
    for event in whole_lines(events):
        kind, frame = event["kind"], event["frame"]
        if kind == "header" and frame.get("started") != started:
            started = frame.get("started")
            games.append(Game())
        elif kind == "step" and games:
            for c in frame["catches"]:
                if [c["step"], c["by"], c["caught"]] not in games[-1].catches:
                    games[-1].catches.append([c["step"], c["by"], c["caught"]])
        elif kind == "result" and games:
            games[-1].over_at = frame["steps"]
    return games


def served_whole(events: Path, n: int, trace: Path) -> bool:
    """Game `n` (from 1) on the monitor's page, over, with every catch of its trace."""
    served = games_served(events)
    return len(served) == n and served[-1].over_at is not None and (
        served[-1].catches == catches_in_trace(trace))  # fmt: skip


def watch_on_b(folder: Path, tmp: Path, events: Path) -> list[subprocess.Popen[str]]:
    """`chaincatch monitor --config monitor.json5` on robot host B, as whoever watches
    starts it, and a reader of its page's event stream beside it."""
    page = f"http://127.0.0.1:{PAGE_PORT}/"
    with (tmp / "monitor.out").open("w") as sink:
        return [
            subprocess.Popen(
                chaincatch(B, "monitor", "--config", "monitor.json5", "--port", str(PAGE_PORT)),
                cwd=folder, stdout=sink, stderr=subprocess.STDOUT, text=True,
            ),
            subprocess.Popen(
                ["ip", "netns", "exec", B, sys.executable, "-c", READ_EVENTS, page, str(events)],
                stderr=sink, text=True,
            ),
        ]  # fmt: skip


def simulated(tmp: Path) -> bytes:
    options = [
        f"--{key.replace('_', '-')}={str(value).strip(chr(34))}" for key, value in GAME.items()
    ]
    return expected_trace(tmp, "--agents", "6", *options).read_bytes()


def test_the_labs_day_two_secure_games_across_three_namespaces(
    namespaces: None, tmp_path: Path
) -> None:
    folders = spread(tmp_path)
    logs = {ns: tmp_path / f"{HOSTS[ns]}.log" for ns in HOSTS}
    trace1, trace2 = (folders[A] / f"lab-trace.{n}.jsonl" for n in (1, 2))
    events = tmp_path / "events.jsonl"
    began = time.monotonic()
    robots = [launch(ns, folders[ns], logs[ns]) for ns in (B, C)]
    watching: list[subprocess.Popen[str]] = []
    try:
        first = launch(A, folders[A], logs[A])
        wait_for(lambda: trace1.exists() and '"catches":[{' in trace1.read_text(),
                 "game 1's first catch in its trace", 120)  # fmt: skip
        started_at = trace_steps(trace1)
        watching += watch_on_b(folders[B], tmp_path, events)
        wait_for(lambda: games_served(events) != [], "game 1 on the late monitor's page", 60)
        print(
            f"a monitor on pi-a started at game 1's cycle {started_at} (first catch: cycle "
            f"{catches_in_trace(trace1)[0][0]}) was sent game 1 at its cycle {trace_steps(trace1)}"
        )
        assert first.wait(timeout=240) == 0, logs[A].read_text()[-3000:]
        wait_for(lambda: served_whole(events, 1, trace1),
                 "game 1's every catch on the late monitor's page", 60)  # fmt: skip
        second_at = time.monotonic()
        second = launch(A, folders[A], logs[A])
        wait_for(lambda: trace_steps(trace2) > 0, "game 2's first cycle", 120)
        now = time.monotonic()
        print(
            f"launch to the second game's first cycle: {now - began:.1f} s "
            f"({now - second_at:.1f} s after the second launch --host base)"
        )
        assert second.wait(timeout=240) == 0, logs[A].read_text()[-3000:]
        wait_for(lambda: served_whole(events, 2, trace2),
                 "game 2, header to result, on the same page", 60)  # fmt: skip
        assert games_served(events)[0].catches != []
    finally:
        for proc in [*watching, *robots]:
            proc.send_signal(signal.SIGINT)
        codes = stop_all(robots, grace=30)
        monitored = stop_all(watching, grace=20)
        subprocess.run(chaincatch(A, "launch", "deploy/lab.toml", "--stop"), cwd=folders[A],
                       timeout=60, check=False)  # fmt: skip
    watched = (tmp_path / "monitor.out").read_text()
    assert monitored[:1] == [0] and "rejected" not in watched, watched[-2000:]
    assert codes == [0, 0], {ns: logs[ns].read_text()[-2000:] for ns in (B, C)}
    expected = simulated(tmp_path)
    for n in (1, 2):
        assert (folders[A] / f"lab-trace.{n}.jsonl").read_bytes() == expected
        assert (folders[A] / f"lab-trace.{n}.result.json").is_file()
    for ns in (B, C):  # one line per game and host: seated; game over with the result
        said = logs[ns].read_text()
        assert said.count(" seated in game lab\n") == 2, said
        assert said.count(f"{HOSTS[ns]}: game lab over at cycle") == 2, said
    assert "stand still" not in logs[A].read_text()
