"""Algorithm I: the backstepping formation law (docs/model.md §6; paper Theorem 1, eqs. 13-31).

With e1 = p_ref - p, e2 = s_ref - s and gains k1, k2 > 0, the virtual control
e2d = J^-1 (-k1 e1 - dw) and delta2 = e2 - e2d, the law

    u = B21^-1 [ s_ref_dot + (k1 + k2) e2 + J^T e1 + k1 k2 J^-1 e1 + J^-1 ((k1 + k2) dw + dw_dot) ]

gives V_dot = -k1 |e1|^2 - k2 |delta2|^2 for V = |e1|^2/2 + |delta2|^2/2 on the linearised model,
with closed-loop matrix [[-k1 I, J], [-J^T, -k2 I]] in (e1, delta2) (eq. 28). J and B21 are
evaluated at the UAV's own state with v clamped to v_min (evaluating them at the reference state
diverged from the paper's starts). Because J = C_VI D with D = diag(1, v cg, v), the law needs no
matrix inverse: with q = C_VI^T e1,

    u = D s_ref_dot + (k1+k2) D e2 + D^2 q + k1 k2 q + C_VI^T ((k1+k2) dw + dw_dot)

(products with D elementwise).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from swarm.core.frames import FloatArray


def backstepping_input(
    error: FloatArray,
    own_state: FloatArray,
    *,
    k1: ArrayLike,
    k2: ArrayLike,
    ref_state_rate: FloatArray,
    wind_difference_mps: FloatArray,
    wind_difference_rate_mps2: FloatArray,
    v_min_mps: float,
) -> FloatArray:
    """Unsaturated input u (eq. 25 with the ideal reference of eq. 31), shape (..., 3), m/s^2.

    error: e = x_ref - x, (..., 6); own_state: [v, chi, gamma], (..., 3); k1, k2 broadcast
    against the leading dimensions; ref_state_rate: s_ref_dot (..., 3); wind_difference_mps:
    dw = w_ref - w (..., 3) (0 for a neighbour in uniform wind, -w_hat for the virtual
    navigator); wind_difference_rate_mps2: dw_dot (..., 3).
    """
    e = np.asarray(error, dtype=np.float64)
    s = np.asarray(own_state, dtype=np.float64)
    v = np.maximum(s[..., 0], v_min_mps)
    chi, gamma = s[..., 1], s[..., 2]
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    a = np.asarray(k1, dtype=np.float64) + np.asarray(k2, dtype=np.float64)
    b = np.asarray(k1, dtype=np.float64) * np.asarray(k2, dtype=np.float64)

    def to_velocity_frame(
        x: FloatArray, y: FloatArray, z: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        # C_VI^T [x, y, z]; the columns of C_VI are dir, [-sc, cc, 0], [-sg cc, -sg sc, cg].
        horizontal = cc * x + sc * y
        return cg * horizontal + sg * z, cc * y - sc * x, cg * z - sg * horizontal

    q0, q1, q2 = to_velocity_frame(e[..., 0], e[..., 1], e[..., 2])
    dw = np.asarray(wind_difference_mps, dtype=np.float64)
    dwd = np.asarray(wind_difference_rate_mps2, dtype=np.float64)
    w0, w1, w2 = to_velocity_frame(
        a * dw[..., 0] + dwd[..., 0], a * dw[..., 1] + dwd[..., 1], a * dw[..., 2] + dwd[..., 2]
    )
    rate = np.asarray(ref_state_rate, dtype=np.float64)
    d1 = v * cg
    u0 = rate[..., 0] + a * e[..., 3] + q0 + b * q0 + w0
    u1 = d1 * rate[..., 1] + a * d1 * e[..., 4] + d1 * d1 * q1 + b * q1 + w1
    u2 = v * rate[..., 2] + a * v * e[..., 5] + v * v * q2 + b * q2 + w2
    return np.stack([u0, u1, u2], axis=-1)


def closed_loop_matrix(jacobian: FloatArray, k1: float, k2: float) -> FloatArray:
    """The (e1, delta2) closed-loop matrix [[-k1 I, J], [-J^T, -k2 I]] of eq. 28, (6, 6).

    Its symmetric part is diag(-k1 I, -k2 I), so every eigenvalue has real part in
    [-max(k1, k2), -min(k1, k2)] for k1, k2 > 0 (a sharper reason than eq. 30's).
    """
    J = np.asarray(jacobian, dtype=np.float64)
    M = np.zeros((6, 6))
    M[:3, :3] = -k1 * np.eye(3)
    M[:3, 3:] = J
    M[3:, :3] = -J.T
    M[3:, 3:] = -k2 * np.eye(3)
    return M
