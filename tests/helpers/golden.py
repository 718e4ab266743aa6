"""The golden flights (tests/integration/test_golden.py) and the real `swarm run` of each, flown
once per test session and read by every test that asserts something of such a run.

A `swarm run` starts ten Python processes at N = 8 (tests/README.md, "Suite time"): the
recording of one is read by the golden test (its truth hash) and by
tests/integration/test_foxglove_recordings.py (what Foxglove reads), instead of each flying
its own.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PAPER_8_V1 = str(Path(__file__).parents[1] / "golden" / "paper-8-v1.toml")
"""The frozen paper-8 of the golden hashes (tests/conftest.py's PAPER_8_V1)."""
STEPS = 60
"""Every golden flight is `swarm sim|run ARGS --steps 60`."""
FAULTS = ("--dropout", "0.3", "--latency", "0.2")
GOLDEN: dict[tuple[str, ...], tuple[int, str]] = {
    # command line after `swarm sim|run` (with --steps 60): (truth messages, sha256)
    (PAPER_8_V1, "--controller", "dmpc", "--seed", "0"): (
        61,
        "8953ea0786eee53766cd527fac759290ca96411b3365b50be0692d8454eb5e2a",
    ),
    (PAPER_8_V1, "--controller", "dmpc", "--seed", "0", *FAULTS): (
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
FAULTED_PAPER_8 = (PAPER_8_V1, "--controller", "dmpc", "--seed", "0", *FAULTS)
"""The golden flight with link faults (every agent's Faults channel is in its recording)."""
RUNS: dict[tuple[str, ...], tuple[str, ...]] = {
    # golden flight: the packing of its `swarm run`. One process per agent, and two agents per
    # process: how agents are packed changes nothing of the flight.
    (PAPER_8_V1, "--controller", "dmpc", "--seed", "0"): ("--agents-per-process", "1"),
    FAULTED_PAPER_8: ("--agents-per-process", "2"),
}
"""The golden flights flown by `swarm run` too, with their packing."""


def ids(args: tuple[str, ...]) -> str:
    """A test id: the command line, the frozen scenario by its file name."""
    return " ".join(Path(a).name if a == PAPER_8_V1 else a for a in args)


def fly_run(args: tuple[str, ...], out: Path) -> subprocess.CompletedProcess[str]:
    """`swarm run ARGS PACKING --steps 60 --out OUT` as a user starts it (a process)."""
    argv = [sys.executable, "-m", "cli", "run", *args, *RUNS[args], "--steps", str(STEPS)]
    return subprocess.run(
        [*argv, "--out", str(out)], capture_output=True, text=True, timeout=600, check=False
    )
