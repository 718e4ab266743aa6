"""The report's ``constraints`` section: limit violations of the vehicle config.

From the true states, the applied inputs (what the world's saturation let through) and the
commanded inputs (what the controllers asked for), each counted per sample (step, UAV[, axis]);
the limits are those of swarm/core/config/schema.py (docs/model.md, the vehicle's bounds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Final

import numpy as np

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.metrics import closest_of, nearest_per_frame
from swarm.results.report import Constraints, Limit, Separation

__all__ = ["SEPARATION_THRESHOLD_M", "TOLERANCE", "constraints", "limit_entry", "separation"]

SEPARATION_THRESHOLD_M: Final = 1.0
"""Two UAVs closer than this are a separation violation, m."""
TOLERANCE: Final = 1e-9
"""A value beyond its limit by less than this is not a violation (the world's clips are exact,
but a rate u_k - u_{k-1} of two clipped inputs may exceed da_max by an ulp)."""


def limit_entry(
    values: FloatArray,
    limit: FloatArray | float,
    *,
    axes: bool,
    low: bool = False,
    step_of: Sequence[int] | None = None,
) -> Limit:
    """Samples of ``values`` (S, N[, 3]) beyond ``limit`` (above it; below it if ``low``):
    how many, at how many steps, and the worst (its step ``step_of[row]``, or the row without
    ``step_of``; UAV; axis)."""
    excess = (limit - values) if low else (values - limit)
    with np.errstate(invalid="ignore"):
        beyond = excess > TOLERANCE  # NaN (no command) is never beyond
    count = int(beyond.sum())
    steps = int(beyond.reshape(beyond.shape[0], -1).any(axis=1).sum()) if beyond.size else 0
    worst = worst_step = worst_uav = worst_axis = None
    if count:
        filled = np.where(np.isnan(excess), -np.inf, excess)
        where = np.unravel_index(int(np.argmax(filled)), filled.shape)
        worst = float(values[where])
        row = int(where[0])
        worst_step = row if step_of is None else int(step_of[row])
        worst_uav = int(where[1]) + 1
        if axes:
            worst_axis = "xyz"[int(where[2])]
    return Limit(
        limit=limit.tolist() if isinstance(limit, np.ndarray) else limit,
        count=count,
        steps=steps,
        worst=worst,
        worst_step=worst_step,
        worst_uav=worst_uav,
        worst_axis=worst_axis,
    )


def separation(positions: FloatArray, steps: Sequence[int], threshold_m: float) -> Separation:
    """Pairs closer than ``threshold_m`` over the run, and the closest pair (positions (K, N, 3)
    at the recorded ``steps``)."""
    if positions.shape[1] < 2 or positions.shape[0] == 0:
        return Separation(
            limit=threshold_m, count=0, steps=0, worst=None, worst_step=None, worst_pair=None
        )
    found = nearest_per_frame(positions, within_m=threshold_m)
    assert found.within is not None
    violating_frames = found.distance_m < threshold_m
    closest = closest_of(found)  # None: no two UAVs with finite positions in any frame
    count = int(found.within[violating_frames].sum())
    violating = int(violating_frames.sum())
    return Separation(
        limit=threshold_m,
        count=count,
        steps=violating,
        worst=None if closest is None else closest.distance_m,
        worst_step=None if closest is None else steps[closest.frame],
        worst_pair=None if closest is None else list(closest.pair),
    )


def constraints(
    scenario: cfg.Scenario,
    states: FloatArray,
    inputs: FloatArray,
    commands: FloatArray,
    steps: Sequence[int],
) -> Constraints | None:
    """Limit violations (None without any recorded step):

    - ``input_applied`` / ``input_commanded``: |u| > a_max (m/s^2);
    - ``rate_applied``: |u(k) - u(k-1)| > da_max of the applied inputs; ``rate_commanded``:
      |u_cmd(k) - u(k-1)| > da_max, the window the world's saturation clips to (m/s^2);
    - ``speed_low`` / ``speed_high``: v outside [v_min, v_max] (m/s); ``gamma``: |gamma| >
      gamma_max (rad); ``separation``: pairs of UAVs closer than SEPARATION_THRESHOLD_M (m).

    ``worst`` is the value furthest beyond its limit (the smallest distance for separation),
    ``worst_step`` its recorded step. states (K, N, 6), inputs and commands (K, N, 3) as
    recorded per step (:class:`swarm.core.truth_series.TruthSeries`)."""
    if not states.shape[0]:
        return None
    v = scenario.vehicle
    a_max = np.asarray(v.a_max_mps2, dtype=np.float64)
    da_max = np.asarray(v.da_max_mps2, dtype=np.float64)
    step_of = [int(k) for k in steps]
    after = step_of[1:]  # the applied input of row r + 1 is that of step steps[r + 1]
    rate = np.abs(np.diff(inputs, axis=0))
    return Constraints(
        input_applied=limit_entry(np.abs(inputs[1:]), a_max, axes=True, step_of=after),
        rate_applied=limit_entry(rate, da_max, axes=True, step_of=after),
        input_commanded=limit_entry(np.abs(commands), a_max, axes=True, step_of=step_of),
        rate_commanded=limit_entry(np.abs(commands - inputs), da_max, axes=True, step_of=step_of),
        speed_low=limit_entry(states[:, :, 3], v.v_min_mps, axes=False, low=True, step_of=step_of),
        speed_high=limit_entry(states[:, :, 3], v.v_max_mps, axes=False, step_of=step_of),
        gamma=limit_entry(np.abs(states[:, :, 5]), v.gamma_max_rad, axes=False, step_of=step_of),
        separation=separation(states[:, :, :3], steps, SEPARATION_THRESHOLD_M),
    )
