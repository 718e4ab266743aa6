"""Run metrics (the ``metrics`` object of the run summary), from truth and telemetry alone.

Formation error of follower i: |p_i - p_1 - d_i| (offsets relative to UAV 1, as in the paper's
tables); the leader's: |p_1 - p_ref|. These are pure functions of arrays, so
the in-process runner (swarm/run/collector.py gathers the arrays from a bus), the distributed
runtime and offline analysis compute the same numbers the same way.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import msgspec
import numpy as np

from swarm.core.frames import FloatArray, IntArray

SETTLING_THRESHOLD_M = 0.5


def formation_errors(
    positions_m: FloatArray, reference_m: FloatArray, offsets_m: FloatArray
) -> FloatArray:
    """Errors (K+1, N), m: column 0 the leader's tracking error, then each follower's.

    positions_m (K+1, N, 3), reference_m (K+1, 3), offsets_m (N, 3).
    """
    leader = positions_m[:, :1, :]
    err: FloatArray = np.linalg.norm(positions_m - leader - offsets_m[None, :, :], axis=-1)
    err[:, 0] = np.linalg.norm(positions_m[:, 0, :] - reference_m, axis=-1)
    return err


def settling_time(
    errors: FloatArray, ts_s: float, threshold_m: float = SETTLING_THRESHOLD_M
) -> float | None:
    """First time after which every error stays below ``threshold_m``; None if never."""
    above = np.flatnonzero((errors >= threshold_m).any(axis=1))
    if above.size == 0:
        return 0.0
    last = int(above[-1])
    if last == errors.shape[0] - 1:
        return None
    return round((last + 1) * ts_s, 9)  # k * Ts without float noise (4.8, not 4.800000000000001)


class ClosestPair(msgspec.Struct, frozen=True, kw_only=True):
    """Where the smallest distance between two UAVs occurred (:func:`closest_pair`)."""

    distance_m: float
    frame: int
    """Index of the first frame (row of the positions) at which it occurred."""
    pair: tuple[int, int]
    """The two UAVs, 1-based ids, smaller first."""


DENSE_MAX_UAVS = 128
"""Up to this many UAVs, :func:`nearest_per_frame` computes every pairwise distance with numpy
(N^2 a frame); beyond, a k-d tree per frame (scipy, whose import alone costs ~0.4 s: the
launcher of every small run would pay it for one summary; docs/decisions.md, "The closest pair
without scipy at small N")."""
_DENSE_ELEMENTS = 1 << 21
"""Pairwise distances held at once by the dense path (16 MB of float64)."""


class FrameNearest(NamedTuple):
    """Per frame (row of the positions): the smallest distance between two UAVs, the pair
    (0-based; ``first`` is the lowest-numbered UAV whose nearest neighbour is that close,
    ``other`` that neighbour) and, given a threshold, how many pairs are at most that far."""

    distance_m: FloatArray
    first: IntArray
    other: IntArray
    within: IntArray | None


def nearest_per_frame(positions_m: FloatArray, within_m: float | None = None) -> FrameNearest:
    """:class:`FrameNearest` of positions (K, N, 3), N >= 2: distances are
    ``sqrt(dx^2 + dy^2 + dz^2)`` summed in that order, as scipy's k-d tree sums them, so both
    paths give the same floats."""
    k_frames, n, _ = positions_m.shape
    distance = np.empty(k_frames)
    first = np.empty(k_frames, dtype=np.int64)
    other = np.empty(k_frames, dtype=np.int64)
    within = None if within_m is None else np.zeros(k_frames, dtype=np.int64)
    if n <= DENSE_MAX_UAVS:
        upper = np.triu(np.ones((n, n), dtype=bool), k=1)
        chunk = max(1, _DENSE_ELEMENTS // (n * n))
        for start in range(0, k_frames, chunk):
            p = positions_m[start : start + chunk]
            diff = p[:, :, None, :] - p[:, None, :, :]
            sq = diff * diff
            d = np.sqrt((sq[..., 0] + sq[..., 1]) + sq[..., 2])
            d[np.isnan(d)] = np.inf  # a frame with a NaN position: no pair there
            d[:, np.arange(n), np.arange(n)] = np.inf
            nearest = d.min(axis=2)
            j = nearest.argmin(axis=1)
            rows = np.arange(len(p))
            end = start + len(p)
            distance[start:end] = nearest[rows, j]
            first[start:end] = j
            other[start:end] = d[rows, j].argmin(axis=1)
            if within is not None:
                within[start:end] = ((d <= within_m) & upper).sum(axis=(1, 2))
        return FrameNearest(distance, first, other, within)
    from scipy.spatial import cKDTree  # here: scipy costs every process of a run ~0.4 s

    for k, frame in enumerate(positions_m):
        tree = cKDTree(frame)
        d_k, idx = tree.query(frame, k=2)
        j = int(np.argmin(d_k[:, 1]))
        distance[k], first[k] = d_k[j, 1], j
        # Two UAVs at one point: the nearest of j may be listed as j itself.
        other[k] = int(idx[j, 1]) if int(idx[j, 1]) != j else int(idx[j, 0])
        if within is not None and within_m is not None and d_k[j, 1] <= within_m:
            within[k] = len(tree.query_pairs(within_m))
    return FrameNearest(distance, first, other, within)


def closest_pair(positions_m: FloatArray) -> ClosestPair | None:
    """The smallest distance between any two UAVs over the run, the first frame it occurs at
    and the pair; None for one UAV. positions_m (K+1, N, 3)."""
    if positions_m.shape[1] < 2 or positions_m.shape[0] == 0:
        return None
    found = nearest_per_frame(positions_m)
    k = int(np.argmin(found.distance_m))  # the first frame of the smallest
    a, b = sorted((int(found.first[k]) + 1, int(found.other[k]) + 1))
    return ClosestPair(distance_m=float(found.distance_m[k]), frame=k, pair=(a, b))


def min_separation(positions_m: FloatArray) -> float:
    """Smallest distance between any two UAVs over the run, m (inf for one UAV)."""
    found = closest_pair(positions_m)
    return float("inf") if found is None else found.distance_m


LAST_WINDOW_S = 5.0
"""Window of ``formation_rms_last5_m``: the last 5 s of the run (the steady state of the paper's
15-s experiments, docs/faults.md)."""


def window_rms(errors_m: FloatArray, times_s: FloatArray, window_s: float) -> float:
    """RMS of the followers' errors (columns 1:, m) over the samples with
    ``t >= t_end - window_s``; the whole run if it is shorter. 0.0 without followers."""
    followers = errors_m[:, 1:]
    if followers.size == 0:
        return 0.0
    keep = times_s >= times_s[-1] - window_s - 1e-9
    return float(np.sqrt(np.mean(followers[keep] ** 2)))


class SolveStats(msgspec.Struct, frozen=True, kw_only=True):
    """Percentiles of the agents' solve times (estimation + control wall time), ms; 0.0 when
    no telemetry was recorded."""

    p50: float
    p99: float
    max: float


class Metrics(msgspec.Struct, frozen=True, kw_only=True):
    """The run metrics (the summary's and the analysis report's ``metrics``), from truth and
    telemetry. Errors as in :func:`formation_errors`; every field is present, the ones a run
    may lack are None (docs/decisions.md, "Typed results")."""

    formation_rms_m: float
    """RMS of the followers' formation errors over the run, m (0.0 without followers)."""
    formation_rms_last5_m: float
    """The same over the last :data:`LAST_WINDOW_S`, m (:func:`window_rms`)."""
    formation_final_m: float
    """Largest follower error at the last step, m."""
    leader_tracking_rms_m: float
    """RMS of |p_1 - p_ref|, m."""
    settling_time_s: float | None
    """:func:`settling_time`; None if the errors never settle."""
    iae_m_s: float
    """Integral of the summed absolute errors (trapezoid), m s."""
    control_tv: float
    """Total variation of the applied inputs, m/s^2."""
    control_effort: float
    """Sum of squared applied inputs times Ts, m^2/s^3."""
    min_separation_m: float | None
    """:func:`min_separation`; None for one UAV (no pair: the distance is not finite)."""
    solve_ms: SolveStats
    min_separation_pair: tuple[int, int] | None = None
    """The two UAVs (1-based ids) at ``min_separation_m`` (:func:`closest_pair`); None for one
    UAV."""
    min_separation_t_s: float | None = None
    """The first time they were that close, s; None for one UAV."""


def separation_text(metrics: Metrics) -> str:
    """The summary's and ``swarm analyze``'s wording of the minimum separation:
    ``0.00 m (UAVs 6 and 8, t = 0.0 s)``; ``-`` for one UAV."""
    if metrics.min_separation_m is None:
        return "-"
    text = f"{metrics.min_separation_m:.2f} m"
    pair, t_s = metrics.min_separation_pair, metrics.min_separation_t_s
    if pair is not None and t_s is not None:
        text += f" (UAVs {pair[0]} and {pair[1]}, t = {t_s:.1f} s)"
    return text


def percentiles_ms(samples: list[float]) -> SolveStats:
    if not samples:
        return SolveStats(p50=0.0, p99=0.0, max=0.0)
    a = np.asarray(samples)
    return SolveStats(
        p50=float(np.percentile(a, 50)),
        p99=float(np.percentile(a, 99)),
        max=float(a.max()),
    )


def finite_or_none(value: float) -> float | None:
    """``value``, or None if it is infinite or NaN (strict JSON has neither)."""
    return value if math.isfinite(value) else None


def compute_metrics(
    *,
    positions_m: FloatArray,
    reference_m: FloatArray,
    inputs_mps2: FloatArray,
    offsets_m: FloatArray,
    ts_s: float,
    solve_ms: list[float],
) -> Metrics:
    """The summary metrics. inputs_mps2 (K, N, 3) are the inputs applied over each period."""
    err = formation_errors(positions_m, reference_m, offsets_m)
    followers = err[:, 1:]
    du = np.diff(inputs_mps2, axis=0)
    times_s: FloatArray = np.arange(err.shape[0], dtype=np.float64) * ts_s
    closest = closest_pair(positions_m)
    return Metrics(
        formation_rms_m=float(np.sqrt(np.mean(followers**2))) if followers.size else 0.0,
        formation_rms_last5_m=window_rms(err, times_s, LAST_WINDOW_S),
        formation_final_m=float(followers[-1].max()) if followers.size else 0.0,
        leader_tracking_rms_m=float(np.sqrt(np.mean(err[:, 0] ** 2))),
        settling_time_s=settling_time(err, ts_s),
        iae_m_s=float(np.trapezoid(err.sum(axis=1), dx=ts_s)),
        control_tv=float(np.abs(du).sum()),
        control_effort=float((inputs_mps2**2).sum() * ts_s),
        min_separation_m=None if closest is None else finite_or_none(closest.distance_m),
        solve_ms=percentiles_ms(solve_ms),
        min_separation_pair=None if closest is None else closest.pair,
        min_separation_t_s=None if closest is None else round(closest.frame * ts_s, 9),
    )
