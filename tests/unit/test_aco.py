"""ACO_R (Socha and Dorigo 2008) as used by Algorithm II: weights, convergence, seeds."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest
from helpers.aco import SMALL, quadratic

from agents.aco import AcoSettings, draw, minimise, rank_weights

THOROUGH = AcoSettings(ants=40, archive=20, iterations=120, q=0.2, xi=0.85, initial=60)


def _rosenbrock(shift: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    def cost(x: np.ndarray) -> np.ndarray:
        a, b = x[:, 0] - shift[0] + 1.0, x[:, 1] - shift[1] + 1.0
        result: np.ndarray = (1.0 - a) ** 2 + 100.0 * (b - a * a) ** 2
        return result

    return cost


@pytest.mark.parametrize("archive, q", [(8, 0.3), (5, 1.0), (20, 0.1)])
def test_rank_weights_gaussian_kernel(archive: int, q: float) -> None:
    """w_l / w_1 = exp(-(l-1)^2 / (2 q^2 K^2)) for l = 1..K."""
    w = rank_weights(archive, q)
    ranks = np.arange(1, archive + 1)
    np.testing.assert_allclose(w / w[0], np.exp(-((ranks - 1) ** 2) / (2 * q * q * archive**2)))


@pytest.mark.parametrize(
    "centre", [(0.0, 0.0), (1.5, -2.0), (-4.0, 3.0), (4.9, 4.9)], ids=lambda c: str(c)
)
def test_minimise_finds_quadratic_minimum(centre: tuple[float, float]) -> None:
    c = np.array(centre)
    cost = quadratic(c, np.array([1.0, 10.0]))
    result = minimise(
        cost,
        lower=np.full(2, -5.0),
        upper=np.full(2, 5.0),
        seeds=np.array([[-5.0, 5.0]]),
        settings=THOROUGH,
        rng=np.random.default_rng(0),
    )
    np.testing.assert_allclose(result.best, c, atol=1e-3)
    assert result.best_cost < 1e-5


@pytest.mark.parametrize("shift", [(0.0, 0.0), (2.0, -1.0), (-1.5, 2.5)], ids=lambda s: str(s))
def test_minimise_finds_shifted_rosenbrock_minimum(shift: tuple[float, float]) -> None:
    s = np.array(shift)
    result = minimise(
        _rosenbrock(s),
        lower=s - 3.0,
        upper=s + 2.0,
        seeds=np.array([s - 3.0]),
        settings=AcoSettings(ants=60, archive=30, iterations=250, q=0.1, xi=0.85, initial=100),
        rng=np.random.default_rng(1),
    )
    np.testing.assert_allclose(result.best, s, atol=5e-2)
    assert result.best_cost < 1e-3


def test_minimise_clamps_to_the_box_when_the_minimum_is_outside() -> None:
    result = minimise(
        quadratic(np.array([10.0, -10.0]), np.ones(2)),
        lower=np.array([-1.0, -2.0]),
        upper=np.array([3.0, 4.0]),
        seeds=np.zeros((1, 2)),
        settings=THOROUGH,
        rng=np.random.default_rng(2),
    )
    np.testing.assert_allclose(result.best, [3.0, -2.0], atol=1e-3)


def test_seed_at_the_optimum_is_returned() -> None:
    c = np.array([0.3, -0.7])
    result = minimise(
        quadratic(c, np.ones(2)),
        lower=np.full(2, -1.0),
        upper=np.full(2, 1.0),
        seeds=np.stack([np.zeros(2), c]),
        settings=SMALL,
        rng=np.random.default_rng(3),
    )
    np.testing.assert_array_equal(result.best, c)
    assert result.best_cost == 0.0


def _run(seed: int) -> tuple[np.ndarray, float, list[np.ndarray]]:
    calls: list[np.ndarray] = []
    rosen = _rosenbrock(np.zeros(2))

    def cost(x: np.ndarray) -> np.ndarray:
        calls.append(x.copy())
        result: np.ndarray = rosen(x)
        return result

    result = minimise(
        cost,
        lower=np.full(2, -2.0),
        upper=np.full(2, 2.0),
        seeds=np.array([[1.5, -1.5]]),
        settings=replace(SMALL, iterations=5),
        rng=np.random.default_rng(seed),
    )
    return result.best, result.best_cost, calls


def test_same_seed_replays_exactly() -> None:
    best_a, cost_a, calls_a = _run(42)
    best_b, cost_b, calls_b = _run(42)
    np.testing.assert_array_equal(best_a, best_b)
    assert cost_a == cost_b
    assert len(calls_a) == len(calls_b)
    for a, b in zip(calls_a, calls_b, strict=True):
        np.testing.assert_array_equal(a, b)


def test_different_seeds_explore_differently() -> None:
    trajectories = [np.concatenate(_run(seed)[2]) for seed in range(5)]
    for i in range(len(trajectories)):
        for j in range(i + 1, len(trajectories)):
            assert not np.array_equal(trajectories[i], trajectories[j])


def test_generator_is_the_only_randomness() -> None:
    """The global numpy state is neither used nor disturbed (docs/architecture.md, "Randomness")."""
    before = np.random.get_state(legacy=False)
    _run(7)
    after = np.random.get_state(legacy=False)
    np.testing.assert_array_equal(after["state"]["key"], before["state"]["key"])
    assert after["state"]["pos"] == before["state"]["pos"]


def test_more_search_is_never_worse() -> None:
    """Same seed, more iterations: the archive only improves (elitist selection)."""
    cost = _rosenbrock(np.array([0.5, 0.5]))
    results = [
        minimise(
            cost,
            lower=np.full(2, -2.0),
            upper=np.full(2, 2.0),
            seeds=np.zeros((1, 2)),
            settings=replace(SMALL, iterations=it),
            rng=np.random.default_rng(11),
        ).best_cost
        for it in (0, 1, 2, 5, 20)
    ]
    assert all(b <= a for a, b in itertools.pairwise(results))
    assert math.isfinite(results[-1])


@pytest.mark.parametrize(
    "settings, seeds, d",
    [
        (SMALL, 2, 2),
        (replace(SMALL, iterations=5), 1, 2),
        (AcoSettings(ants=6, archive=4, iterations=3, q=0.5, xi=0.85, initial=2), 3, 15),
    ],
)
def test_draw_is_numpy_uniform_then_the_iterations_draws_bit_for_bit(
    settings: AcoSettings, seeds: int, d: int
) -> None:
    """:func:`draw` replays ``rng.uniform(lower, upper, size)`` and, per iteration,
    ``rng.random(ants)`` then ``rng.standard_normal((ants, d))`` exactly (the golden
    trajectories depend on it), and leaves the generator where they leave it."""
    lower = np.linspace(-2.0, 0.1, d)
    upper = lower + np.linspace(0.5, 30.0, d)
    for seed in range(20):
        ours, numpy_rng = np.random.default_rng(seed), np.random.default_rng(seed)
        got = draw(settings, lower=lower, upper=upper, seeds=seeds, rng=ours)
        n = max(max(settings.initial, settings.archive) - seeds, 0)
        assert np.array_equal(got.uniform, numpy_rng.uniform(lower, upper, size=(n, d)))
        for t in range(settings.iterations):
            assert np.array_equal(got.selection[t], numpy_rng.random(settings.ants))
            assert np.array_equal(got.normal[t], numpy_rng.standard_normal((settings.ants, d)))
        assert ours.random() == numpy_rng.random()
