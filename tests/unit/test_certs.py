"""The certificate tool (swarm/security/certs.py, docs/security.md "Certificates"): a CA, one
certificate per role with CN = the role and the loopback SAN, keys 0600, short-lived, and
nothing overwritten."""

from __future__ import annotations

import datetime as dt
import ipaddress
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from swarm.security import certs


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _cn(cert: x509.Certificate) -> str:
    return str(cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_init_makes_a_ca_with_a_private_key(tmp_path: Path) -> None:
    ca_path = certs.init_ca(tmp_path / "ca")
    ca = _cert(ca_path)
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert ca.issuer == ca.subject
    assert _mode(tmp_path / "ca" / certs.CA_KEY) == 0o600
    key = serialization.load_pem_private_key((tmp_path / "ca" / certs.CA_KEY).read_bytes(), None)
    assert isinstance(key, ec.EllipticCurvePrivateKey)
    assert key.curve.name == "secp256r1"


def test_a_role_certificate_names_the_role_and_loopback_and_is_signed_by_the_ca(
    tmp_path: Path,
) -> None:
    certs.init_ca(tmp_path)
    files = certs.issue(tmp_path, "agent-2", hosts=["uav2.local", "10.0.0.7"])
    cert, ca = _cert(files.cert), _cert(files.ca)
    assert _cn(cert) == "agent-2"
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert set(san.get_values_for_type(x509.DNSName)) == {"localhost", "uav2.local"}
    assert set(san.get_values_for_type(x509.IPAddress)) == {
        ipaddress.ip_address("127.0.0.1"),
        ipaddress.ip_address("10.0.0.7"),
    }
    usage = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} <= set(usage)
    cert.verify_directly_issued_by(ca)  # raises if another key signed it
    assert _mode(files.key) == 0o600
    assert certs.read_roster(tmp_path) == {"agent-2": (2,)}


def test_certificates_are_short_lived(tmp_path: Path) -> None:
    certs.init_ca(tmp_path, days=30)
    role = _cert(certs.issue(tmp_path, "world").cert)
    lifetime = role.not_valid_after_utc - dt.datetime.now(dt.UTC)
    assert dt.timedelta(days=6.9) < lifetime <= dt.timedelta(days=certs.ROLE_DAYS)
    short = _cert(certs.issue(tmp_path, "recorder", days=0.5).cert)
    assert short.not_valid_after_utc - dt.datetime.now(dt.UTC) <= dt.timedelta(hours=12)


def test_a_role_outlives_its_ca_never(tmp_path: Path) -> None:
    certs.init_ca(tmp_path, days=1)
    role, ca = _cert(certs.issue(tmp_path, "world", days=30).cert), _cert(tmp_path / "ca.crt")
    assert role.not_valid_after_utc <= ca.not_valid_after_utc


def test_nothing_is_overwritten(tmp_path: Path) -> None:
    certs.init_ca(tmp_path)
    ca_before = (tmp_path / "ca.crt").read_bytes()
    with pytest.raises(certs.CertError, match="exists already"):
        certs.init_ca(tmp_path)
    assert (tmp_path / "ca.crt").read_bytes() == ca_before
    key_before = certs.issue(tmp_path, "world").key.read_bytes()
    with pytest.raises(certs.CertError, match="exists already"):
        certs.issue(tmp_path, "world")
    assert (tmp_path / "world.key").read_bytes() == key_before


@pytest.mark.parametrize("role", ["agent-0", "agents-3-2", "admin", "agent-x", ""])
def test_an_unknown_role_is_refused(tmp_path: Path, role: str) -> None:
    certs.init_ca(tmp_path)
    with pytest.raises(ValueError, match="unknown role"):
        certs.issue(tmp_path, role)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ca.crt", "ca.key"]


def test_issue_without_a_ca_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(certs.CertError, match="swarm certs init"):
        certs.issue(tmp_path, "world")


def test_the_run_set_has_every_role_and_the_exact_agents_of_each_process(tmp_path: Path) -> None:
    certs.issue_run_set(tmp_path, [[1, 2, 4], [3]])
    names = {_cn(_cert(p)) for p in tmp_path.glob("*.crt")} - {"uav-swarm-sil CA"}
    assert names == {"world", "recorder", "launcher", "agents-1-4", "agent-3"}
    assert certs.read_roster(tmp_path) == {"agents-1-4": (1, 2, 4), "agent-3": (3,)}
    assert all(_mode(p) == 0o600 for p in tmp_path.glob("*.key"))


def test_role_files_name_what_is_missing(tmp_path: Path) -> None:
    certs.init_ca(tmp_path)
    with pytest.raises(certs.CertError, match=r"world\.crt is missing"):
        certs.role_files(tmp_path, "world")
    certs.issue(tmp_path, "world")
    assert certs.role_files(tmp_path, "world").key == tmp_path / "world.key"


def test_a_bad_roster_is_an_error(tmp_path: Path) -> None:
    (tmp_path / certs.ROSTER).write_text('{"world": [1]}')
    with pytest.raises(certs.CertError, match="not an agent role"):
        certs.read_roster(tmp_path)
