"""A game over three Linux network namespaces joined by veth links, started by `launch`.

Namespace A runs the router and the coordinator, B and C three agents each; B reaches A
over one veth link (10.77.1.0/24), C over another (10.77.2.0/24). The addresses exist
only inside the namespaces this test creates, and the namespaces (with their links) are
deleted at the end, whatever happens. Skipped where `ip netns add` is not permitted
(CI needs root, or CAP_SYS_ADMIN and CAP_NET_ADMIN, and iproute2).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from chaincatch.deploy.processes import stop_all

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


def deployment(tmp: Path) -> Path:
    robots = "".join(
        f'[[robots]]\nname = "robot-{i}"\nhost = "{B if i < 3 else C}"\n\n' for i in range(6)
    )
    text = f"""
[game]
id = "netns"
seed = 3
max_steps = 150
escapee = "k-circle-rotation"

[router]
host = "{A}"
listen = ["tcp/0.0.0.0:7447"]

[coordinator]
host = "{A}"
connect = ["tcp/10.77.1.1:7447"]
join_timeout = 90
trace = "{tmp / "net.jsonl"}"

[hosts.{B}]
connect = ["tcp/10.77.1.1:7447"]

[hosts.{C}]
connect = ["tcp/10.77.2.1:7447"]

{robots}"""
    path = tmp / "netns.toml"
    path.write_text(text)
    return path


def test_a_game_across_three_namespaces_equals_simulate(namespaces: None, tmp_path: Path) -> None:
    plan = deployment(tmp_path)
    procs = {
        ns: subprocess.Popen(
            [
                "ip",
                "netns",
                "exec",
                ns,
                sys.executable,
                "-m",
                "chaincatch",
                "launch",
                str(plan),
                "--host",
                ns,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for ns in (A, B, C)
    }
    outputs: dict[str, str] = {}
    try:
        for ns, proc in procs.items():
            outputs[ns], _ = proc.communicate(timeout=240)
    finally:
        stop_all(procs.values(), grace=20)
    assert {ns: p.returncode for ns, p in procs.items()} == {A: 0, B: 0, C: 0}, outputs
    simulated = subprocess.run(
        [
            sys.executable,
            "-m",
            "chaincatch",
            "simulate",
            "--agents",
            "6",
            "--seed",
            "3",
            "--max-steps",
            "150",
            "--escapee",
            "k-circle-rotation",
            "--trace",
            str(tmp_path / "sim.jsonl"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert simulated.returncode == 0, simulated.stderr
    assert (tmp_path / "net.jsonl").read_bytes() == (tmp_path / "sim.jsonl").read_bytes()
