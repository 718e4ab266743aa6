"""Closed-loop sims of one test run side by side, one per core: a claim over several full
flights (fault-free against faulted, two controllers) costs the longest of them, not the sum.

Workers are spawned (no inherited threads or sessions, as swarm/run/sweep.py does) and
import only what ``run_sim`` needs.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from swarm.core import config as cfg
from swarm.run.sim import run_sim


def last5_rms_m(scenario_json: bytes, out: str) -> float:
    """The last-5-s formation RMS (m) of ``run_sim`` of the scenario (as JSON bytes)."""
    scenario = cfg.from_json(scenario_json, source=out)
    metrics = run_sim(scenario, out=Path(out)).summary.metrics
    if metrics is None:
        raise RuntimeError(f"{out}: no truth recorded")
    return metrics.formation_rms_last5_m


def last5_rms_of(runs: dict[str, cfg.Scenario], directory: Path) -> dict[str, float]:
    """:func:`last5_rms_m` of each named scenario, as many at once as there are cores."""
    workers = max(1, min(len(runs), len(os.sched_getaffinity(0))))
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {
            name: pool.submit(last5_rms_m, cfg.to_json(s), str(directory / f"{name}.mcap"))
            for name, s in runs.items()
        }
        return {name: future.result() for name, future in futures.items()}
