"""The one conversion of recorded truth into arrays, and the time-series type it makes.

Every reader of truth (the in-process runner's collector, the run summary, offline analysis, the
plots) turns its ``world/truth`` messages, one per step, into the same arrays with
:func:`truth_series`, and computes the metrics of docs/architecture.md ("Offline analysis") from
them with :func:`truth_metrics`, so that ``swarm sim``, ``swarm run``, ``swarm analyze`` and
``swarm plot`` cannot drift apart. Errors as in :func:`swarm.core.metrics.formation_errors`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.frames import FloatArray
from swarm.core.metrics import Metrics, compute_metrics, formation_errors

__all__ = ["TruthFrame", "TruthSeries", "truth_metrics", "truth_series"]


class TruthFrame(Protocol):
    """What a truth record of one step provides: a :class:`swarm.core.messages.Truth`, or a
    compact copy of its numbers."""

    @property
    def step(self) -> int: ...
    @property
    def t_s(self) -> float: ...
    @property
    def states(self) -> ArrayLike: ...
    @property
    def inputs_mps2(self) -> ArrayLike: ...
    @property
    def reference_pos_m(self) -> ArrayLike: ...


@dataclass(frozen=True)
class TruthSeries:
    """The true trajectory of a run, one row per recorded step (K rows, step order; index i-1
    for UAV i)."""

    steps: NDArray[np.int64]
    """(K,) the step number of each row."""
    t_s: FloatArray
    """(K,) simulated time of each row, s."""
    states: FloatArray
    """(K, N, 6) true [x m, y m, z m, v m/s, chi rad, gamma rad]."""
    reference_m: FloatArray
    """(K, 3) reference position (virtual navigator), m."""
    inputs_mps2: FloatArray
    """(K, N, 3) as recorded: row r the input applied over the period that ended at step r
    (row 0 is the one before the run), velocity frame, m/s^2."""
    errors_m: FloatArray
    """(K, N): column 0 the leader's tracking error |p_1 - p_ref|, then each follower's
    formation error |p_i - p_1 - d_i|, m."""

    @property
    def positions_m(self) -> FloatArray:
        """(K, N, 3) true positions, m."""
        return self.states[:, :, :3]

    @property
    def applied_inputs_mps2(self) -> FloatArray:
        """(K-1, N, 3) the input applied over each period of the run, m/s^2."""
        return self.inputs_mps2[1:]

    @property
    def follower_rms_m(self) -> FloatArray:
        """(K,) RMS over the followers of their formation error at each step, m."""
        if self.errors_m.shape[1] < 2:
            return np.zeros(self.errors_m.shape[0])
        rms: FloatArray = np.sqrt(np.mean(self.errors_m[:, 1:] ** 2, axis=1))
        return rms


def truth_series(
    frames: Sequence[TruthFrame], *, n_agents: int, offsets_m: ArrayLike
) -> TruthSeries:
    """The arrays of ``frames`` (one per step, in step order, each of ``n_agents`` UAVs)."""
    k = len(frames)
    states: FloatArray = np.array([f.states for f in frames], dtype=np.float64).reshape(
        k, n_agents, 6
    )
    reference: FloatArray = np.array([f.reference_pos_m for f in frames], dtype=np.float64).reshape(
        k, 3
    )
    inputs: FloatArray = np.array([f.inputs_mps2 for f in frames], dtype=np.float64).reshape(
        k, n_agents, 3
    )
    offsets = np.asarray(offsets_m, dtype=np.float64)
    errors = (
        formation_errors(states[:, :, :3], reference, offsets) if k else np.zeros((0, n_agents))
    )
    return TruthSeries(
        steps=np.array([f.step for f in frames], dtype=np.int64),
        t_s=np.array([f.t_s for f in frames], dtype=np.float64),
        states=states,
        reference_m=reference,
        inputs_mps2=inputs,
        errors_m=errors,
    )


def truth_metrics(
    series: TruthSeries, *, offsets_m: ArrayLike, ts_s: float, solve_ms: list[float]
) -> Metrics | None:
    """:func:`swarm.core.metrics.compute_metrics` of a trajectory; None without a step."""
    if series.t_s.size == 0:
        return None
    return compute_metrics(
        positions_m=series.positions_m,
        reference_m=series.reference_m,
        inputs_mps2=series.applied_inputs_mps2,
        offsets_m=np.asarray(offsets_m, dtype=np.float64),
        ts_s=ts_s,
        solve_ms=solve_ms,
    )
