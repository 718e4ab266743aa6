"""`swarm run --external-agent I` refuses what it cannot do before any process starts (exit 2,
docs/protocol.md "What the launcher does for an external agent"): an id outside 1..N, and a
process fault on the agent it will not start."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from cli import app

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--external-agent", "0"], "--external-agent: 0 is not an agent of this run (1..4)"),
        (["--external-agent", "5"], "--external-agent: 5 is not an agent of this run (1..4)"),
        (["--external-agent", "2", "--kill", "2@0.5"], "agent 2 has a process fault"),
        (["--external-agent", "2", "--startup-timeout", "0"], "--startup-timeout: must be > 0"),
    ],
)
def test_refused_before_any_process_starts(tmp_path: Path, args: list[str], message: str) -> None:
    out = tmp_path / "run.mcap"
    result = runner.invoke(app, ["run", "paper-straight", *args, "--out", str(out)])
    assert result.exit_code == 2, result.output
    assert message in " ".join(result.stderr.split())
    assert not out.exists()
