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
"""Pairwise distances a chunk of the dense path holds (16 MB of float64; about three times
that at its peak, one axis's differences at a time)."""


class FrameNearest(NamedTuple):
    """Per frame (row of the positions): the smallest distance between two UAVs (inf when
    fewer than two have finite positions) and the lowest-numbered pair that close (0-based,
    ``first`` < ``other``); given a threshold r, how many pairs have d^2 <= r^2 (scipy's
    ``query_pairs`` rule)."""

    distance_m: FloatArray
    first: IntArray
    other: IntArray
    within: IntArray | None


def nearest_per_frame(positions_m: FloatArray, within_m: float | None = None) -> FrameNearest:
    """:class:`FrameNearest` of positions (K, N, 3), N >= 2. A distance is
    ``sqrt((dx^2 + dy^2) + dz^2)``, summed in that order as scipy's k-d tree sums it, so both
    paths give the same floats; a UAV with a NaN position is in no pair."""
    k_frames, n, _ = positions_m.shape
    distance = np.full(k_frames, np.inf)
    first = np.zeros(k_frames, dtype=np.int64)
    other = np.zeros(k_frames, dtype=np.int64)
    within = None if within_m is None else np.zeros(k_frames, dtype=np.int64)
    if n <= DENSE_MAX_UAVS:
        upper = np.triu(np.ones((n, n), dtype=bool), k=1)
        chunk = max(1, _DENSE_ELEMENTS // (n * n))
        for start in range(0, k_frames, chunk):
            p = positions_m[start : start + chunk]
            sq = _pairwise_squares(p)
            if within is not None and within_m is not None:
                within[start : start + len(p)] = ((sq <= within_m * within_m) & upper).sum(
                    axis=(1, 2)
                )
            d = np.sqrt(sq, out=sq)  # compared as distances, as the k-d tree compares them
            d[np.isnan(d)] = np.inf  # a NaN position: no pair with it
            d[:, np.arange(n), np.arange(n)] = np.inf
            nearest = d.min(axis=2)
            j = nearest.argmin(axis=1)  # the lowest-numbered UAV with a neighbour that close
            rows = np.arange(len(p))
            end = start + len(p)
            distance[start:end] = nearest[rows, j]
            first[start:end] = j
            other[start:end] = d[rows, j].argmin(axis=1)  # its lowest-numbered such neighbour
        return FrameNearest(distance, first, other, within)
    from scipy.spatial import cKDTree  # here: scipy costs every process of a run ~0.4 s

    for k, frame in enumerate(positions_m):
        finite = np.flatnonzero(np.isfinite(frame).all(axis=1))
        if finite.size < 2:
            continue
        points = frame[finite]
        tree = cKDTree(points)
        d_k, idx = tree.query(points, k=2)
        # Column 1 is each point's distance to its nearest other one (two UAVs at one point:
        # the nearest of j may be listed as j itself, in either column).
        j = int(np.argmin(d_k[:, 1]))
        d_min = float(d_k[j, 1])
        nearest_j = int(idx[j, 1]) if int(idx[j, 1]) != j else int(idx[j, 0])
        # Its lowest-numbered neighbour that close: the ball a hair wider than d_min (the tree
        # compares squares), then the distances as the tree computes them.
        ball = [c for c in tree.query_ball_point(points[j], d_min * (1 + 1e-9)) if c != j]
        gaps = points[ball] - points[j]
        squares = gaps * gaps
        at = np.sqrt((squares[:, 0] + squares[:, 1]) + squares[:, 2])
        ties = [c for c, d in zip(ball, at, strict=True) if d == d_min] or [nearest_j]
        distance[k], first[k], other[k] = d_min, int(finite[j]), int(finite[min(ties)])
        if within is not None and within_m is not None and d_min <= within_m:
            within[k] = len(tree.query_pairs(within_m))
    return FrameNearest(distance, first, other, within)


def _pairwise_squares(p: FloatArray) -> FloatArray:
    """(F, N, N) squared distances (dx^2 + dy^2) + dz^2 of positions (F, N, 3), one axis at a
    time (three (F, N, N) arrays at most, not six)."""
    d = p[:, :, None, 0] - p[:, None, :, 0]
    sq: FloatArray = d * d
    for axis in (1, 2):
        d = p[:, :, None, axis] - p[:, None, :, axis]
        d *= d
        sq += d
    return sq


def closest_of(found: FrameNearest) -> ClosestPair | None:
    """The smallest distance of :func:`nearest_per_frame`'s frames, the first frame it occurs
    at and its pair (1-based); None if no frame has two finite positions."""
    if found.distance_m.size == 0:
        return None
    k = int(np.argmin(found.distance_m))  # the first frame of the smallest
    if not np.isfinite(found.distance_m[k]):
        return None
    a, b = sorted((int(found.first[k]) + 1, int(found.other[k]) + 1))
    return ClosestPair(distance_m=float(found.distance_m[k]), frame=k, pair=(a, b))


def closest_pair(positions_m: FloatArray) -> ClosestPair | None:
    """The smallest distance between any two UAVs over the run, the first frame it occurs at
    and the lowest-numbered pair that close; None for one UAV (or no two finite positions)."""
    if positions_m.shape[1] < 2:
        return None
    return closest_of(nearest_per_frame(positions_m))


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
