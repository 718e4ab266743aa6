"""Continuous ant colony optimisation, ACO_R (Socha and Dorigo, EJOR 185, 2008), vectorised.

An archive of K solutions sorted by cost; rank weights w_l ~ exp(-(l-1)^2 / (2 q^2 K^2)); each
ant picks an archive member by weight and samples every coordinate from a Gaussian centred on it
with sigma = xi * (mean distance from that member to the others, per coordinate); the best K of
archive and ants survive. All ants of an iteration are evaluated in one call of the batched cost
function.

Randomness comes only from the passed-in generator, and all of it is drawn before the search
(:func:`draw`, in a fixed order), so a seeded run replays exactly and the two drivers of the
same steps - :func:`minimise` for any batched cost, and the compiled gain search of Algorithm II
(agents/gain_search.py) - agree bit for bit. The steps themselves (:func:`sample_ants`,
:func:`keep_best`) are compiled functions shared by both.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numba
import numpy as np

from swarm.core.frames import FloatArray

BatchCost = Callable[[FloatArray], FloatArray]
"""Cost of a batch of candidates: (m, d) -> (m,)."""


@dataclass(frozen=True)
class AcoSettings:
    """ACO_R parameters (the DMPC's come from swarm.core.config.DmpcConfig, their one source)."""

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


@dataclass(frozen=True)
class AcoDraws:
    """Every random number one search uses, drawn up front."""

    uniform: FloatArray  # (n, d) the first batch's candidates beside the seeds
    selection: FloatArray  # (iterations, ants) U(0, 1), the roulette's draws
    normal: FloatArray  # (iterations, ants, d) N(0, 1), the Gaussian kernel's draws


def rank_weights(archive: int, q: float) -> FloatArray:
    """Selection probabilities of the archive ranks 1..K (normalised Gaussian kernel weights)."""
    ranks = np.arange(archive, dtype=np.float64)
    w = np.exp(-(ranks**2) / (2.0 * q * q * archive * archive))
    result: FloatArray = w / w.sum()
    return result


def draw(
    settings: AcoSettings,
    *,
    lower: FloatArray,
    upper: FloatArray,
    seeds: int,
    rng: np.random.Generator,
) -> AcoDraws:
    """The random numbers of one search with ``seeds`` warm starts, in the order the search
    consumes them: the first batch, then per iteration the roulette and the kernel draws (so a
    search with fewer iterations sees a prefix of the same sequence)."""
    d = lower.shape[0]
    n_random = max(max(settings.initial, settings.archive) - seeds, 0)
    # rng.uniform(lower, upper, size=(n_random, d)) bit for bit: numpy computes each element as
    # low + (high - low) * next_double, in this order; its broadcasting over arrays of bounds
    # costs three times this (it runs once per agent and step).
    uniform = lower + (upper - lower) * rng.random((n_random, d))
    selection = np.empty((settings.iterations, settings.ants))
    normal = np.empty((settings.iterations, settings.ants, d))
    for t in range(settings.iterations):  # in place: the same stream, no temporaries
        rng.random(out=selection[t])
        rng.standard_normal(out=normal[t])
    return AcoDraws(uniform=uniform, selection=selection, normal=normal)


def warm_up() -> None:
    """Compile (or load from numba's cache) this module's kernels with the argument types of a
    search. The searches' own kernels call them, but a search loaded from numba's cache does
    not compile them: without this, an edit of this file alone would leave them out of the
    cache that swarm/run/kernels.py checks."""
    archive = np.zeros((2, 2))
    keep_best(archive, np.zeros(2), 2)
    sample_ants(archive, np.array([0.5, 1.0]), np.zeros(1), np.zeros((1, 2)), 0.85,
                np.zeros(2), np.ones(2))  # fmt: skip


@numba.njit(cache=True, nogil=True)
def keep_best(
    pool: FloatArray, pool_cost: FloatArray, archive: int
) -> tuple[FloatArray, FloatArray]:
    """The ``archive`` best rows of ``pool`` by cost, best first; ties keep pool order."""
    order = np.argsort(pool_cost, kind="mergesort")[:archive]
    return pool[order], pool_cost[order]


@numba.njit(cache=True, nogil=True)
def sample_ants(
    archive: FloatArray,
    cumulative: FloatArray,
    selection: FloatArray,
    normal: FloatArray,
    xi: float,
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """One iteration's ants (ants, d): roulette by rank weight (``cumulative`` = the running sum
    of :func:`rank_weights`, inverted at the uniform ``selection`` draws), then a Gaussian per
    coordinate around the chosen member with sigma = xi * its mean distance to the others,
    clipped to the box."""
    k, d = archive.shape
    spread = np.zeros((k, d))
    for a in range(k):
        for b in range(k):
            for c in range(d):
                spread[a, c] += abs(archive[a, c] - archive[b, c])
    spread /= max(k - 1, 1)
    ants = np.empty((selection.shape[0], d))
    for i in range(selection.shape[0]):
        chosen = min(np.searchsorted(cumulative, selection[i]), k - 1)
        for c in range(d):
            x = archive[chosen, c] + xi * spread[chosen, c] * normal[i, c]
            ants[i, c] = min(max(x, lower[c]), upper[c])
    return ants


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
    seeds = np.clip(np.atleast_2d(seeds), lower, upper)
    draws = draw(settings, lower=lower, upper=upper, seeds=seeds.shape[0], rng=rng)
    initial = np.concatenate([seeds, draws.uniform], axis=0)
    archive, archive_cost = keep_best(initial, cost(initial), K)
    evaluations = initial.shape[0]
    cumulative = np.cumsum(rank_weights(archive.shape[0], settings.q))
    for t in range(settings.iterations):
        ants = sample_ants(
            archive, cumulative, draws.selection[t], draws.normal[t], settings.xi, lower, upper
        )
        ant_cost = cost(ants)
        evaluations += settings.ants
        archive, archive_cost = keep_best(
            np.concatenate((archive, ants)), np.concatenate((archive_cost, ant_cost)), K
        )
    return AcoResult(
        best=archive[0].copy(), best_cost=float(archive_cost[0]), evaluations=evaluations
    )
