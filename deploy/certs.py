"""Certificates for a deployment: one certificate authority, the router's, one per part.

Made with `cryptography` (the `secure` extra): EC P-256 keys, X.509 v3 certificates with
the extensions rustls (Zenoh's TLS) insists on. The router's certificate names every host
and address a part may dial (subject alternative names); a part's certificate carries its
name as the common name, which is what the router's access rules match on.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
from collections.abc import Iterable
from dataclasses import dataclass

from chaincatch.errors import ConfigError
from chaincatch.extras import install_hint

try:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
except ModuleNotFoundError:  # pragma: no cover - the message is the behaviour
    raise ConfigError(
        f"chaincatch secure needs the 'secure' extra: {install_hint('secure')}"
    ) from None

VALID_DAYS = 825  # the longest lifetime common TLS clients still accept for a server


@dataclass(frozen=True)
class Credential:
    """A certificate and its private key, both PEM."""

    common_name: str
    certificate: bytes
    private_key: bytes


@dataclass(frozen=True)
class Authority:
    """The deployment's certificate authority: it signs every other certificate."""

    credential: Credential
    key: ec.EllipticCurvePrivateKey
    cert: x509.Certificate


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "chaincatch"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _pem_key(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _builder(
    subject: str, issuer: x509.Name, public: ec.EllipticCurvePublicKey, now: dt.datetime
) -> x509.CertificateBuilder:
    return (
        x509.CertificateBuilder()
        .subject_name(_name(subject))
        .issuer_name(issuer)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=VALID_DAYS))
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
    )


def new_authority(common_name: str, now: dt.datetime | None = None) -> Authority:
    """A self-signed CA that may sign certificates but no further CAs."""
    now = now or dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    cert = (
        _builder(common_name, _name(common_name), key.public_key(), now)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(key, hashes.SHA256())
    )
    pem = Credential(common_name, cert.public_bytes(serialization.Encoding.PEM), _pem_key(key))
    return Authority(pem, key, cert)


def issue(
    ca: Authority,
    common_name: str,
    hosts: Iterable[str] = (),
    now: dt.datetime | None = None,
) -> Credential:
    """A certificate signed by `ca`: a server's when `hosts` are given, else a client's."""
    now = now or dt.datetime.now(dt.UTC)
    key = ec.generate_private_key(ec.SECP256R1())
    names = [_alt_name(host) for host in dict.fromkeys(hosts)]
    usage = [ExtendedKeyUsageOID.SERVER_AUTH] if names else [ExtendedKeyUsageOID.CLIENT_AUTH]
    builder = (
        _builder(common_name, ca.cert.subject, key.public_key(), now)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.ExtendedKeyUsage(usage), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()),
            critical=False,
        )
    )
    if names:
        builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
    cert = builder.sign(ca.key, hashes.SHA256())
    return Credential(common_name, cert.public_bytes(serialization.Encoding.PEM), _pem_key(key))


def _alt_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)
