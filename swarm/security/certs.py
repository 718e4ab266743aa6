"""A run's certificate authority and one certificate per role, with the ``cryptography`` library
(docs/security.md, "Certificates"; no cryptography of our own).

Keys are EC P-256. The CA signs each role's certificate: CN = the role
(swarm/security/roles.py), SAN = ``localhost``, ``127.0.0.1`` and any ``hosts`` given (the
names others connect to; zenoh checks them on connect), usage both TLS server and client, for
the links are mutual. Certificates are short-lived (:data:`ROLE_DAYS`; the per-run set of
``swarm run --secure`` one day). Private keys are written with permissions 0600, created so
(never readable by others, not even for a moment). Nothing existing is overwritten: a second
``init`` or ``issue`` of the same name is refused.

Files in the directory: ``ca.crt``, ``ca.key``, ``<role>.crt``, ``<role>.key`` and
``roster.json``, which agents each agent certificate speaks for (the world's access control
reads it, swarm/security/acl.py).
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarm.security.roles import agents_named, check_role

CA_DAYS = 30.0
ROLE_DAYS = 7.0
RUN_DAYS = 1.0
"""Validity of the per-run certificates of ``swarm run --secure`` (removed with the run)."""
CA_CERT = "ca.crt"
CA_KEY = "ca.key"
ROSTER = "roster.json"
LOOPBACK_NAMES = ("localhost", "127.0.0.1")


class CertError(ValueError):
    """A certificate directory that cannot be used as asked (the message says why)."""


@dataclass(frozen=True)
class RoleFiles:
    """The files one role's zenoh session needs: the CA to trust, its certificate and key."""

    ca: Path
    cert: Path
    key: Path


def role_files(directory: Path, role: str) -> RoleFiles:
    """The files of ``role`` in ``directory``; CertError if one is missing."""
    check_role(role)
    files = RoleFiles(
        ca=directory / CA_CERT, cert=directory / f"{role}.crt", key=directory / f"{role}.key"
    )
    for path in (files.ca, files.cert, files.key):
        if not path.is_file():
            raise CertError(
                f"{path} is missing: make it with `swarm certs init {directory}` and "
                f"`swarm certs issue {role} --dir {directory}`"
            )
    return files


def _write_new(path: Path, data: bytes, mode: int) -> None:
    """Write a file that must not exist yet, created with ``mode`` (a key: 0600)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    except FileExistsError:
        raise CertError(f"{path} exists already: refusing to overwrite it") from None
    with os.fdopen(fd, "wb") as stream:
        stream.write(data)
    os.chmod(path, mode)  # whatever the umask


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )


def _name(common_name: str) -> x509.Name:
    return x509.Name(
        [
            x509.NameAttribute(NameOID.ORGANIZATION_NAME, "uav-swarm-sil"),
            x509.NameAttribute(NameOID.COMMON_NAME, common_name),
        ]
    )


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


def init_ca(directory: Path, *, days: float = CA_DAYS) -> Path:
    """Make a new CA in ``directory`` (created if needed) and return its certificate's path."""
    if days <= 0:
        raise CertError(f"days: must be > 0, got {days}")
    directory.mkdir(parents=True, exist_ok=True)
    for existing in (CA_CERT, CA_KEY):
        if (directory / existing).exists():
            raise CertError(f"{directory / existing} exists already: refusing to overwrite it")
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    subject = _name("uav-swarm-sil CA")
    cert = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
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
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_new(directory / CA_KEY, _key_pem(key), 0o600)
    _write_new(directory / CA_CERT, cert.public_bytes(serialization.Encoding.PEM), 0o644)
    return directory / CA_CERT


def _alt_names(hosts: Sequence[str]) -> list[x509.GeneralName]:
    names: list[x509.GeneralName] = []
    for host in dict.fromkeys([*LOOPBACK_NAMES, *hosts]):
        if not host:
            raise CertError("--host: empty name")
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(host)))
        except ValueError:
            names.append(x509.DNSName(host))
    return names


def _load_ca(directory: Path) -> tuple[x509.Certificate, ec.EllipticCurvePrivateKey]:
    try:
        cert = x509.load_pem_x509_certificate((directory / CA_CERT).read_bytes())
        key = serialization.load_pem_private_key((directory / CA_KEY).read_bytes(), None)
    except FileNotFoundError:
        raise CertError(
            f"no CA in {directory}: make one with `swarm certs init {directory}`"
        ) from None
    if not isinstance(key, ec.EllipticCurvePrivateKey):
        raise CertError(f"{directory / CA_KEY}: not an EC key")
    return cert, key


def issue(
    directory: Path,
    role: str,
    *,
    hosts: Sequence[str] = (),
    agents: Sequence[int] | None = None,
    days: float = ROLE_DAYS,
) -> RoleFiles:
    """Issue ``role``'s certificate and key, signed by the CA of ``directory``.

    ``agents``: for an agent role, the agents it speaks for (default: those its name covers,
    swarm/security/roles.py); recorded in the roster.
    """
    check_role(role)
    if days <= 0:
        raise CertError(f"days: must be > 0, got {days}")
    named = agents_named(role)
    speaks_for = tuple(agents) if agents is not None else named
    if named and not speaks_for:
        raise CertError(f"{role}: an agent certificate speaks for at least one agent")
    if not named and speaks_for:
        raise CertError(f"{role}: only agent roles speak for agents")
    ca_cert, ca_key = _load_ca(directory)
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    not_after = min(now + dt.timedelta(days=days), ca_cert.not_valid_after_utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(_name(role))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.SubjectAlternativeName(_alt_names(hosts)), critical=False)
        .add_extension(
            x509.ExtendedKeyUsage(
                [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
            ),
            critical=False,
        )
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False
        )
        .sign(ca_key, hashes.SHA256())
    )
    files = RoleFiles(
        ca=directory / CA_CERT, cert=directory / f"{role}.crt", key=directory / f"{role}.key"
    )
    for path in (files.cert, files.key):
        if path.exists():
            raise CertError(f"{path} exists already: refusing to overwrite it")
    _write_new(files.key, _key_pem(key), 0o600)
    _write_new(files.cert, cert.public_bytes(serialization.Encoding.PEM), 0o644)
    if speaks_for:
        roster = read_roster(directory)
        roster[role] = tuple(sorted(set(speaks_for)))
        _write_roster(directory, roster)
    return files


def read_roster(directory: Path) -> dict[str, tuple[int, ...]]:
    """Which agents each agent certificate of ``directory`` speaks for ({} if none issued)."""
    path = directory / ROSTER
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as exc:
        raise CertError(f"{path}: not a roster ({exc})") from None
    if not isinstance(raw, dict):
        raise CertError(f"{path}: not a roster (a JSON object of role -> agent ids)")
    roster: dict[str, tuple[int, ...]] = {}
    for role, ids in raw.items():
        if not agents_named(str(role)) or not isinstance(ids, list):
            raise CertError(f"{path}: {role!r} is not an agent role with a list of ids")
        if not all(isinstance(i, int) and i >= 1 for i in ids):
            raise CertError(f"{path}: {role!r}: agent ids are integers from 1")
        roster[str(role)] = tuple(ids)
    return roster


def _write_roster(directory: Path, roster: Mapping[str, Sequence[int]]) -> None:
    path = directory / ROSTER
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({role: list(ids) for role, ids in sorted(roster.items())}, indent=1))
    tmp.replace(path)


def issue_run_set(
    directory: Path,
    agent_groups: Sequence[Sequence[int]],
    *,
    world_hosts: Sequence[str] = (),
    days: float = RUN_DAYS,
) -> None:
    """The certificates of one ``swarm run --secure``: a fresh CA, world (also named by
    ``world_hosts``, where it listens if not on loopback), recorder, launcher and one per agent
    process (its agents exactly)."""
    from swarm.security.roles import agent_role

    init_ca(directory, days=days)
    issue(directory, "world", hosts=world_hosts, days=days)
    for role in ("recorder", "launcher"):
        issue(directory, role, days=days)
    for group in agent_groups:
        issue(directory, agent_role(list(group)), agents=group, days=days)
