"""Properties of ACO_R as used by Algorithm II (docs/model.md section 7): the rank weights
sum to one and decrease; a search is never worse than its best seed and stays in its box.

Moved from tests/unit/test_aco.py (tests/README.md: property tests)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers.aco import SMALL, quadratic
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from strategies import seeds

from agents.aco import minimise, rank_weights


@settings(max_examples=200, deadline=None)
@given(archive=st.integers(1, 60), q=st.floats(0.01, 3.0))
def test_rank_weights_sum_to_one_and_decrease(archive: int, q: float) -> None:
    w = rank_weights(archive, q)
    assert w.shape == (archive,)
    assert w.sum() == pytest.approx(1.0, rel=1e-12)
    assert w[0] > 0.0  # a tiny q may underflow the tail to 0, never the head
    assert np.all(np.diff(w) <= 0.0)
    positive = w[w > 0.0]
    assert np.all(np.diff(positive) < 0.0)


box_lo = st.floats(-10.0, 0.0)
box_width = st.floats(0.1, 10.0)


@settings(max_examples=100, deadline=None)
@given(
    lo=st.tuples(box_lo, box_lo, box_lo),
    width=st.tuples(box_width, box_width, box_width),
    seeds=arrays(np.float64, (3, 3), elements=st.floats(-20.0, 20.0)),
    centre=arrays(np.float64, 3, elements=st.floats(-20.0, 20.0)),
    rng_seed=seeds,
)
def test_never_worse_than_best_seed_and_within_bounds(
    lo: tuple[float, float, float],
    width: tuple[float, float, float],
    seeds: np.ndarray,
    centre: np.ndarray,
    rng_seed: int,
) -> None:
    lower = np.array(lo)
    upper = lower + np.array(width)
    calls: list[np.ndarray] = []
    base = quadratic(centre, np.array([1.0, 3.0, 0.5]))

    def cost(x: np.ndarray) -> np.ndarray:
        calls.append(x.copy())
        result: np.ndarray = base(x) + np.sin(3.0 * x).sum(axis=1)  # multimodal
        return result

    settings_ = replace(SMALL, ants=6, archive=4, iterations=3, initial=5)
    result = minimise(
        cost,
        lower=lower,
        upper=upper,
        seeds=seeds,
        settings=settings_,
        rng=np.random.default_rng(rng_seed),
    )
    clipped = np.clip(seeds, lower, upper)
    seed_cost = cost(clipped)
    assert result.best_cost <= seed_cost.min()
    assert np.all(result.best >= lower) and np.all(result.best <= upper)
    assert result.best_cost == pytest.approx(float(cost(result.best[None])[0]), rel=1e-12)
    evaluated = np.concatenate(calls[:-2])  # the two checks above also went through cost()
    assert np.all(evaluated >= lower) and np.all(evaluated <= upper)
    assert result.evaluations == evaluated.shape[0]
    assert result.evaluations == max(settings_.initial, settings_.archive, 3) + 6 * 3
    # The best is the lowest of everything evaluated.
    assert result.best_cost == pytest.approx(float(cost(evaluated).min()), rel=1e-12)
