"""`chaincatch secure`: the files it writes, their modes, the certificates' names, bad input."""

from __future__ import annotations

import base64
import json
import stat
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509
from cryptography.x509.oid import NameOID

from chaincatch.cli import main

LAB = Path(__file__).resolve().parents[1] / "deploy" / "lab.toml"
ROBOTS = ("fb1", "fb2", "fb3", "fb4", "fb5", "fb6")


def read_config(path: Path) -> Any:
    """A config of `chaincatch secure`: a comment line, then JSON."""
    return json.loads(path.read_text().split("\n", 1)[1])


def tls_of(config: Any) -> Any:
    return config["transport"]["link"]["tls"]


def common_name_of(pem: bytes) -> str:
    """The common name of a PEM certificate."""
    cert = x509.load_pem_x509_certificate(pem)
    values = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(values[0].value) if values else ""


def pem(tls: Any, key: str) -> bytes:
    return base64.b64decode(tls[key])


def test_one_credential_and_config_per_part(tmp_path: Path) -> None:
    out = tmp_path / "creds"
    assert main(["secure", str(LAB), "--out", str(out)]) == 0
    parts = [
        "coordinator", *(f"robot-{r}" for r in ROBOTS), "gateway", "monitor", "camera", "emulator"
    ]  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["ca.pem", "router.json5", *(f"{p}.json5" for p in parts)]
    )
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    for part in parts:
        path = out / f"{part}.json5"
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        config = read_config(path)
        tls = tls_of(config)
        assert config["mode"] == "client" and tls["enable_mtls"] is True
        assert common_name_of(pem(tls, "connect_certificate_base64")) == part
        assert b"PRIVATE KEY" in pem(tls, "connect_private_key_base64")
        assert all(e.startswith("tls/") for e in config["connect"]["endpoints"])
    assert stat.S_IMODE((out / "router.json5").stat().st_mode) == 0o600


def test_the_router_listens_on_tls_only_with_access_rules(tmp_path: Path) -> None:
    out = tmp_path / "creds"
    assert main(["secure", str(LAB), "--out", str(out)]) == 0
    router = read_config(out / "router.json5")
    assert router["listen"] == {"endpoints": ["tls/0.0.0.0:7447"]}
    assert router["access_control"]["default_permission"] == "deny"
    cert = x509.load_pem_x509_certificate(pem(tls_of(router), "listen_certificate_base64"))
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    dns = names.get_values_for_type(x509.DNSName)
    ips = {str(ip) for ip in names.get_values_for_type(x509.IPAddress)}
    assert {"localhost", "base"} <= set(dns)
    # the coordinator's 127.0.0.1, pi-a's address, pi-b's (from its Zenoh config file)
    assert {"127.0.0.1", "192.168.1.10"} <= ips


def test_an_existing_directory_is_kept_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "creds"
    assert main(["secure", str(LAB), "--out", str(out)]) == 0
    before = (out / "robot-fb1.json5").read_bytes()
    assert main(["secure", str(LAB), "--out", str(out)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (out / "robot-fb1.json5").read_bytes() == before
    assert main(["secure", str(LAB), "--out", str(out), "--force"]) == 0
    assert (out / "robot-fb1.json5").read_bytes() != before


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (
            lambda t: t.replace('[router]\nhost = "base"\nlisten = ["tcp/0.0.0.0:7447"]\n', ""),
            "no [router]",
        ),
        (
            lambda t: t.replace("tcp/192.168.1.10:7447", "udp/192.168.1.10:7447"),
            "cannot be secured",
        ),
    ],
)
def test_a_deployment_that_cannot_be_secured_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: object, says: str
) -> None:
    dep = tmp_path / "lab.toml"
    dep.write_text(change(LAB.read_text()))  # type: ignore[operator]
    (tmp_path / "configs").mkdir()
    for conf in (LAB.parent / "configs").iterdir():
        (tmp_path / "configs" / conf.name).write_text(conf.read_text())
    assert main(["secure", str(dep), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_out_defaults_to_the_deployments_security_dir(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dep = tmp_path / "lab.toml"
    (tmp_path / "configs").mkdir()
    for conf in (LAB.parent / "configs").iterdir():
        (tmp_path / "configs" / conf.name).write_text(conf.read_text())
    dep.write_text(LAB.read_text())
    assert main(["secure", str(dep)]) == 0
    assert (tmp_path / "lab-creds" / "robot-fb1.json5").is_file()
    dep.write_text(
        "\n".join(
            ln
            for ln in LAB.read_text().splitlines()
            if "lab-creds" not in ln and ln != "[security]"
        )
    )
    assert main(["secure", str(dep)]) == 2
    assert "give --out DIR" in capsys.readouterr().err
