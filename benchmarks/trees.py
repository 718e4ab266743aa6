"""Running one measurement in another tree (a reference checkout) and in this one, alternately:
the side-by-side runs of :mod:`benchmarks.startup_costs`, :mod:`benchmarks.bench_sim_large`,
:mod:`benchmarks.bench_flood` and :mod:`benchmarks.bench_api_overhead` (docs/benchmarks.md,
"Side by side")."""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

THIS_TREE = Path(__file__).resolve().parent.parent


def json_in(tree: Path, argv: Sequence[str], timeout_s: float = 900.0) -> dict[str, Any]:
    """``python ARGV`` in a fresh interpreter importing ``tree`` first; its last stdout line,
    a JSON object."""
    done = subprocess.run(
        [sys.executable, *argv],
        env={**os.environ, "PYTHONPATH": str(tree)},
        cwd=tree,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        check=False,
    )
    lines = done.stdout.strip().splitlines()
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"{' '.join(argv)} in {tree} failed: {done.stderr.strip()[-400:]}")
    result: dict[str, Any] = json.loads(lines[-1])
    return result


def trees(reference: Path | None) -> list[tuple[str, Path]]:
    """(name, tree) in the order of each rep: the reference first, if any."""
    this = [("this", THIS_TREE)]
    return this if reference is None else [("reference", reference.resolve()), *this]


def median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else float("nan")
