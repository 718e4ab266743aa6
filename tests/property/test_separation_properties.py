"""The closest pair per frame (swarm/core/metrics.py, ``nearest_per_frame``): numpy's dense
distances give what scipy's k-d tree gives, float for float, and the k-d tree path (large N)
what the dense one does."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from swarm.core import metrics
from swarm.core.frames import FloatArray
from swarm.core.metrics import nearest_per_frame


def _tree_oracle(positions: FloatArray, within_m: float) -> list[tuple[float, int, int, int]]:
    """Per frame with a k-d tree: (smallest distance, first, other, pairs <= within_m)."""
    rows = []
    for frame in positions:
        tree = cKDTree(frame)
        d, idx = tree.query(frame, k=2)
        j = int(np.argmin(d[:, 1]))
        other = int(idx[j, 1]) if int(idx[j, 1]) != j else int(idx[j, 0])
        rows.append((float(d[j, 1]), j, other, len(tree.query_pairs(within_m))))
    return rows


def _frames(seed: int, k: int, n: int, coincide: bool) -> FloatArray:
    rng = np.random.default_rng(seed)
    positions = rng.normal(0.0, 30.0, size=(k, n, 3))
    if coincide:  # two UAVs at one point in every frame (paper-8 as printed starts so)
        positions[:, n - 1] = positions[:, 0]
    return positions


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(1, 6),
    n=st.integers(2, 40),
    coincide=st.booleans(),
)
def test_dense_distances_are_the_k_d_trees(seed: int, k: int, n: int, coincide: bool) -> None:
    positions = _frames(seed, k, n, coincide)
    found = nearest_per_frame(positions, within_m=20.0)
    assert found.within is not None
    for f, (d, j, other, within) in enumerate(_tree_oracle(positions, 20.0)):
        assert found.distance_m[f] == d  # the same float, not a close one
        assert {int(found.first[f]), int(found.other[f])} == {j, other}
        assert int(found.within[f]) == within


@pytest.mark.parametrize("coincide", [False, True])
def test_the_k_d_tree_path_gives_what_the_dense_path_gives(
    monkeypatch: pytest.MonkeyPatch, coincide: bool
) -> None:
    positions = _frames(7, 5, 30, coincide)
    dense = nearest_per_frame(positions, within_m=15.0)
    monkeypatch.setattr(metrics, "DENSE_MAX_UAVS", 1)
    tree = nearest_per_frame(positions, within_m=15.0)
    assert np.array_equal(dense.distance_m, tree.distance_m)
    assert dense.within is not None and tree.within is not None
    close = dense.distance_m <= 15.0  # the tree path counts pairs only where there are some
    assert np.array_equal(dense.within[close], tree.within[close])
    for f in range(len(positions)):
        assert {dense.first[f], dense.other[f]} == {tree.first[f], tree.other[f]}


def test_a_nan_position_makes_no_pair_and_an_empty_run_none() -> None:
    positions = _frames(3, 2, 4, False)
    positions[0, 1] = np.nan
    found = nearest_per_frame(positions)
    assert np.isfinite(found.distance_m).all()
    assert 1 not in (int(found.first[0]), int(found.other[0]))
    assert metrics.closest_pair(np.zeros((0, 3, 3))) is None
