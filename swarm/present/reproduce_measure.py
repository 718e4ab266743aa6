"""What one run of ``swarm reproduce paper`` measured, from its recording alone.

The paper's claims are about the followers reaching their formation slots, so the headline
errors here are the followers' (UAVs 2..N, not the leader's tracking of the navigator):
their formation error |p_i - p_1 - d_i| (swarm/core/metrics.py, ``formation_errors``) as RMS over
the run and over the last 5 s, its IAE (the integral of the followers' summed errors, the
second metric) and the time after which every follower stays below 0.5 m. The recording is read
once (:func:`swarm.present.run_series.load_series`); the series kept are the ones the report's
figures draw (docs/reproduce/report.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core.frames import FloatArray
from swarm.core.metrics import LAST_WINDOW_S, SETTLING_THRESHOLD_M, settling_time, window_rms
from swarm.present.reproduce_plan import PlannedRun
from swarm.present.run_series import load_series


def convergence_time_s(signal: FloatArray, ts_s: float, fraction: float = 0.1) -> float | None:
    """When ``signal`` (steps,) enters and stays within ``fraction`` of its largest deviation
    from its final value (the mean of its last 10 samples); None if it is still outside at the
    end. A steady offset (the velocity error under wind) does not count as not converged."""
    if signal.size == 0:
        return None
    final = float(signal[-10:].mean())
    deviation = np.abs(signal - final)
    band = fraction * float(deviation.max())
    outside = np.flatnonzero(deviation > band)
    if outside.size == 0:
        return 0.0
    if outside[-1] >= signal.size - 1:
        return None
    return float((outside[-1] + 1) * ts_s)


@dataclass(frozen=True)
class RunMeasures:
    """The numbers and series of one run (picklable, small)."""

    follower_rms_m: float
    """RMS of the followers' formation errors over the run, m."""
    follower_last5_m: float
    """The same over the last 5 s, m."""
    follower_iae_m_s: float
    """Integral over the run of the followers' summed formation errors, m s."""
    follower_settling_s: float | None
    """Every follower below 0.5 m from then on; None if never."""
    state_convergence_s: float | None
    """The worst velocity/heading/pitch error enters its final 10 % band (:func:
    `convergence_time_s`)."""
    control_tv: float
    """Total variation of the applied inputs over UAVs, axes and steps, m/s^2."""
    mean_cost: float
    """Mean over UAVs and steps of the predicted eq. 12 cost (telemetry)."""
    solve_max_ms: float
    """Largest estimation + solve wall time of any UAV-step, ms (machine dependent)."""
    t_s: FloatArray
    """(K,) truth times, s."""
    follower_error_m: FloatArray
    """(K,) RMS over the followers of their formation error at each step, m."""
    input_norm_mps2: FloatArray
    """(K-1,) mean over UAVs of |u| applied over each period, m/s^2."""
    cost: FloatArray
    """(M,) mean over UAVs of the predicted cost at each step."""


def measure(path: Path) -> RunMeasures:
    """Read the recording at ``path`` and measure it (raises ValueError if it is damaged)."""
    series = load_series(path)
    if series.warnings:  # a run just made here: its recording must be whole
        raise ValueError(f"{path}: " + "; ".join(series.warnings))
    errors = series.formation_error_m
    followers = errors[:, 1:]
    ts = series.ts_s
    inputs = series.inputs_mps2
    # As the run summary's control_tv (swarm/core/metrics.py): over the applied inputs.
    tv = float(np.abs(np.diff(inputs, axis=0)).sum())
    state_error = np.nanmax(np.abs(series.error[:, :, 3:]), axis=(1, 2))
    return RunMeasures(
        follower_rms_m=float(np.sqrt(np.mean(followers**2))) if followers.size else 0.0,
        follower_last5_m=window_rms(errors, series.t_s, LAST_WINDOW_S),
        follower_iae_m_s=float(np.trapezoid(followers.sum(axis=1), dx=ts)),
        follower_settling_s=settling_time(followers, ts, SETTLING_THRESHOLD_M),
        state_convergence_s=convergence_time_s(state_error, ts),
        control_tv=tv,
        mean_cost=float(np.nanmean(series.cost)) if series.cost.size else math.nan,
        solve_max_ms=float(np.nanmax(series.solve_ms)) if series.has_telemetry else 0.0,
        t_s=series.t_s,
        follower_error_m=series.truth.follower_rms_m,
        input_norm_mps2=np.linalg.norm(inputs, axis=-1).mean(axis=1),
        cost=np.nanmean(series.cost, axis=1),
    )


@dataclass(frozen=True)
class RunOutcome:
    """One run of the reproduction: what was planned, where it was recorded, what it measured."""

    run: PlannedRun
    mcap: Path
    measures: RunMeasures

    @property
    def experiment(self) -> str:
        return self.run.experiment

    @property
    def label(self) -> str:
        return self.run.label

    @property
    def seed(self) -> int:
        return self.run.seed
