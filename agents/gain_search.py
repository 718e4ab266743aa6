"""Algorithm II's search over the backstepping gains, compiled into one call.

The DMPC minimises eq. 12 along the nonlinear prediction over the gains (k1, k2) with ACO_R
(paper section III.C). :func:`search_gains` runs the whole search - first batch, iterations,
archive - in one compiled function: the ACO_R steps of agents/aco.py and the rollout kernel of
agents/prediction.py, with no Python between them. It replays :func:`agents.aco.minimise` over
:func:`agents.prediction.rollout` bit for bit (same draws, same steps;
tests/unit/test_controllers.py, test_compiled_search_replays_aco_over_rollout),
at a fraction of the cost: the search's per-iteration numpy bookkeeping cost several times the
rollouts themselves (docs/decisions.md).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numba
import numpy as np

from agents.aco import AcoDraws, AcoSettings, draw, keep_best, rank_weights, sample_ants
from agents.prediction import (
    EXAMPLE_WEIGHTS,
    CostWeights,
    Prediction,
    RolloutConstants,
    TrackingProblem,
    example_problem,
    predict,
    rollout_constants,
    rollout_kernel,
)
from swarm.core.frames import FloatArray


@dataclass(frozen=True)
class GainSearchResult:
    best: FloatArray  # (2 pairs,) decision vector [k1, k2, k1, k2, ...]
    best_cost: float  # eq. 12 cost of its plan (without the gain-change penalty)
    plan_mps2: FloatArray  # (N, 3) the plan of the best candidate


def gain_sequences(x: FloatArray, horizon: int) -> tuple[FloatArray, FloatArray]:
    """(m, 2 pairs) decision vectors -> k1, k2 sequences of shape (m, N): one pair for the
    whole horizon, or one per prediction step."""
    k1 = x[:, 0::2]
    k2 = x[:, 1::2]
    if k1.shape[1] == 1:
        return np.repeat(k1, horizon, axis=1), np.repeat(k2, horizon, axis=1)
    return k1, k2


@numba.njit(cache=True, nogil=True)
def _evaluate(
    x: FloatArray,
    horizon: int,
    constants: RolloutConstants,
    best_cost: FloatArray,
    best_plan: FloatArray,
    previous: FloatArray,
    change_weight: float,
) -> FloatArray:
    """Objective of the candidates ``x`` (m, 2 pairs): the eq. 12 cost of their rollout plus
    ``change_weight`` |x - previous|^2; keeps the plan of the best seen so far (``best_cost``
    (1,), ``best_plan`` (N, 3) are updated in place)."""
    m, d = x.shape
    gain_sum = np.empty((m, horizon))
    gain_product = np.empty((m, horizon))
    for i in range(m):
        for step in range(horizon):
            pair = step if d > 2 else 0
            k1, k2 = x[i, 2 * pair], x[i, 2 * pair + 1]
            gain_sum[i, step] = k1 + k2
            gain_product[i, step] = k1 * k2
    cost = np.empty(m)
    inputs = np.empty((m, horizon, 3))
    rollout_kernel(gain_sum, gain_product, cost, inputs, *constants)
    for i in range(m):
        for j in range(d):
            dk = x[i, j] - previous[j]
            cost[i] += change_weight * (dk * dk)
    best = np.argmin(cost)
    if cost[best] < best_cost[0]:
        best_cost[0] = cost[best]
        best_plan[:, :] = inputs[best]
    return cost


@numba.njit(cache=True, nogil=True)
def _search_kernel(
    initial: FloatArray,
    selection: FloatArray,
    normal: FloatArray,
    cumulative: FloatArray,
    archive_size: int,
    xi: float,
    lower: FloatArray,
    upper: FloatArray,
    horizon: int,
    constants: RolloutConstants,
    best_plan: FloatArray,
    previous: FloatArray,
    change_weight: float,
) -> tuple[FloatArray, float]:
    best_cost = np.array([np.inf])
    costs = _evaluate(initial, horizon, constants, best_cost, best_plan, previous, change_weight)
    archive, archive_cost = keep_best(initial, costs, archive_size)
    for t in range(selection.shape[0]):
        ants = sample_ants(archive, cumulative, selection[t], normal[t], xi, lower, upper)
        ant_cost = _evaluate(
            ants, horizon, constants, best_cost, best_plan, previous, change_weight
        )
        archive, archive_cost = keep_best(
            np.concatenate((archive, ants)), np.concatenate((archive_cost, ant_cost)), archive_size
        )
    return archive[0].copy(), archive_cost[0]


@functools.lru_cache(maxsize=16)
def _cumulative_weights(archive: int, q: float) -> FloatArray:
    """The cumulative rank weights of an archive (the same for every solve of a controller:
    computed once, read-only)."""
    cumulative = np.cumsum(rank_weights(archive, q))
    cumulative.setflags(write=False)
    return cumulative


def search_gains(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    *,
    horizon: int,
    seeds: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    settings: AcoSettings,
    draws: AcoDraws,
    previous: FloatArray | None = None,
    change_weight: float = 0.0,
) -> GainSearchResult:
    """ACO_R over the gain decision vector (box [lower, upper], warm-start ``seeds`` (s, 2
    pairs)) with the eq. 12 cost of the rollout; ``draws`` from :func:`agents.aco.draw`.

    ``change_weight`` > 0 adds a move-suppression term ``change_weight |x - previous|^2`` on
    the decision vector (``previous``: the gains chosen at the last step), so that among gains
    of nearly equal predicted cost the search keeps the ones it had (docs/decisions.md).
    """
    previous_gains = np.zeros(seeds.shape[-1]) if previous is None else previous
    seeds = np.clip(np.atleast_2d(seeds), lower, upper)
    initial = np.concatenate([seeds, draws.uniform], axis=0)
    plan = np.empty((horizon, 3))
    best, best_cost = _search_kernel(
        initial,
        draws.selection,
        draws.normal,
        _cumulative_weights(settings.archive, settings.q),
        settings.archive,
        settings.xi,
        lower,
        upper,
        horizon,
        rollout_constants(problem, prediction, weights),
        plan,
        previous_gains,
        change_weight,
    )
    # Without move suppression the penalty is 0.0 (the gains are finite): not computed.
    penalty = change_weight * float(np.sum((best - previous_gains) ** 2)) if change_weight else 0.0
    return GainSearchResult(best=best, best_cost=float(best_cost) - penalty, plan_mps2=plan)


_warmed_up = False


def warm_up() -> None:
    """Compile (or load from numba's cache) the search now, not in the first solve."""
    global _warmed_up
    if _warmed_up:
        return
    problem = example_problem()
    settings = AcoSettings(ants=2, archive=2, iterations=1, q=0.3, xi=0.85, initial=2)
    lower, upper = np.zeros(2), np.ones(2)
    search_gains(
        problem,
        predict(problem, 1),
        EXAMPLE_WEIGHTS,
        horizon=1,
        seeds=np.full((1, 2), 0.5),
        lower=lower,
        upper=upper,
        settings=settings,
        draws=draw(settings, lower=lower, upper=upper, seeds=1, rng=np.random.default_rng(0)),
    )
    _warmed_up = True
