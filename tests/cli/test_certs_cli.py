"""``swarm certs`` and the roles' ``--tls`` (docs/security.md): certificates made as asked,
bad input refused with a clear error and nothing lost, the router on loopback unless told."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli import app
from swarm.cli import roles
from swarm.security import certs

runner = CliRunner()


def test_init_then_issue_writes_the_role_and_its_key(tmp_path: Path) -> None:
    ca = runner.invoke(app, ["certs", "init", str(tmp_path / "c")])
    assert ca.exit_code == 0, ca.output
    done = runner.invoke(app, ["certs", "issue", "agent-2", "--dir", str(tmp_path / "c")])
    assert done.exit_code == 0, done.output
    assert str(tmp_path / "c" / "agent-2.crt") in done.output
    assert stat.S_IMODE((tmp_path / "c" / "agent-2.key").stat().st_mode) == 0o600
    assert certs.read_roster(tmp_path / "c") == {"agent-2": (2,)}


def test_a_second_init_is_refused_and_keeps_the_ca(tmp_path: Path) -> None:
    assert runner.invoke(app, ["certs", "init", str(tmp_path)]).exit_code == 0
    before = (tmp_path / "ca.key").read_bytes()
    again = runner.invoke(app, ["certs", "init", str(tmp_path)])
    assert again.exit_code == 2
    assert "exists already" in again.output
    assert (tmp_path / "ca.key").read_bytes() == before


def test_an_unknown_role_is_refused_naming_the_roles(tmp_path: Path) -> None:
    assert runner.invoke(app, ["certs", "init", str(tmp_path)]).exit_code == 0
    bad = runner.invoke(app, ["certs", "issue", "admin", "--dir", str(tmp_path)])
    assert bad.exit_code == 2
    assert "unknown role 'admin'" in bad.output and "agent-N" in bad.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ca.crt", "ca.key"]


def test_a_role_without_its_certificate_says_how_to_make_it(tmp_path: Path) -> None:
    certs.init_ca(tmp_path)
    done = runner.invoke(
        app,
        ["world", "paper-straight", "--tls", str(tmp_path), "--listen", "tls/127.0.0.1:0"],
    )
    assert done.exit_code == 2
    assert "world.crt is missing" in done.output and "swarm certs issue world" in done.output


def test_a_plain_endpoint_with_tls_is_refused(tmp_path: Path) -> None:
    certs.issue_run_set(tmp_path, [[1]])
    done = runner.invoke(
        app, ["record", "paper-straight", "--tls", str(tmp_path), "--connect", "tcp/127.0.0.1:1"]
    )
    assert done.exit_code == 2
    assert "tls/HOST:PORT" in done.output


@pytest.mark.parametrize(
    ("endpoint", "loopback"),
    [
        ("tcp/127.0.0.1:7447", True),
        ("tls/localhost:7447", True),
        ("tcp/[::1]:7447", True),
        ("tcp/0.0.0.0:7447", False),
        ("tls/10.0.0.1:7447", False),
    ],
)
def test_the_router_warns_off_loopback_only(endpoint: str, loopback: bool) -> None:
    assert roles._is_loopback(endpoint) is loopback


def test_the_router_listens_on_loopback_by_default() -> None:
    assert roles.ROUTER_LISTEN.startswith("127.0.0.1:")
