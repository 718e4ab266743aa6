"""The report's ``gain_smoothness``: how much each agent's optimised gains move step to step.

The DMPC's gain search (docs/model.md sections 7.2-7.3) re-chooses (k1, k2) every period; issue
14 found them jumping (docs/benchmarks.md, "The DMPC over gains or inputs"). From the gains the
telemetry recorded (the first horizon step's pair), per agent: the total variation
sum_t |k(t+1) - k(t)| of each gain, its mean step, and its interquartile range.
"""

from __future__ import annotations

import numpy as np

from swarm.results.accumulate import Accumulator
from swarm.results.report import GainRow

__all__ = ["gain_rows"]


def gain_rows(acc: Accumulator) -> list[GainRow]:
    """One row per agent whose telemetry carried gains, by UAV."""
    rows = []
    for uav in sorted(acc.agents):
        pairs = np.frombuffer(acc.agents[uav].gains, dtype=np.float64).reshape(-1, 2)
        n = pairs.shape[0]
        if n == 0:
            continue
        tv = np.abs(np.diff(pairs, axis=0)).sum(axis=0)
        steps = max(n - 1, 1)
        q25, q75 = np.percentile(pairs, [25, 75], axis=0)
        rows.append(
            GainRow(
                uav=uav,
                n=n,
                k1_tv=float(tv[0]),
                k2_tv=float(tv[1]),
                k1_mean_step=float(tv[0]) / steps,
                k2_mean_step=float(tv[1]) / steps,
                k1_q25=float(q25[0]),
                k1_q75=float(q75[0]),
                k2_q25=float(q25[1]),
                k2_q75=float(q75[1]),
            )
        )
    return rows
