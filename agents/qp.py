"""The optimal baseline: eq. 12 on the linearised, condensed error model, solved exactly.

The error model of eq. 10, discretised at the UAV's own state (agents/error_model.py), is
condensed over the horizon: e_j(l) = F_l e_j(0) + G_l U + S_l c_j with U = [u(0); ...; u(N-1)]
and c_j = Hd dw_j + Ed s_ref_dot_j. The cost is then the quadratic 1/2 U'HU + f'U + const; the
input amplitude and rate bounds of U_i are hard constraints, the speed and pitch bounds of X_i
soft ones (they can be infeasible after a disturbance). DAQP, a dual active-set solver written
for MPC, returns the exact optimum.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np

from agents.error_model import discretise
from agents.interface import ControlResult
from agents.prediction import CostWeights, TrackingProblem
from swarm.core.frames import FloatArray, wrap_angle

_HARD = 0
_SOFT = 8


@dataclass(frozen=True)
class CondensedQp:
    """min 1/2 U'HU + f'U + constant  s.t.  lower <= [U; A U] <= upper (``soft`` rows may yield)."""

    H: FloatArray
    f: FloatArray
    constant: float
    A: FloatArray
    lower: FloatArray
    upper: FloatArray
    sense: np.ndarray

    def cost(self, U: FloatArray) -> float:
        """The eq. 12 cost of an input sequence U (3N,) on the linearised model."""
        return float(0.5 * U @ self.H @ U + self.f @ U + self.constant)


def condense(problem: TrackingProblem, weights: CostWeights, horizon: int) -> CondensedQp:
    """Build the condensed QP of eq. 12 at the own state (J, B21 frozen over the horizon)."""
    lim = problem.limits
    own = problem.own_state.copy()
    own[0] = max(own[0], lim.v_min_mps)
    model = discretise(own, problem.ts_s)
    n_u = 3 * horizon
    F = np.empty((horizon + 1, 6, 6))
    G = np.zeros((horizon + 1, 6, n_u))
    S = np.zeros((horizon + 1, 6, 6))
    F[0] = np.eye(6)
    for step in range(horizon):
        F[step + 1] = model.Ad @ F[step]
        G[step + 1] = model.Ad @ G[step]
        G[step + 1][:, 3 * step : 3 * step + 3] += model.Bd
        S[step + 1] = model.Ad @ S[step] + np.eye(6)
    e0 = np.concatenate(
        [problem.ref_pos_m - problem.own_pos_m, problem.ref_state - problem.own_state], axis=1
    )
    e0[:, 4] = wrap_angle(e0[:, 4])
    dw = problem.ref_wind_mps - problem.own_wind_mps
    c = dw @ model.Hd.T + problem.ref_state_rate @ model.Ed.T  # (n, 6)
    n_refs = e0.shape[0]
    free = np.einsum("lab,nb->lna", F, e0) + np.einsum("lab,nb->lna", S, c)  # (N+1, n, 6)
    W = np.array([weights.p_diag] * horizon + [weights.g_diag])  # (N+1, 6)

    H = np.zeros((n_u, n_u))
    f = np.zeros(n_u)
    constant = float(np.einsum("lna,la,lna->", free, W, free))
    for step in range(1, horizon + 1):
        Gw = G[step].T * W[step]
        H += 2.0 * n_refs * Gw @ G[step]
        f += 2.0 * Gw @ free[step].sum(axis=0)
    R = np.tile(weights.r_diag, horizon)
    # u_j over the horizon as (n, 3N), matching U = [u(0); ...; u(N-1)].
    u_ref = problem.reference_inputs(horizon).transpose(1, 0, 2).reshape(n_refs, 3 * horizon)
    H += 2.0 * n_refs * np.diag(R)
    f -= 2.0 * (R * u_ref.sum(axis=0))
    constant += float(np.sum(R * u_ref * u_ref))
    # Input differences: D U = [u0; u1 - u0; ...]; Q on the internal ones (l >= 1).
    D = np.eye(n_u) - np.eye(n_u, k=-3)
    Qd = np.concatenate([np.zeros(3), np.tile(weights.q_diag, horizon - 1)])
    H += 2.0 * D.T @ (Qd[:, None] * D)

    # Constraints: simple bounds on U, rate rows D U, soft speed and pitch rows.
    a_max = np.tile(lim.a_max_mps2, horizon)
    da = np.tile(lim.da_max_mps2, horizon)
    rate_offset = np.concatenate([problem.u_prev_mps2, np.zeros(n_u - 3)])
    lower_tri = np.tril(np.ones((horizon, horizon)))
    speed_rows = np.zeros((horizon, n_u))
    pitch_rows = np.zeros((horizon, n_u))
    speed_rows[:, 0::3] = problem.ts_s * lower_tri
    pitch_rows[:, 2::3] = problem.ts_s / own[0] * lower_tri
    A = np.vstack([D, speed_rows, pitch_rows])
    v0, g0 = problem.own_state[0], problem.own_state[2]
    upper = np.concatenate(
        [
            a_max,
            rate_offset + da,
            np.full(horizon, lim.v_max_mps - v0),
            np.full(horizon, lim.gamma_max_rad - g0),
        ]
    )
    lower = np.concatenate(
        [
            -a_max,
            rate_offset - da,
            np.full(horizon, lim.v_min_mps - v0),
            np.full(horizon, -lim.gamma_max_rad - g0),
        ]
    )
    sense = np.concatenate([np.full(2 * n_u, _HARD), np.full(2 * horizon, _SOFT)]).astype(np.int32)
    return CondensedQp(
        H=0.5 * (H + H.T), f=f, constant=constant, A=A, lower=lower, upper=upper, sense=sense
    )


class QpError(RuntimeError):
    """The QP solver did not return an optimum."""


def solve_condensed(qp: CondensedQp) -> FloatArray:
    """The exact minimiser of the condensed QP (3N,)."""
    x, _fval, exitflag, _info = daqp.solve(
        qp.H, qp.f, qp.A, qp.upper.copy(), qp.lower.copy(), qp.sense.copy()
    )
    if exitflag < 1:
        raise QpError(f"DAQP exit flag {exitflag}")
    result: FloatArray = np.asarray(x, dtype=np.float64)
    return result


class QpController:
    """eq. 12 on the linearised condensed model, solved exactly by DAQP."""

    name = "qp"

    def __init__(self, *, horizon: int, weights: CostWeights) -> None:
        self._horizon = horizon
        self._weights = weights

    def solve(self, problem: TrackingProblem) -> ControlResult:
        qp = condense(problem, self._weights, self._horizon)
        U = solve_condensed(qp)
        plan = U.reshape(self._horizon, 3)
        return ControlResult(
            u_mps2=plan[0].copy(),
            cost=qp.cost(U),
            gains=np.zeros((0, 2)),
            plan_mps2=plan,
        )
