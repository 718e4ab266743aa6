"""Algorithm II over the input sequence, as eq. 12 states it: ACO_R searches u(0..N-1).

``controller.dmpc.search = "inputs"`` (docs/model.md section 7.5;
docs/decisions.md, "The DMPC over the input sequence"). The decision vector is the input
sequence itself, 3 N values [u_x(0), u_y(0), u_z(0), u_x(1), ...] in m/s^2, instead of the
backstepping gains (agents/gain_search.py). Its box is the set the rate bound lets the inputs
reach from u(-1), intersected with the amplitude box: u(l) in [u(-1) - (l+1) da_max,
u(-1) + (l+1) da_max] and |u(l)| <= a_max. The coupling between consecutive inputs (the rate
bound of U_i, paper section III.B) is enforced as the plant enforces it: each candidate is
saturated step by step, rate window then amplitude (swarm.core.dynamics.saturate_input), and
the cost and the plan are those of the saturated, feasible sequence. The prediction is the
same nonlinear point-mass model as the gain search's (agents/prediction.py), with the input
given instead of computed by the backstepping law; the cost is eq. 12 term for term.

Receding horizon: u(0) is applied, the whole plan is published (communication mode), and the
next search is warm-started from the plan shifted by one step (its last input repeated), beside
the backstepping law's plan with the fixed gains (Algorithm I's prediction) and u = 0; so the
result is never worse, in predicted cost, than any of the three.
"""

from __future__ import annotations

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
    air_velocity,
    example_problem,
    predict,
    rollout_constants,
    wrap_heading,
)
from swarm.core.frames import FloatArray


@dataclass(frozen=True)
class InputSearchResult:
    best: FloatArray  # (3 N,) the best decision vector (before saturation)
    best_cost: float  # eq. 12 cost of its plan
    plan_mps2: FloatArray  # (N, 3) its saturated inputs: the plan, plan[0] is applied


def input_box(problem: TrackingProblem, horizon: int) -> tuple[FloatArray, FloatArray]:
    """(lower, upper) (3 N,): the inputs reachable from u(-1) under the rate bound, within the
    amplitude box, step by step (every feasible sequence lies inside)."""
    lim = problem.limits
    reach = np.arange(1, horizon + 1, dtype=np.float64)[:, None] * lim.da_max_mps2[None, :]
    u_prev = problem.u_prev_mps2[None, :]
    lower = np.maximum(u_prev - reach, -lim.a_max_mps2[None, :])
    upper = np.minimum(u_prev + reach, lim.a_max_mps2[None, :])
    return lower.ravel(), upper.ravel()


@numba.njit(cache=True, nogil=True)
def input_rollout_kernel(
    candidates: FloatArray,
    cost_out: FloatArray,
    inputs_out: FloatArray,
    own: FloatArray,
    u_prev0: FloatArray,
    ref_each: FloatArray,
    ref_mean: FloatArray,
    rate: FloatArray,
    u_j: FloatArray,
    dw: FloatArray,
    dwd: FloatArray,
    wind: FloatArray,
    p: FloatArray,
    g: FloatArray,
    q_w: FloatArray,
    r_w: FloatArray,
    ts: float,
    v_min: float,
    v_max: float,
    gamma_max: float,
    a_max: FloatArray,
    da_max: FloatArray,
    literal_eq31: bool,
) -> None:
    """Eq. 12 cost (``cost_out`` (m,)) and saturated inputs (``inputs_out`` (m, N, 3)) of each
    candidate input sequence (rows of ``candidates`` (m, 3 N)); the other arguments are
    agents.prediction.rollout_constants in order (``rate``, ``dw``, ``dwd``: the law's
    feed-forward, and ``literal_eq31``, the law's choice: unused here, no law is applied). The
    same steps as agents.prediction.rollout_kernel with the input taken from the candidate
    instead of the backstepping law."""
    m = candidates.shape[0]
    horizon = inputs_out.shape[1]
    n_refs = ref_each.shape[1]
    x = np.empty(6)
    u = np.empty(3)
    up = np.empty(3)
    for i in range(m):
        for k in range(6):
            x[k] = own[k]
        x[3] = min(max(x[3], v_min), v_max)
        for k in range(3):
            up[k] = u_prev0[k]
        c = 0.0
        for step in range(horizon + 1):
            w = p if step < horizon else g
            for j in range(n_refs):
                for k in range(6):
                    d = ref_each[step, j, k] - x[k]
                    if k == 4:
                        d = wrap_heading(d)
                    c += w[k] * d * d
            if step == horizon:
                break
            v, chi, gam = x[3], x[4], x[5]
            for k in range(3):
                lo = max(up[k] - da_max[k], -a_max[k])
                hi = min(up[k] + da_max[k], a_max[k])
                u[k] = min(max(min(max(candidates[i, 3 * step + k], lo), hi), -a_max[k]), a_max[k])
                inputs_out[i, step, k] = u[k]
                for j in range(n_refs):
                    d = u[k] - u_j[step, j, k]
                    c += r_w[k] * d * d
                if step > 0:
                    d = u[k] - up[k]
                    c += q_w[k] * d * d
                up[k] = u[k]
            ax0, ay0, az0 = air_velocity(v, chi, gam)
            v2 = min(max(v + ts * u[0], v_min), v_max)
            chi2 = chi + ts * u[1] / (v * np.cos(gam))
            gam2 = min(max(gam + ts * u[2] / v, -gamma_max), gamma_max)
            ax1, ay1, az1 = air_velocity(v2, chi2, gam2)
            x[0] += ts * (0.5 * (ax0 + ax1) + wind[0])
            x[1] += ts * (0.5 * (ay0 + ay1) + wind[1])
            x[2] += ts * (0.5 * (az0 + az1) + wind[2])
            x[3], x[4], x[5] = v2, chi2, gam2
        cost_out[i] = c


@numba.njit(cache=True, nogil=True)
def _evaluate(
    x: FloatArray,
    horizon: int,
    constants: RolloutConstants,
    best_cost: FloatArray,
    best_plan: FloatArray,
) -> FloatArray:
    """Eq. 12 cost of the candidates ``x`` (m, 3 N); keeps the plan of the best seen so far
    (``best_cost`` (1,), ``best_plan`` (N, 3), updated in place)."""
    m = x.shape[0]
    cost = np.empty(m)
    inputs = np.empty((m, horizon, 3))
    input_rollout_kernel(x, cost, inputs, *constants)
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
) -> tuple[FloatArray, float]:
    """ACO_R (agents/aco.py's steps) over the input sequences, compiled in one call."""
    best_cost = np.array([np.inf])
    costs = _evaluate(initial, horizon, constants, best_cost, best_plan)
    archive, archive_cost = keep_best(initial, costs, archive_size)
    for t in range(selection.shape[0]):
        ants = sample_ants(archive, cumulative, selection[t], normal[t], xi, lower, upper)
        ant_cost = _evaluate(ants, horizon, constants, best_cost, best_plan)
        archive, archive_cost = keep_best(
            np.concatenate((archive, ants)), np.concatenate((archive_cost, ant_cost)), archive_size
        )
    return archive[0].copy(), archive_cost[0]


def evaluate_inputs(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    candidates: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """(cost (m,), saturated inputs (m, N, 3)) of candidate input sequences (m, N, 3): eq. 12
    along the prediction, as the search evaluates them."""
    m, horizon = candidates.shape[0], candidates.shape[1]
    cost = np.empty(m)
    inputs = np.empty((m, horizon, 3))
    input_rollout_kernel(
        np.ascontiguousarray(candidates.reshape(m, 3 * horizon), dtype=np.float64),
        cost,
        inputs,
        *rollout_constants(problem, prediction, weights),
    )
    return cost, inputs


def search_inputs(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    *,
    horizon: int,
    seeds: FloatArray,
    settings: AcoSettings,
    rng: np.random.Generator,
) -> InputSearchResult:
    """ACO_R over the input sequence in :func:`input_box`, warm-started from ``seeds``
    (s, N, 3) (clipped into the box), with the eq. 12 cost of the saturated sequence."""
    lower, upper = input_box(problem, horizon)
    flat = np.clip(np.atleast_2d(seeds.reshape(-1, 3 * horizon)), lower, upper)
    draws: AcoDraws = draw(settings, lower=lower, upper=upper, seeds=flat.shape[0], rng=rng)
    initial = np.ascontiguousarray(np.concatenate([flat, draws.uniform], axis=0))
    plan = np.empty((horizon, 3))
    best, best_cost = _search_kernel(
        initial,
        draws.selection,
        draws.normal,
        np.cumsum(rank_weights(settings.archive, settings.q)),
        settings.archive,
        settings.xi,
        lower,
        upper,
        horizon,
        rollout_constants(problem, prediction, weights),
        plan,
    )
    return InputSearchResult(best=best, best_cost=float(best_cost), plan_mps2=plan)


def shifted(plan_mps2: FloatArray) -> FloatArray:
    """The receding horizon's warm start: the plan one step on, its last input repeated."""
    return np.concatenate([plan_mps2[1:], plan_mps2[-1:]], axis=0)


_warmed_up = False


def warm_up() -> None:
    """Compile (or load from numba's cache) the search now, not in the first solve."""
    global _warmed_up
    if _warmed_up:
        return
    problem = example_problem()
    settings = AcoSettings(ants=2, archive=2, iterations=1, q=0.3, xi=0.85, initial=2)
    search_inputs(
        problem,
        predict(problem, 1),
        EXAMPLE_WEIGHTS,
        horizon=1,
        seeds=np.zeros((1, 1, 3)),
        settings=settings,
        rng=np.random.default_rng(0),
    )
    _warmed_up = True
