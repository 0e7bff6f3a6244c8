"""A session that cannot open says why: which credential, which CA, TLS or not, and what
to do; no Rust source path reaches the user.

Two deployments are secured (`chaincatch secure`, two CAs); the first's router runs its
router.json5 (TLS, mutual), and a plain router listens beside it. A `chaincatch agent`
then dials them as a careless user would.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from process_cases import run_cli, wait_for_port

from chaincatch.deploy.processes import chaincatch_argv, free_port
from chaincatch.protocol.zconfig import zenoh_words

pytestmark = pytest.mark.integration
pytest.importorskip("cryptography")


def deployment(port: int) -> str:
    robots = "".join(f'[[robots]]\nname = "{n}"\nhost = "base"\n' for n in ("fb1", "fb2"))
    return (
        f'[game]\nid = "sess"\n[router]\nhost = "base"\nlisten = ["tcp/127.0.0.1:{port}"]\n'
        f'[coordinator]\nhost = "base"\n[hosts.base]\nconnect = ["tcp/127.0.0.1:{port}"]\n' + robots
    )


@dataclass(frozen=True)
class Routers:
    ours: Path  # the credentials of the secured router's deployment
    theirs: Path  # another deployment's (another CA)
    tls_port: int
    plain_port: int


@pytest.fixture(scope="module")
def routers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Routers]:
    base = tmp_path_factory.mktemp("sessions")
    tls_port, plain_port = free_port(), free_port()
    for name in ("ours", "theirs"):
        (base / f"{name}.toml").write_text(deployment(tls_port))
        subprocess.run(
            chaincatch_argv("secure", str(base / f"{name}.toml"), "--out", str(base / name)),
            check=True, capture_output=True,
        )  # fmt: skip
    procs = [
        subprocess.Popen(chaincatch_argv("router", "--config", str(base / "ours" / "router.json5")),
                         stdin=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        subprocess.Popen(chaincatch_argv("router", "--listen", f"tcp/127.0.0.1:{plain_port}"),
                         stdin=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    ]  # fmt: skip
    try:
        wait_for_port(tls_port, procs[0])
        wait_for_port(plain_port, procs[1])
        yield Routers(base / "ours", base / "theirs", tls_port, plain_port)
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(30)


def agent(*argv: str) -> str:
    """The one line a refused `chaincatch agent --robot fb1` prints (exit code checked)."""
    ran = run_cli(
        "agent", "--robot", "fb1", "--game", "sess", "--join-timeout", "1", *argv,
        timeout=60, stdin=subprocess.DEVNULL,
    )  # fmt: skip
    assert ran.returncode in (1, 2), ran.stderr
    assert "Traceback" not in ran.stderr and ".rs:" not in ran.stderr, ran.stderr
    lines = ran.stderr.strip().splitlines()
    assert len(lines) == 1, ran.stderr
    return lines[0]


def test_a_credential_of_another_ca_is_named_as_such(routers: Routers) -> None:
    line = agent("--config", str(routers.theirs / "robot-fb1.json5"))
    assert f"the router at tls/127.0.0.1:{routers.tls_port} has a certificate of another CA" in line
    assert "the credential of robot-fb1 (game sess)" in line and "another deployment" in line


def test_plain_tcp_against_the_tls_router_says_it_speaks_tls(routers: Routers) -> None:
    line = agent("--connect", f"tcp/127.0.0.1:{routers.tls_port}")
    assert f"the router at 127.0.0.1:{routers.tls_port} speaks TLS" in line
    assert "--config PART.json5 from chaincatch secure" in line


def test_tls_against_a_plain_router_says_it_does_not(routers: Routers) -> None:
    line = agent("--config", str(routers.ours / "robot-fb1.json5"),
                 "--connect", f"tls/127.0.0.1:{routers.plain_port}")  # fmt: skip
    assert f"the router at 127.0.0.1:{routers.plain_port} does not speak TLS" in line
    assert f"give --connect tcp/127.0.0.1:{routers.plain_port} without a credential" in line


def test_nothing_listening_is_said_so() -> None:
    port = free_port()
    line = agent("--connect", f"tcp/127.0.0.1:{port}")
    assert f"nothing listens at 127.0.0.1:{port}" in line


def test_another_robots_credential_points_at_the_credential(routers: Routers) -> None:
    fb2 = routers.ours / "robot-fb2.json5"
    line = agent("--config", str(fb2))
    assert f"--config {fb2} is robot fb2's credential, not robot fb1's" in line
    assert "give robot fb1 its own robot-fb1.json5" in line
    assert "coordinator" not in line


def test_zenoh_words_have_no_rust_source_paths() -> None:
    said = (
        "Unable to connect to any of [Single(tls/127.0.0.1:42739)]!  at /root/.cargo/git/"
        "checkouts/zenoh-9c599d5ef3e0480e/cc83980/zenoh/src/net/runtime/orchestrator.rs:447."
    )
    assert (
        zenoh_words(Exception(said)) == "Unable to connect to any of [Single(tls/127.0.0.1:42739)]!"
    )


def test_a_certificate_of_another_ca_is_refused_by_the_router_and_said_so(
    routers: Routers, tmp_path: Path
) -> None:
    """The router's CA trusted, but the config's own certificate made by another CA."""
    ours = json.loads(strip_comment((routers.ours / "robot-fb1.json5").read_text()))
    theirs = json.loads(strip_comment((routers.theirs / "robot-fb1.json5").read_text()))
    tls = ours["transport"]["link"]["tls"]
    for key in ("connect_certificate_base64", "connect_private_key_base64"):
        tls[key] = theirs["transport"]["link"]["tls"][key]
    mixed = tmp_path / "robot-fb1.json5"
    mixed.write_text(json.dumps(ours))
    line = agent("--config", str(mixed))
    assert (
        f"the router at tls/127.0.0.1:{routers.tls_port} refuses the credential of robot-fb1"
        in line
    )
    assert "not signed by the router's CA" in line


def strip_comment(text: str) -> str:
    """A credential of chaincatch secure: a // comment line, then JSON."""
    return "\n".join(line for line in text.splitlines() if not line.startswith("//"))
