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
Algorithm II, so it is written as a few dozen operations on (m, 3) arrays per step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.frames import FloatArray, circular_mean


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

    @property
    def wind_difference_mps(self) -> FloatArray:
        """dw = w_ref - w, averaged over the references (MODEL.md section 6)."""
        result: FloatArray = self.ref_wind_mps.mean(axis=0) - self.own_wind_mps
        return result


@dataclass(frozen=True)
class Prediction:
    """Everything about one problem that is constant over the horizon and over the ants."""

    ref_each: FloatArray  # (N+1, n, 6) every reference along the horizon
    ref_mean: FloatArray  # (N+1, 6) their mean (headings averaged on the circle)
    rate_mean: FloatArray  # (3,) mean s_ref_dot, the law's feed-forward
    u_ref_each: FloatArray  # (n, 3) neighbour inputs u_j (u_ref for the leader)
    wind_difference: FloatArray  # (3,) dw
    wind_difference_rate: FloatArray  # (3,) dw_dot
    own_wind: FloatArray  # (3,)


def _air_velocity(state: FloatArray) -> FloatArray:
    v, chi, gamma = state[..., 0], state[..., 1], state[..., 2]
    cg = np.cos(gamma)
    return np.stack([v * cg * np.cos(chi), v * cg * np.sin(chi), v * np.sin(gamma)], axis=-1)


def predict(problem: TrackingProblem, horizon: int) -> Prediction:
    """Propagate every reference N steps with its own state rate (trapezoidal positions)."""
    n = problem.ref_pos_m.shape[0]
    each = np.empty((horizon + 1, n, 6))
    pos = problem.ref_pos_m.copy()
    state = problem.ref_state.copy()
    for step in range(horizon + 1):
        each[step, :, :3] = pos
        each[step, :, 3:] = state
        nxt = state + problem.ts_s * problem.ref_state_rate
        pos = pos + problem.ts_s * (
            0.5 * (_air_velocity(state) + _air_velocity(nxt)) + problem.ref_wind_mps
        )
        state = nxt
    mean = np.empty((horizon + 1, 6))
    mean[:, :4] = each[:, :, :4].mean(axis=1)
    mean[:, 4:] = circular_mean(each[:, :, 4:], axis=1)
    return Prediction(
        ref_each=each,
        ref_mean=mean,
        rate_mean=problem.ref_state_rate.mean(axis=0),
        u_ref_each=problem.ref_input_mps2,
        wind_difference=problem.wind_difference_mps,
        wind_difference_rate=problem.wind_difference_rate_mps2,
        own_wind=problem.own_wind_mps,
    )


@dataclass(frozen=True)
class Rollout:
    """Predicted cost and inputs for a batch of m gain sequences."""

    cost: FloatArray  # (m,)
    inputs_mps2: FloatArray  # (m, N, 3)


_TWO_PI = 2.0 * np.pi


def rollout(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    k1: FloatArray,
    k2: FloatArray,
) -> Rollout:
    """Predict the closed loop under the backstepping law with gains (k1, k2) per step.

    k1, k2: (m, N) gain sequences. Own motion: one step per Ts of the point-mass model (Euler
    for [v, chi, gamma], trapezoidal for position) with the plant's clamps. The law is eq. 31
    in the form of agents/backstepping.py, J and B21 re-evaluated at each predicted state:
    with q = C_VI^T e1 and D = diag(1, v cg, v),
    u = D s_ref_dot + C^T dw_dot + (k1+k2) (D e2 + C^T dw) + (D^2 + k1 k2) q.
    Returns the eq. 12 cost of each sequence and its inputs.
    """
    m, horizon = k1.shape
    lim = problem.limits
    ts = problem.ts_s
    a_all = (k1 + k2)[:, :, None]
    b_all = (k1 * k2)[:, :, None]
    single = prediction.ref_each.shape[1] == 1
    with_wind = bool(np.any(prediction.wind_difference) or np.any(prediction.wind_difference_rate))
    # C^T applied to dw and dw_dot at once: columns of one (3, 2) block.
    wind_block = np.stack([prediction.wind_difference, prediction.wind_difference_rate], axis=1)
    u_j = prediction.u_ref_each
    x = np.empty((m, 6))
    x[:] = np.concatenate([problem.own_pos_m, problem.own_state])
    x[:, 3] = np.maximum(x[:, 3], lim.v_min_mps)
    D = np.ones((m, 3))
    u_prev = np.broadcast_to(problem.u_prev_mps2, (m, 3))
    lower_a, upper_a = -lim.a_max_mps2, lim.a_max_mps2
    cost = np.zeros(m)
    inputs = np.empty((m, horizon, 3))
    cos_sc = np.cos(x[:, 4:6])
    sin_sc = np.sin(x[:, 4:6])
    for step in range(horizon + 1):
        e = prediction.ref_mean[step] - x
        e[:, 4] = (e[:, 4] + np.pi) % _TWO_PI - np.pi
        if single:
            e_each_cost = (e * e) @ (weights.p_diag if step < horizon else weights.g_diag)
        else:
            ee = prediction.ref_each[step][None, :, :] - x[:, None, :]
            ee[:, :, 4] = (ee[:, :, 4] + np.pi) % _TWO_PI - np.pi
            w = weights.p_diag if step < horizon else weights.g_diag
            e_each_cost = ((ee * ee) @ w).sum(axis=1)
        cost += e_each_cost
        if step == horizon:
            break
        cc, cg = cos_sc[:, 0], cos_sc[:, 1]
        sc, sg = sin_sc[:, 0], sin_sc[:, 1]
        v = x[:, 3]
        # q = C_VI^T e1 (the columns of C_VI are dir, [-sc, cc, 0], [-sg cc, -sg sc, cg]).
        horizontal = cc * e[:, 0] + sc * e[:, 1]
        q = np.empty((m, 3))
        q[:, 0] = cg * horizontal + sg * e[:, 2]
        q[:, 1] = cc * e[:, 1] - sc * e[:, 0]
        q[:, 2] = cg * e[:, 2] - sg * horizontal
        D[:, 1] = v * cg
        D[:, 2] = v
        a = a_all[:, step]
        u = D * prediction.rate_mean + a * (D * e[:, 3:]) + (D * D + b_all[:, step]) * q
        if with_wind:
            h = cc[:, None] * wind_block[0] + sc[:, None] * wind_block[1]  # (m, 2)
            wv = np.empty((m, 3, 2))
            wv[:, 0] = cg[:, None] * h + sg[:, None] * wind_block[2]
            wv[:, 1] = cc[:, None] * wind_block[1] - sc[:, None] * wind_block[0]
            wv[:, 2] = cg[:, None] * wind_block[2] - sg[:, None] * h
            u = u + a * wv[:, :, 0] + wv[:, :, 1]
        u = np.minimum(
            np.maximum(u, np.maximum(u_prev - lim.da_max_mps2, lower_a)),
            np.minimum(u_prev + lim.da_max_mps2, upper_a),
        )
        inputs[:, step] = u
        du_j = u[:, None, :] - u_j
        cost += ((du_j * du_j) @ weights.r_diag).sum(axis=1)
        if step > 0:
            du = u - u_prev
            cost += (du * du) @ weights.q_diag
        # Own motion: [v, chi, gamma] by Euler with the plant's clamps, position trapezoidal.
        air_before = np.empty((m, 3))
        air_before[:, 0] = v * cg * cc
        air_before[:, 1] = v * cg * sc
        air_before[:, 2] = v * sg
        x[:, 3:] += ts * (u / D)
        x[:, 3] = np.minimum(np.maximum(x[:, 3], lim.v_min_mps), lim.v_max_mps)
        x[:, 5] = np.minimum(np.maximum(x[:, 5], -lim.gamma_max_rad), lim.gamma_max_rad)
        cos_sc = np.cos(x[:, 4:6])
        sin_sc = np.sin(x[:, 4:6])
        v = x[:, 3]
        cg = cos_sc[:, 1]
        air_after = np.empty((m, 3))
        air_after[:, 0] = v * cg * cos_sc[:, 0]
        air_after[:, 1] = v * cg * sin_sc[:, 0]
        air_after[:, 2] = v * sin_sc[:, 1]
        x[:, :3] += ts * (0.5 * (air_before + air_after) + prediction.own_wind)
        u_prev = u
    return Rollout(cost=cost, inputs_mps2=inputs)
