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

(products with D elementwise). The printed eq. 31, Algorithm I of the paper's section IV ("only
equation (31) is used as an input"), is eq. 25 with the ideal reference e_1d = 0, e_2d = 0
substituted, which drops the virtual control's k1 k2 J^-1 e1 and (k1 + k2) J^-1 dw
(docs/model.md sections 6 and 12.18):

    u = B21^-1 [ s_ref_dot + (k1 + k2) e2 + J^T e1 + J^-1 dw_dot ]
      = D s_ref_dot + (k1+k2) D e2 + D^2 q + C_VI^T dw_dot

``controller.backstepping.law`` picks it ("eq31") or eq. 25 ("eq25", the default and the
stronger baseline). :func:`backstepping_law` is the one definition of both laws, a
compiled scalar function; :func:`backstepping_input` maps it over a batch and the DMPC's rollout
(agents/prediction.py) calls it (docs/decisions.md, "The backstepping law once").
"""

from __future__ import annotations

from typing import Literal

import numba
import numpy as np
from numpy.typing import ArrayLike

from swarm.core.frames import FloatArray

BacksteppingLaw = Literal["eq25", "eq31"]
"""The two laws of Algorithm I (``controller.backstepping.law``, docs/model.md section 6)."""


def is_eq31(law: BacksteppingLaw) -> bool:
    """True for the printed eq. 31, False for eq. 25; a clear error for anything else."""
    if law not in ("eq25", "eq31"):
        raise ValueError(f"backstepping law: 'eq25' or 'eq31', got {law!r}")
    return law == "eq31"


@numba.njit(cache=True, nogil=True)
def to_velocity_frame(
    cc: float, sc: float, cg: float, sg: float, x: float, y: float, z: float
) -> tuple[float, float, float]:
    """C_VI^T [x, y, z] with cc, sc = cos, sin chi and cg, sg = cos, sin gamma (docs/model.md §1).

    The columns of C_VI (swarm.core.frames.velocity_to_inertial) are the air-velocity direction
    [cg cc, cg sc, sg], [-sc, cc, 0] and [-sg cc, -sg sc, cg]; this is their dot products.
    """
    horizontal = cc * x + sc * y
    return cg * horizontal + sg * z, cc * y - sc * x, cg * z - sg * horizontal


@numba.njit(cache=True, nogil=True)
def backstepping_law(
    error: FloatArray,
    v_mps: float,
    chi_rad: float,
    gamma_rad: float,
    gain_sum: float,
    gain_product: float,
    ref_state_rate: FloatArray,
    wind_difference_mps: FloatArray,
    wind_difference_rate_mps2: FloatArray,
    v_min_mps: float,
    literal_eq31: bool,
    u_out: FloatArray,
) -> None:
    """The law of eq. 25, or the printed eq. 31 (``literal_eq31``), for one UAV, into ``u_out``.

    The one definition of the law: :func:`backstepping_input` maps it over a batch and the
    DMPC's compiled rollout (agents/prediction.py, ``rollout_kernel``) calls it at every
    predicted state (numba compiles the call into the caller). ``error``: e = x_ref - x (6,);
    the own state [v, chi, gamma] with v clamped to ``v_min_mps``; ``gain_sum`` = k1 + k2,
    ``gain_product`` = k1 k2; ``ref_state_rate`` s_ref_dot, ``wind_difference_mps`` dw,
    ``wind_difference_rate_mps2`` dw_dot (3,); ``literal_eq31``: False for eq. 25, True for
    the printed eq. 31 (the module docstring); ``u_out`` (3,), m/s^2, unsaturated.

    With D = diag(1, v cg, v) (J = C_VI D, B21 = D^-1: the error model of eqs. 19-24,
    agents/error_model.py), q = C_VI^T e1 and the wind term t = C_VI^T (c dw + dw_dot):
    u = D (s_ref_dot + a e2) + (D^2 + b) q + t, a = k1 + k2, with b = k1 k2 and c = a for
    eq. 25 (the module docstring) and b = c = 0 for eq. 31 (docs/model.md section 6).
    """
    v = max(v_mps, v_min_mps)
    cc, sc = np.cos(chi_rad), np.sin(chi_rad)
    cg, sg = np.cos(gamma_rad), np.sin(gamma_rad)
    a = gain_sum
    b = 0.0 if literal_eq31 else gain_product
    c = 0.0 if literal_eq31 else gain_sum
    dw, dwd = wind_difference_mps, wind_difference_rate_mps2
    q0, q1, q2 = to_velocity_frame(cc, sc, cg, sg, error[0], error[1], error[2])
    t0, t1, t2 = to_velocity_frame(
        cc, sc, cg, sg, c * dw[0] + dwd[0], c * dw[1] + dwd[1], c * dw[2] + dwd[2]
    )
    rate = ref_state_rate
    d1 = v * cg
    u_out[0] = (rate[0] + a * error[3]) + (1.0 + b) * q0 + t0
    u_out[1] = d1 * (rate[1] + a * error[4]) + (d1 * d1 + b) * q1 + t1
    u_out[2] = v * (rate[2] + a * error[5]) + (v * v + b) * q2 + t2


@numba.njit(cache=True, nogil=True)
def _law_each_row(
    error: FloatArray,
    own_state: FloatArray,
    gain_sum: FloatArray,
    gain_product: FloatArray,
    ref_state_rate: FloatArray,
    wind_difference: FloatArray,
    wind_difference_rate: FloatArray,
    v_min_mps: float,
    literal_eq31: bool,
    u_out: FloatArray,
) -> None:
    """:func:`backstepping_law` for each row i of the (m, .) arguments into ``u_out`` (m, 3)."""
    for i in range(u_out.shape[0]):
        backstepping_law(
            error[i],
            own_state[i, 0],
            own_state[i, 1],
            own_state[i, 2],
            gain_sum[i],
            gain_product[i],
            ref_state_rate[i],
            wind_difference[i],
            wind_difference_rate[i],
            v_min_mps,
            literal_eq31,
            u_out[i],
        )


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
    law: BacksteppingLaw = "eq25",
) -> FloatArray:
    """Unsaturated input u of eq. 25 (``law = "eq25"``) or the printed eq. 31 (``"eq31"``),
    shape (..., 3), m/s^2.

    error: e = x_ref - x, (..., 6); own_state: [v, chi, gamma], (..., 3); k1, k2 broadcast
    against the leading dimensions; ref_state_rate: s_ref_dot (..., 3); wind_difference_mps:
    dw = w_ref - w (..., 3) (0 for a neighbour in uniform wind, -w_hat for the virtual
    navigator); wind_difference_rate_mps2: dw_dot (..., 3). Each element is
    :func:`backstepping_law`, the same compiled code the DMPC's rollout runs.
    """
    e = np.asarray(error, dtype=np.float64)
    s = np.asarray(own_state, dtype=np.float64)
    gain_sum = np.asarray(k1, dtype=np.float64) + np.asarray(k2, dtype=np.float64)
    gain_product = np.asarray(k1, dtype=np.float64) * np.asarray(k2, dtype=np.float64)
    rate = np.asarray(ref_state_rate, dtype=np.float64)
    dw = np.asarray(wind_difference_mps, dtype=np.float64)
    dwd = np.asarray(wind_difference_rate_mps2, dtype=np.float64)
    shape = np.broadcast_shapes(
        e.shape[:-1],
        s.shape[:-1],
        gain_sum.shape,
        gain_product.shape,
        rate.shape[:-1],
        dw.shape[:-1],
        dwd.shape[:-1],
    )

    def rows(x: FloatArray, width: int | None = None) -> FloatArray:
        # A fresh C array of shape (m, width) (or (m,)): one array type for the compiled loop.
        full = (*shape, width) if width is not None else shape
        return np.array(np.broadcast_to(x, full), dtype=np.float64, order="C").reshape(
            (-1, width) if width is not None else (-1,)
        )

    u = np.empty((int(np.prod(shape, dtype=np.int64)), 3))
    _law_each_row(
        rows(e, 6),
        rows(s, 3),
        rows(gain_sum),
        rows(gain_product),
        rows(rate, 3),
        rows(dw, 3),
        rows(dwd, 3),
        float(v_min_mps),
        is_eq31(law),
        u,
    )
    return u.reshape((*shape, 3))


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
