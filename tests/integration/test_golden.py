"""Golden trajectories: what `swarm sim` and `swarm run` recorded before the layered layout
(docs/architecture.md) must be what they record now, bit for bit.

The hashes were printed by the code of commit 0b0a473 (before the move) for exactly these
commands; a change of behaviour that is meant must update them and say why in
docs/decisions.md.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from conftest import PAPER_8_V1, truth_hash
from typer.testing import CliRunner

from cli import app

FAULTS = ("--dropout", "0.3", "--latency", "0.2")
GOLDEN_PAPER_8 = PAPER_8_V1
"""paper-8 as recorded for these hashes (3 m/s, a_max = da_max = 5 m/s^2), frozen: the shipped
paper-8 now flies at 6 m/s with other limits (docs/decisions.md, "paper-8 at 6 m/s")."""
GOLDEN: dict[tuple[str, ...], tuple[int, str]] = {
    # command line after `swarm sim|run` (with --steps 60): (truth messages, sha256)
    (GOLDEN_PAPER_8, "--controller", "dmpc", "--seed", "0"): (
        61,
        "8953ea0786eee53766cd527fac759290ca96411b3365b50be0692d8454eb5e2a",
    ),
    (GOLDEN_PAPER_8, "--controller", "dmpc", "--seed", "0", *FAULTS): (
        61,
        "ab40baef6e7e8730a82b2de97f71fe207edfa84bb1b2d1f2fe5c91576edf1b53",
    ),
    ("paper-straight", "--controller", "qp", "--seed", "3"): (
        61,
        "689be4599469f3a158e46334c945ecb2994d77a49dab953750bf153bc43f1224",
    ),
    ("paper-turn", "--controller", "backstepping", "--seed", "1"): (
        61,
        "0076c61692e6cf345e0a617d5ac3623c85112de4fcfcc8c3cadf2f826cca4e6b",
    ),
}


def _ids(args: tuple[str, ...]) -> str:
    return " ".join(Path(a).name if a == GOLDEN_PAPER_8 else a for a in args)


@pytest.mark.parametrize("args", list(GOLDEN), ids=_ids)
def test_sim_records_the_golden_trajectory(tmp_path: Path, args: tuple[str, ...]) -> None:
    out = tmp_path / "sim.mcap"
    result = CliRunner().invoke(app, ["sim", *args, "--steps", "60", "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert truth_hash(out) == GOLDEN[args]


@pytest.mark.parametrize(
    ("args", "packing"),
    # one process per agent, and two agents per process: how agents are packed into processes
    # changes nothing of the flight
    list(
        zip(
            list(GOLDEN)[:2],
            [("--agents-per-process", "1"), ("--agents-per-process", "2")],
            strict=True,
        )
    ),
    ids=_ids,
)
def test_run_records_the_golden_trajectory(
    tmp_path: Path, args: tuple[str, ...], packing: tuple[str, ...]
) -> None:
    out = tmp_path / "run.mcap"
    argv = [sys.executable, "-m", "cli", "run", *args, *packing, "--steps", "60", "--out", str(out)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert truth_hash(out) == GOLDEN[args]
