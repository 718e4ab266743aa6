"""The formation error model (docs/model.md, section 5; paper eqs. 9-10).

Error e = x_ref - x = [e1; e2] with e1 = p_ref - p (m, inertial) and e2 = s_ref - s,
s = [v, chi, gamma]. Linearised about the UAV's own state s:

    e1_dot ~= J(s) e2 + dw
    e2_dot  = s_ref_dot - B21(s) u

J(s) = d(v [cg cc, cg sc, sg]) / d(v, chi, gamma). Its columns are the columns of C_VI scaled by
(1, v cos(gamma), v), so J = C_VI diag(1, v cg, v) and J^-1 = B21 C_VI^T with
B21 = diag(1, 1/(v cg), 1/v): both are cheap and never need a general matrix inverse.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from swarm.core.frames import FloatArray, velocity_to_inertial


def velocity_scale(state: FloatArray) -> FloatArray:
    """Diagonal of D(s) = diag(1, v cos gamma, v), shape (..., 3): J = C_VI D and B21 = D^-1.

    The one definition of both in this module; agents.backstepping.backstepping_law uses the
    same D, scalar (its docstring).
    """
    s = np.asarray(state, dtype=np.float64)
    v, gamma = s[..., 0], s[..., 2]
    return np.stack([np.ones_like(v), v * np.cos(gamma), v], axis=-1)


def jacobian(state: FloatArray) -> FloatArray:
    """J(s) of eq. 9 (the paper's A12) at s = [v, chi, gamma], shape (..., 3, 3): C_VI D."""
    s = np.asarray(state, dtype=np.float64)
    return velocity_to_inertial(s[..., 1], s[..., 2]) * velocity_scale(s)[..., None, :]


def input_gain(state: FloatArray) -> FloatArray:
    """Diagonal of B21(s) = diag(1, 1/(v cos gamma), 1/v) = D^-1, shape (..., 3)."""
    result: FloatArray = 1.0 / velocity_scale(state)
    return result


def continuous_error_model(
    state: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(A, B, H, E) of e_dot = A e + B u + H dw + E s_ref_dot at the own state s (eq. 9).

    A = [[0, J], [0, 0]], B = [[0], [-B21]], H = [[I3], [0]], E = [[0], [I3]]; shapes
    (6, 6), (6, 3), (6, 3), (6, 3). (The paper's printed A22 and B have typos; see docs/model.md.)
    """
    A = np.zeros((6, 6))
    A[:3, 3:] = jacobian(state)
    B = np.zeros((6, 3))
    B[3:, :] = -np.diag(input_gain(state))
    H = np.zeros((6, 3))
    H[:3, :] = np.eye(3)
    E = np.zeros((6, 3))
    E[3:, :] = np.eye(3)
    return A, B, H, E


@dataclass(frozen=True)
class DiscreteErrorModel:
    """e(k+1) = Ad e(k) + Bd u(k) + Hd dw + Ed s_ref_dot over one period Ts (eq. 10)."""

    Ad: FloatArray
    Bd: FloatArray
    Hd: FloatArray
    Ed: FloatArray


def discretise(state: FloatArray, ts_s: float) -> DiscreteErrorModel:
    """Exact zero-order-hold discretisation of eq. 9 at the own state (eq. 10).

    A = [[0, J], [0, 0]] is nilpotent (A^2 = 0), so e^{A t} = I + A t exactly and
    int_0^Ts e^{A t} dt = Ts I + A Ts^2 / 2. With J B21 = C_VI this gives, in closed form,

        Ad = [[I, Ts J], [0, I]]        Bd = [[-Ts^2/2 C_VI], [-Ts B21]]
        Hd = [[Ts I], [0]]              Ed = [[Ts^2/2 J], [Ts I]]

    (the same as the matrix exponential of the augmented matrix; tests check it against
    scipy.linalg.expm).
    """
    s = np.asarray(state, dtype=np.float64)
    C = velocity_to_inertial(s[1], s[2])
    J = C * velocity_scale(s)[None, :]
    eye = np.eye(3)
    Ad = np.eye(6)
    Ad[:3, 3:] = ts_s * J
    Bd = np.zeros((6, 3))
    Bd[:3, :] = -0.5 * ts_s**2 * C
    Bd[3:, :] = -ts_s * np.diag(input_gain(s))
    Hd = np.zeros((6, 3))
    Hd[:3, :] = ts_s * eye
    Ed = np.zeros((6, 3))
    Ed[:3, :] = 0.5 * ts_s**2 * J
    Ed[3:, :] = ts_s * eye
    return DiscreteErrorModel(Ad=Ad, Bd=Bd, Hd=Hd, Ed=Ed)
