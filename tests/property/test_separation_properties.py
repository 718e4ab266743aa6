"""The closest pair per frame (swarm/core/metrics.py, ``nearest_per_frame``): numpy's dense
distances and scipy's k-d tree (the path beyond ``DENSE_MAX_UAVS``) both give what a plain
loop over every pair gives - the same floats, the lowest-numbered pair on a tie, scipy's
``d^2 <= r^2`` count, no pair with a NaN position - on random, grid (ties) and coincident
layouts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core import metrics
from swarm.core.frames import FloatArray
from swarm.core.metrics import FrameNearest, nearest_per_frame


def _every_pair(frame: FloatArray, within_m: float) -> tuple[float, int, int, int]:
    """(smallest distance, the lowest-numbered pair that close, pairs with d^2 <= r^2)."""
    best, pair, count = math.inf, (0, 0), 0
    for a in range(len(frame)):
        for b in range(a + 1, len(frame)):
            dx, dy, dz = (float(frame[a, c] - frame[b, c]) for c in range(3))
            square = (dx * dx + dy * dy) + dz * dz
            if math.isnan(square):
                continue
            count += square <= within_m * within_m
            d = math.sqrt(square)
            if d < best:
                best, pair = d, (a, b)
    return best, pair[0], pair[1], count


def _layout(seed: int, k: int, n: int, kind: str) -> FloatArray:
    rng = np.random.default_rng(seed)
    if kind == "grid":  # many pairs exactly as far apart: ties everywhere
        side = math.ceil(math.sqrt(n))
        cells = np.array([(i % side, i // side, 0) for i in range(n)], dtype=np.float64)
        positions = np.stack([cells * 5.0 + rng.integers(0, 3, size=3) for _ in range(k)])
    else:
        positions = rng.normal(0.0, 30.0, size=(k, n, 3))
    if kind == "coincident":  # two UAVs at one point (paper-8 as printed starts so)
        positions[:, n - 1] = positions[:, 0]
    if kind == "nan":
        positions[0, rng.integers(0, n)] = np.nan
    return positions


def _check(found: FrameNearest, positions: FloatArray, within_m: float) -> None:
    assert found.within is not None
    for f, frame in enumerate(positions):
        d, first, other, count = _every_pair(frame, within_m)
        assert found.distance_m[f] == d  # the same float, not a close one
        if math.isfinite(d):
            assert (int(found.first[f]), int(found.other[f])) == (first, other)
        if d <= within_m:  # the tree path counts pairs only in frames that have some
            assert int(found.within[f]) == count


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(1, 4),
    n=st.integers(2, 30),
    kind=st.sampled_from(["random", "grid", "coincident", "nan"]),
    within_m=st.sampled_from([5.0, 7.0710678118654755, 20.0]),  # a grid's side and diagonal
)
def test_both_paths_are_every_pair_compared(
    seed: int, k: int, n: int, kind: str, within_m: float
) -> None:
    positions = _layout(seed, k, n, kind)
    _check(nearest_per_frame(positions, within_m=within_m), positions, within_m)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(metrics, "DENSE_MAX_UAVS", 1)  # the k-d tree path
        _check(nearest_per_frame(positions, within_m=within_m), positions, within_m)


def test_a_frame_without_two_finite_positions_has_no_pair_and_an_empty_run_none() -> None:
    positions = _layout(3, 2, 3, "random")
    positions[0, :2] = np.nan
    for dense_max in (metrics.DENSE_MAX_UAVS, 1):
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(metrics, "DENSE_MAX_UAVS", dense_max)
            found = nearest_per_frame(positions)
            assert found.distance_m[0] == math.inf and math.isfinite(found.distance_m[1])
    positions[1, :2] = np.nan
    assert metrics.closest_pair(positions) is None
    assert metrics.closest_pair(np.zeros((0, 3, 3))) is None
