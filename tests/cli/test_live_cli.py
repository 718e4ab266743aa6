"""``--live`` on the command line (swarm/cli/live_view.py): bad input gets a clear error and
loses nothing."""

from __future__ import annotations

import socket
from pathlib import Path

from typer.testing import CliRunner

from cli import app
from swarm.cli import live_view
from swarm.recording import live


def test_a_port_in_use_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    out = tmp_path / "sim.mcap"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = CliRunner().invoke(
            app, ["sim", "--steps", "3", "--live", "--live-port", str(port), "--out", str(out)]
        )
    assert result.exit_code == 2, result.output
    assert f"cannot start the live view on 127.0.0.1:{port}" in result.output
    assert not out.exists()


def test_a_negative_port_is_refused(tmp_path: Path) -> None:
    result = CliRunner().invoke(
        app, ["sim", "--steps", "3", "--live", "--live-port", "-1", "--out", str(tmp_path / "x")]
    )
    assert result.exit_code == 2
    assert "--live-port" in result.output


def test_the_default_host_is_this_machine_only() -> None:
    assert live_view.LIVE_HOST == live.LIVE_HOST == "127.0.0.1"
