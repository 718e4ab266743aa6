"""Golden trajectories: what `swarm sim` and `swarm run` recorded before the layered layout
(docs/architecture.md) must be what they record now, bit for bit.

The hashes (tests/helpers/golden.py) were printed by the code of commit 0b0a473 (before the
move) for exactly these commands; a change of behaviour that is meant must update them and say
why in docs/decisions.md.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import truth_hash
from helpers.golden import GOLDEN, RUNS, ids


@pytest.mark.parametrize("args", list(GOLDEN), ids=ids)
def test_sim_records_the_golden_trajectory(
    golden_sim: Callable[[tuple[str, ...]], tuple[int, str, Path]], args: tuple[str, ...]
) -> None:
    """`swarm sim` in process, flown once per session by the ``golden_sim`` fixture
    (tests/conftest.py)."""
    exit_code, output, out = golden_sim(args)
    assert exit_code == 0, output
    assert truth_hash(out) == GOLDEN[args]


@pytest.mark.parametrize("args", list(RUNS), ids=ids)
def test_run_records_the_golden_trajectory(
    golden_run: Callable[[tuple[str, ...]], tuple[subprocess.CompletedProcess[str], Path]],
    args: tuple[str, ...],
) -> None:
    """`swarm run` as a process (packed one and two agents per process, helpers/golden.py's
    RUNS), flown once per session by the ``golden_run`` fixture (tests/conftest.py)."""
    done, out = golden_run(args)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    assert truth_hash(out) == GOLDEN[args]
