"""Continuous ant colony optimisation, ACO_R (Socha and Dorigo, EJOR 185, 2008), vectorised.

An archive of K solutions sorted by cost; rank weights w_l ~ exp(-(l-1)^2 / (2 q^2 K^2)); each
ant picks an archive member by weight and samples every coordinate from a Gaussian centred on it
with sigma = xi * (mean distance from that member to the others, per coordinate); the best K of
archive and ants survive. All ants of an iteration are evaluated in one call of the batched cost
function. Randomness comes only from the passed-in generator, so a seeded run replays exactly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from swarm.frames import FloatArray

BatchCost = Callable[[FloatArray], FloatArray]
"""Cost of a batch of candidates: (m, d) -> (m,)."""


@dataclass(frozen=True)
class AcoSettings:
    """ACO_R parameters (the DMPC's come from swarm.config.DmpcConfig, their one source)."""

    ants: int
    archive: int
    iterations: int
    q: float
    xi: float
    initial: int
    """Size of the first batch (seeds plus uniform draws), of which the best ``archive`` stay."""


@dataclass(frozen=True)
class AcoResult:
    best: FloatArray  # (d,)
    best_cost: float
    evaluations: int


def rank_weights(archive: int, q: float) -> FloatArray:
    """Selection probabilities of the archive ranks 1..K (normalised Gaussian kernel weights)."""
    ranks = np.arange(archive, dtype=np.float64)
    w = np.exp(-(ranks**2) / (2.0 * q * q * archive * archive))
    result: FloatArray = w / w.sum()
    return result


def minimise(
    cost: BatchCost,
    *,
    lower: FloatArray,
    upper: FloatArray,
    seeds: FloatArray,
    settings: AcoSettings,
    rng: np.random.Generator,
) -> AcoResult:
    """Minimise ``cost`` over the box [lower, upper] (d,) with ACO_R.

    ``seeds`` (s, d) are candidates put into the first batch as they are (warm start: the
    previous step's best and the fixed backstepping gains), so the result is never worse than the
    best seed; the rest of the batch is drawn uniformly in the box, and its best K form the
    archive. Since one batched evaluation costs about the same for 8 or 32 candidates (the
    rollout is dominated by per-operation overhead), a wide first batch and few iterations
    buy more search per millisecond than many narrow iterations.
    """
    K = settings.archive
    d = lower.shape[0]
    seeds = np.clip(np.atleast_2d(seeds), lower, upper)
    n_random = max(max(settings.initial, K) - seeds.shape[0], 0)
    initial = np.concatenate([seeds, rng.uniform(lower, upper, size=(n_random, d))], axis=0)
    costs = cost(initial)
    order = np.argsort(costs, kind="stable")[:K]
    archive, archive_cost = initial[order], costs[order]
    evaluations = initial.shape[0]
    # Roulette selection by rank weight: inverse CDF of uniform draws (rng.choice with p= does
    # the same with more per-call overhead).
    cumulative = np.cumsum(rank_weights(archive.shape[0], settings.q))
    for _ in range(settings.iterations):
        k = archive.shape[0]
        spread = np.abs(archive[:, None, :] - archive[None, :, :]).sum(axis=1) / max(k - 1, 1)
        chosen = np.minimum(np.searchsorted(cumulative, rng.random(settings.ants)), k - 1)
        ants = archive[chosen] + settings.xi * spread[chosen] * rng.standard_normal(
            (settings.ants, d)
        )
        ants = np.clip(ants, lower, upper)
        ant_cost = cost(ants)
        evaluations += settings.ants
        pool = np.concatenate([archive, ants], axis=0)
        pool_cost = np.concatenate([archive_cost, ant_cost])
        order = np.argsort(pool_cost, kind="stable")[:K]
        archive, archive_cost = pool[order], pool_cost[order]
    return AcoResult(
        best=archive[0].copy(), best_cost=float(archive_cost[0]), evaluations=evaluations
    )
