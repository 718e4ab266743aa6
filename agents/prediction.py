"""The DMPC prediction problem of one agent at one step, and its vectorised rollout.

A :class:`TrackingProblem` is everything agent i knows at step k: its own state, its last input,
one reference per sensing neighbour (p_ref_ij = p_j + d_i - d_j, s_ref_ij = s_j; the virtual
navigator for the leader) with the reference's rate and input, and its wind estimate. The cost
is the paper's eq. 12 (eq. 11 for the leader, whose single reference has u_ref):

    J = sum_{l=0}^{N-1} [ sum_j |e_ij(l)|^2_P + sum_j |u(l) - u_j(l)|^2_R ]
        + sum_{l=1}^{N-1} |u(l) - u(l-1)|^2_Q + sum_j |e_ij(N)|^2_G

in squared norms (docs/decisions.md). The prediction integrates the UAV's own nonlinear
point-mass model (the constraint x_i = f(x_i, u_i) of eqs. 11-12) under the backstepping law with
the gains being searched (Algorithm II's decision variables), saturated to U_i exactly as the
plant does; the references move with their own estimated rates. Every function here is
vectorised over a batch of candidate gain sequences ("ants"); the rollout is the hot path of
Algorithm II, so it is one compiled scalar kernel (:func:`rollout_kernel`, public because
agents/gain_search.py calls it inside its compiled search) that calls the law's one definition,
agents.backstepping.backstepping_law (docs/decisions.md, "The backstepping law once").
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from agents.backstepping import BacksteppingLaw, backstepping_law, is_eq31
from swarm.core.frames import FloatArray, axis_mean


@dataclass(frozen=True)
class InputLimits:
    """U_i and X_i (paper section III.B): amplitude and per-period rate bounds, speed, pitch."""

    a_max_mps2: FloatArray  # (3,)
    da_max_mps2: FloatArray  # (3,) per control period
    v_min_mps: float
    v_max_mps: float
    gamma_max_rad: float


@dataclass(frozen=True)
class CostWeights:
    """Diagonals of P (6,), G (6,), Q (3,), R (3,) of eqs. 11-12 (paper Table 1)."""

    p_diag: FloatArray
    g_diag: FloatArray
    q_diag: FloatArray
    r_diag: FloatArray


@dataclass(frozen=True)
class TrackingProblem:
    """One agent's control problem at one step. Arrays are float64; n = number of references."""

    own_pos_m: FloatArray  # (3,) inertial ENU
    own_state: FloatArray  # (3,) [v m/s, chi rad, gamma rad]
    u_prev_mps2: FloatArray  # (3,) input applied over the last period
    ref_pos_m: FloatArray  # (n, 3) p_ref_ij
    ref_state: FloatArray  # (n, 3) s_ref_ij
    ref_state_rate: FloatArray  # (n, 3) d/dt s_ref_ij
    ref_wind_mps: FloatArray  # (n, 3) wind moving the reference (0 for the virtual navigator)
    ref_input_mps2: FloatArray  # (n, 3) u_j (u_ref for the leader)
    own_wind_mps: FloatArray  # (3,) the agent's wind estimate
    wind_difference_rate_mps2: FloatArray  # (3,) d/dt (w_ref - w)
    ts_s: float
    limits: InputLimits
    ref_input_plan_mps2: FloatArray | None = None
    """(N, n, 3) u_j along the horizon from the neighbours' published plans (communication
    mode); None: each u_j is held constant at ``ref_input_mps2`` over the horizon."""

    def reference_inputs(self, horizon: int) -> FloatArray:
        """u_j(l) for l = 0..N-1, shape (N, n, 3)."""
        plan = self.ref_input_plan_mps2
        if plan is not None and plan.shape[0] >= horizon:
            return np.ascontiguousarray(plan[:horizon], dtype=np.float64)
        # A fresh, writable C array: a read-only or F-ordered one would be another type to the
        # compiled kernels (one more JIT compilation at the first real solve).
        held = np.empty((horizon, *self.ref_input_mps2.shape))
        held[...] = self.ref_input_mps2  # every step the same inputs (a copy, not a view)
        return held

    @property
    def wind_difference_mps(self) -> FloatArray:
        """dw = w_ref - w, averaged over the references (docs/model.md, section 5)."""
        result: FloatArray = axis_mean(self.ref_wind_mps) - self.own_wind_mps
        return result


@dataclass(frozen=True)
class Prediction:
    """Everything about one problem that is constant over the horizon and over the ants."""

    ref_each: FloatArray  # (N+1, n, 6) every reference along the horizon
    ref_mean: FloatArray  # (N+1, 6) their mean (headings averaged on the circle)
    rate_mean: FloatArray  # (3,) mean s_ref_dot, the law's feed-forward
    u_ref_each: FloatArray  # (N, n, 3) neighbour inputs u_j(l) (u_ref for the leader)
    wind_difference: FloatArray  # (3,) dw
    wind_difference_rate: FloatArray  # (3,) dw_dot
    own_wind: FloatArray  # (3,)


def predict(problem: TrackingProblem, horizon: int) -> Prediction:
    """Propagate every reference N steps with its own state rate (trapezoidal positions)."""
    n = problem.ref_state.shape[0]
    each = np.empty((horizon + 1, n, 6))
    mean = np.empty((horizon + 1, 6))
    _predict_kernel(
        np.ascontiguousarray(problem.ref_pos_m, dtype=np.float64),
        np.ascontiguousarray(problem.ref_state, dtype=np.float64),
        np.ascontiguousarray(problem.ref_state_rate, dtype=np.float64),
        np.ascontiguousarray(problem.ref_wind_mps, dtype=np.float64),
        problem.ts_s,
        each,
        mean,
    )
    return Prediction(
        ref_each=each,
        ref_mean=mean,
        rate_mean=axis_mean(problem.ref_state_rate),
        u_ref_each=problem.reference_inputs(horizon),
        wind_difference=problem.wind_difference_mps,
        wind_difference_rate=np.ascontiguousarray(problem.wind_difference_rate_mps2),
        own_wind=np.ascontiguousarray(problem.own_wind_mps, dtype=np.float64),
    )


@numba.njit(cache=True, nogil=True)
def air_velocity(v_mps: float, chi_rad: float, gamma_rad: float) -> tuple[float, float, float]:
    """v [cg cc, cg sc, sg], the air velocity in I of the point-mass model (docs/model.md §2;
    swarm.core.dynamics.air_velocity): the references' and the own predicted motion."""
    cg = np.cos(gamma_rad)
    return v_mps * cg * np.cos(chi_rad), v_mps * cg * np.sin(chi_rad), v_mps * np.sin(gamma_rad)


@numba.njit(cache=True, nogil=True)
def wrap_heading(angle_rad: float) -> float:
    """(angle + pi) mod 2 pi - pi: a heading error in [-pi, pi), rad (the rollout's e[4])."""
    return (angle_rad + np.pi) % (2.0 * np.pi) - np.pi


@numba.njit(cache=True, nogil=True)
def _predict_kernel(
    ref_pos: FloatArray,
    ref_state: FloatArray,
    ref_rate: FloatArray,
    ref_wind: FloatArray,
    ts: float,
    each_out: FloatArray,
    mean_out: FloatArray,
) -> None:
    """References at l = 0..N (``each_out`` (N+1, n, 6)) and their mean (``mean_out``
    (N+1, 6); headings and pitches averaged on the circle, atan2 of mean sine and cosine).

    States move with their constant rate, s(l) = s + l Ts s_dot; positions integrate the ground
    velocity v [cg cc, cg sc, sg] + w with the trapezoidal rule.
    """
    steps, n = each_out.shape[0], each_out.shape[1]
    for j in range(n):
        acc = np.zeros(3)
        prev = np.empty(3)
        for step in range(steps):
            t = step * ts
            v = ref_state[j, 0] + t * ref_rate[j, 0]
            chi = ref_state[j, 1] + t * ref_rate[j, 1]
            gam = ref_state[j, 2] + t * ref_rate[j, 2]
            air0, air1, air2 = air_velocity(v, chi, gam)
            ground0 = air0 + ref_wind[j, 0]
            ground1 = air1 + ref_wind[j, 1]
            ground2 = air2 + ref_wind[j, 2]
            if step > 0:
                acc[0] += 0.5 * ts * (ground0 + prev[0])
                acc[1] += 0.5 * ts * (ground1 + prev[1])
                acc[2] += 0.5 * ts * (ground2 + prev[2])
            prev[0], prev[1], prev[2] = ground0, ground1, ground2
            for k in range(3):
                each_out[step, j, k] = ref_pos[j, k] + acc[k]
            each_out[step, j, 3] = v
            each_out[step, j, 4] = chi
            each_out[step, j, 5] = gam
    for step in range(steps):
        for k in range(4):
            total = 0.0
            for j in range(n):
                total += each_out[step, j, k]
            mean_out[step, k] = total / n
        for k in range(4, 6):
            sines = 0.0
            cosines = 0.0
            for j in range(n):
                sines += np.sin(each_out[step, j, k])
                cosines += np.cos(each_out[step, j, k])
            mean_out[step, k] = np.arctan2(sines / n, cosines / n)


@dataclass(frozen=True)
class Rollout:
    """Predicted cost and inputs for a batch of m gain sequences."""

    cost: FloatArray  # (m,)
    inputs_mps2: FloatArray  # (m, N, 3)


def rollout(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    k1: FloatArray,
    k2: FloatArray,
    *,
    law: BacksteppingLaw = "eq25",
) -> Rollout:
    """Predict the closed loop under the backstepping law with gains (k1, k2) per step.

    k1, k2: (m, N) gain sequences. Own motion: one step per Ts of the point-mass model (Euler
    for [v, chi, gamma], trapezoidal for position) with the plant's clamps. The law is
    agents.backstepping.backstepping_law (eq. 25, or the printed eq. 31 with ``law = "eq31"``,
    docs/model.md section 6), J and B21 re-evaluated at each predicted state. Returns the
    eq. 12 cost of each sequence and its inputs (:func:`rollout_kernel`).
    """
    m, horizon = k1.shape
    cost = np.empty(m)
    inputs = np.empty((m, horizon, 3))
    rollout_kernel(
        np.ascontiguousarray(k1 + k2),
        np.ascontiguousarray(k1 * k2),
        cost,
        inputs,
        *rollout_constants(problem, prediction, weights, law=law),
    )
    return Rollout(cost=cost, inputs_mps2=inputs)


RolloutConstants = tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
    float, float, float, float, FloatArray, FloatArray, bool,
]  # fmt: skip
"""The arguments of the rollout kernel that do not depend on the candidate gains."""


def rollout_constants(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    *,
    law: BacksteppingLaw = "eq25",
) -> RolloutConstants:
    """Everything the kernel needs besides the gains, in its argument order; ``law`` is the
    backstepping law along the prediction (eq. 25 for the DMPC's search, either for
    Algorithm I)."""
    lim = problem.limits
    return (
        np.concatenate([problem.own_pos_m, problem.own_state]),
        np.ascontiguousarray(problem.u_prev_mps2, dtype=np.float64),
        prediction.ref_each,
        prediction.ref_mean,
        prediction.rate_mean,
        prediction.u_ref_each,
        prediction.wind_difference,
        prediction.wind_difference_rate,
        prediction.own_wind,
        weights.p_diag,
        weights.g_diag,
        weights.q_diag,
        weights.r_diag,
        problem.ts_s,
        lim.v_min_mps,
        lim.v_max_mps,
        lim.gamma_max_rad,
        lim.a_max_mps2,
        lim.da_max_mps2,
        is_eq31(law),
    )


@numba.njit(cache=True, nogil=True)  # packed agents solve in parallel threads
def rollout_kernel(
    gain_sum: FloatArray,
    gain_product: FloatArray,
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
    """The rollout of :func:`rollout` for each ant, compiled (the ACO's hot loop).

    For each candidate i (row of ``gain_sum`` = k1 + k2 and ``gain_product`` = k1 k2, (m, N))
    writes its eq. 12 cost to ``cost_out[i]`` and its saturated inputs to ``inputs_out[i]``
    (N, 3); the other arguments are :func:`rollout_constants` in order. At each step l < N:
    the error to the mean reference (eqs. 9-10, heading wrapped), the law of eq. 25 or
    eq. 31 (agents.backstepping.backstepping_law, ``literal_eq31``), the rate window and
    amplitude box of U_i, and one Euler/trapezoidal step of the point-mass model; the P (G
    at l = N), R and Q terms of eq. 12 accumulate along. agents/gain_search.py calls it
    inside its compiled search.

    Scalar code on purpose: a few hundred flops per ant and step, where the same in numpy
    would be ~90 array operations dominated by call overhead.
    """
    m, horizon = gain_sum.shape
    n_refs = ref_each.shape[1]
    e = np.empty(6)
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
            for k in range(6):
                e[k] = ref_mean[step, k] - x[k]
            e[4] = wrap_heading(e[4])
            if n_refs == 1:
                for k in range(6):
                    c += w[k] * e[k] * e[k]
            else:
                for j in range(n_refs):
                    for k in range(6):
                        d = ref_each[step, j, k] - x[k]
                        if k == 4:
                            d = wrap_heading(d)
                        c += w[k] * d * d
            if step == horizon:
                break
            v, chi, gam = x[3], x[4], x[5]
            backstepping_law(
                e,
                v,
                chi,
                gam,
                gain_sum[i, step],
                gain_product[i, step],
                rate,
                dw,
                dwd,
                v_min,
                literal_eq31,
                u,
            )
            for k in range(3):
                # Rate window, then the amplitude box (the box wins when they do not meet),
                # exactly as swarm.core.dynamics.saturate_input.
                lo = max(up[k] - da_max[k], -a_max[k])
                hi = min(up[k] + da_max[k], a_max[k])
                u[k] = min(max(min(max(u[k], lo), hi), -a_max[k]), a_max[k])
                inputs_out[i, step, k] = u[k]
                for j in range(n_refs):
                    d = u[k] - u_j[step, j, k]
                    c += r_w[k] * d * d
                if step > 0:
                    d = u[k] - up[k]
                    c += q_w[k] * d * d
                up[k] = u[k]
            # Own motion: Euler for [v, chi, gamma] with the plant's clamps; trapezoidal p.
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


def example_problem() -> TrackingProblem:
    """A small valid problem (one reference at rest), to compile the kernels with."""
    limits = InputLimits(
        a_max_mps2=np.ones(3),
        da_max_mps2=np.ones(3),
        v_min_mps=1.0,
        v_max_mps=2.0,
        gamma_max_rad=0.5,
    )
    return TrackingProblem(
        own_pos_m=np.zeros(3),
        own_state=np.array([1.0, 0.0, 0.0]),
        u_prev_mps2=np.zeros(3),
        ref_pos_m=np.zeros((1, 3)),
        ref_state=np.array([[1.0, 0.0, 0.0]]),
        ref_state_rate=np.zeros((1, 3)),
        ref_wind_mps=np.zeros((1, 3)),
        ref_input_mps2=np.zeros((1, 3)),
        own_wind_mps=np.zeros(3),
        wind_difference_rate_mps2=np.zeros(3),
        ts_s=0.1,
        limits=limits,
    )


EXAMPLE_WEIGHTS = CostWeights(np.ones(6), np.ones(6), np.ones(3), np.ones(3))


_warmed_up = False


def warm_up() -> None:
    """Compile (or load from numba's cache) the rollout kernel now, not in the first solve.

    Without it the first control step of a process pays 0.1-2 s of JIT work, which would show
    up as that step's solve time.
    """
    global _warmed_up
    if _warmed_up:
        return
    problem = example_problem()
    gains = np.ones((1, 1))
    rollout(problem, predict(problem, 1), EXAMPLE_WEIGHTS, gains, gains)
    _warmed_up = True
