"""Random QP problems, eq. 12 by direct simulation and the constraint checks, shared by
tests/unit/test_qp.py and tests/property/test_qp_properties.py (docs/model.md section 8)."""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.optimize

from agents.prediction import CostWeights, InputLimits, TrackingProblem
from agents.qp import CondensedQp
from helpers.prediction import TS, N
from swarm.core.frames import wrap_angle


def random_problem(
    rng: np.random.Generator, n_refs: int, *, limits: InputLimits | None = None, spread: float = 5.0
) -> TrackingProblem:
    if limits is None:
        limits = InputLimits(
            a_max_mps2=rng.uniform(0.5, 6.0, 3),
            da_max_mps2=rng.uniform(0.2, 6.0, 3),
            v_min_mps=1.0,
            v_max_mps=20.0,
            gamma_max_rad=0.6,
        )
    own_pos = rng.normal(0.0, 5.0, 3)
    own_state = np.array(
        [rng.uniform(1.0, 20.0), rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5)]
    )
    return TrackingProblem(
        own_pos_m=own_pos,
        own_state=own_state,
        u_prev_mps2=rng.uniform(-1.0, 1.0, 3) * np.minimum(limits.a_max_mps2, 1e3),
        ref_pos_m=own_pos + rng.normal(0.0, spread, (n_refs, 3)),
        ref_state=own_state
        + rng.normal(0.0, 1.0, (n_refs, 3)) * np.array([spread, spread, 0.05 * spread]),
        ref_state_rate=rng.normal(0.0, 1.0, (n_refs, 3)) * [0.5, 0.3, 0.05],
        ref_wind_mps=rng.normal(0.0, 1.0, (n_refs, 3)),
        ref_input_mps2=rng.normal(0.0, 1.0, (n_refs, 3)),
        own_wind_mps=rng.normal(0.0, 1.0, 3),
        wind_difference_rate_mps2=rng.normal(0.0, 0.3, 3),
        ts_s=TS,
        limits=limits,
    )


def direct_cost(problem: TrackingProblem, weights: CostWeights, U: np.ndarray) -> float:
    """Eq. 12 by simulating e(l+1) = Ad e + Bd u + Hd dw + Ed s_ref_dot per reference."""
    s = problem.own_state.copy()
    s[0] = max(s[0], problem.limits.v_min_mps)
    v, chi, gamma = s
    cc, sc, cg, sg = math.cos(chi), math.sin(chi), math.cos(gamma), math.sin(gamma)
    J = np.array(
        [
            [cg * cc, -v * cg * sc, -v * sg * cc],
            [cg * sc, v * cg * cc, -v * sg * sc],
            [sg, 0.0, v * cg],
        ]
    )
    M = np.zeros((15, 15))
    M[:3, 3:6] = J
    M[3:6, 6:9] = -np.diag([1.0, 1.0 / (v * cg), 1.0 / v])
    M[:3, 9:12] = np.eye(3)
    M[3:6, 12:15] = np.eye(3)
    Phi = scipy.linalg.expm(M * problem.ts_s)
    Ad, Bd, Hd, Ed = Phi[:6, :6], Phi[:6, 6:9], Phi[:6, 9:12], Phi[:6, 12:15]
    u = U.reshape(-1, 3)
    horizon = u.shape[0]
    P, G = np.diag(weights.p_diag), np.diag(weights.g_diag)
    Q, R = np.diag(weights.q_diag), np.diag(weights.r_diag)
    cost = 0.0
    for j in range(problem.ref_pos_m.shape[0]):
        e = np.concatenate(
            [problem.ref_pos_m[j] - problem.own_pos_m, problem.ref_state[j] - problem.own_state]
        )
        e[4] = float(wrap_angle(e[4]))
        forcing = (
            Hd @ (problem.ref_wind_mps[j] - problem.own_wind_mps) + Ed @ problem.ref_state_rate[j]
        )
        for step in range(horizon):
            du = u[step] - problem.ref_input_mps2[j]
            cost += float(e @ P @ e + du @ R @ du)
            e = Ad @ e + Bd @ u[step] + forcing
        cost += float(e @ G @ e)
    for step in range(1, horizon):
        d = u[step] - u[step - 1]
        cost += float(d @ Q @ d)
    return cost


def satisfies_rows(qp: CondensedQp, U: np.ndarray, tol: float) -> bool:
    n_u = U.shape[0]
    z = np.concatenate([U, qp.A @ U])
    lower = qp.lower[: n_u + qp.A.shape[0]]
    upper = qp.upper[: n_u + qp.A.shape[0]]
    return bool(np.all(z >= lower - tol) and np.all(z <= upper + tol))


def assert_input_constraints(problem: TrackingProblem, U: np.ndarray, tol: float = 1e-8) -> None:
    lim = problem.limits
    u = U.reshape(N, 3)
    assert np.all(np.abs(u) <= lim.a_max_mps2 + tol)
    previous = np.vstack([problem.u_prev_mps2, u[:-1]])
    assert np.all(np.abs(u - previous) <= lim.da_max_mps2 + tol)
