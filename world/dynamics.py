"""Point-mass fixed-wing plant, vectorised over N UAVs (MODEL.md section 2).

State ``x``: shape (N, 6), columns [x m, y m, z m, v m/s, chi rad, gamma rad]; position in the
inertial ENU frame (z up), v the airspeed, chi the heading, gamma the flight-path angle.
Input ``u``: shape (N, 3), [a_x, a_y, a_z] m/s^2 in each UAV's velocity frame.
Wind: shape (N, 3), m/s, inertial; it moves the position only (paper Assumption 2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from swarm.config import VehicleConfig
from swarm.frames import wrap_angle

if TYPE_CHECKING:  # world.wind pulls in scipy.signal; the plant and sensors need only numpy
    from world.wind import WindField

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PlantLimits:
    """State set X_i and input set U_i (MODEL.md section 2; paper section III.B)."""

    v_min_mps: float
    """Minimum airspeed, m/s (> 0: the model is singular at v = 0)."""
    v_max_mps: float
    gamma_max_rad: float
    """Bound on |gamma|, rad (< pi/2)."""
    a_max_mps2: FloatArray
    """Bound on |a_x|, |a_y|, |a_z|, velocity frame, m/s^2, shape (3,)."""
    da_max_mps2: FloatArray
    """Bound on the change of each input component between two calls of
    :func:`saturate_input` (one control period), m/s^2, shape (3,)."""

    @classmethod
    def from_config(cls, v: VehicleConfig) -> PlantLimits:
        if not 0.0 < v.v_min_mps <= v.v_max_mps:
            raise ValueError("need 0 < v_min_mps <= v_max_mps")
        if not 0.0 <= v.gamma_max_rad < np.pi / 2:
            raise ValueError("need 0 <= gamma_max_rad < pi/2")
        a_max = np.array(v.a_max_mps2, dtype=np.float64)
        da_max = np.array(v.da_max_mps2, dtype=np.float64)
        if np.any(a_max < 0.0) or np.any(da_max < 0.0):
            raise ValueError("input bounds must be >= 0")
        return cls(
            v_min_mps=float(v.v_min_mps),
            v_max_mps=float(v.v_max_mps),
            gamma_max_rad=float(v.gamma_max_rad),
            a_max_mps2=a_max,
            da_max_mps2=da_max,
        )


def air_velocity(x: FloatArray) -> FloatArray:
    """Air velocity v [cg cc, cg sc, sg], inertial, m/s, shape (N, 3) from x (N, 6)."""
    v, chi, gamma = x[:, 3], x[:, 4], x[:, 5]
    vcg = v * np.cos(gamma)
    return np.stack([vcg * np.cos(chi), vcg * np.sin(chi), v * np.sin(gamma)], axis=-1)


def ground_velocity(x: FloatArray, wind_mps: FloatArray) -> FloatArray:
    """Ground velocity = air velocity + wind, inertial, m/s, shape (N, 3)."""
    return air_velocity(x) + wind_mps


def state_derivative(x: FloatArray, u: FloatArray, wind_mps: FloatArray) -> FloatArray:
    """dx/dt of the plant, shape (N, 6) (MODEL.md section 2).

    p_dot = v [cg cc, cg sc, sg] + w,  v_dot = a_x,  chi_dot = a_y / (v cg),  gamma_dot = a_z / v.

    The paper's eq. 3 has typos (seven rows printed for six states, z-down position row,
    chi_dot without cos(gamma), gamma_dot = -a_y / v); this is the z-up form of MODEL.md, which
    follows from the paper's Coriolis equation (eq. 2) for a velocity frame without roll.
    """
    out = np.empty((6, x.shape[0]), dtype=np.float64)
    _derivative_rows(np.ascontiguousarray(x.T), np.ascontiguousarray(u.T), wind_mps.T, out)
    return np.ascontiguousarray(out.T)


def _derivative_rows(
    xt: FloatArray, ut: FloatArray, wt: NDArray[np.float64], out: FloatArray
) -> None:
    """:func:`state_derivative` on transposed (row-per-variable) arrays, written into ``out``.

    xt (6, N), ut (3, N), wt (3, N) (may be a broadcast view), out (6, N). One cos and one sin
    call cover both angles.
    """
    c = np.cos(xt[4:6])  # rows: cos chi, cos gamma
    s = np.sin(xt[4:6])
    v = xt[3]
    vcg = v * c[1]
    np.multiply(vcg, c[0], out=out[0])
    np.multiply(vcg, s[0], out=out[1])
    np.multiply(v, s[1], out=out[2])
    out[0:3] += wt
    out[3] = ut[0]
    np.divide(ut[1], vcg, out=out[4])
    np.divide(ut[2], v, out=out[5])


def saturate_input(u_cmd: FloatArray, u_prev: FloatArray, limits: PlantLimits) -> FloatArray:
    """Project a commanded input onto U_i, shape (N, 3), m/s^2 (paper section III.B).

    The result satisfies |a_k| <= a_max_k and |a_k - a_prev_k| <= da_max_k, componentwise.
    It is the clip of ``u_cmd`` to the rate window about ``u_prev`` followed by the clip to the
    amplitude box; when the two sets intersect this is the clip to their intersection. When
    ``u_prev`` lies further than da_max outside the box (the sets are disjoint), the box wins.
    """
    rate_clipped = np.clip(u_cmd, u_prev - limits.da_max_mps2, u_prev + limits.da_max_mps2)
    return np.clip(rate_clipped, -limits.a_max_mps2, limits.a_max_mps2)


def step_rk4(
    x: FloatArray,
    u: FloatArray,
    *,
    t_s: float,
    dt_s: float,
    substeps: int,
    wind: WindField,
    limits: PlantLimits,
) -> FloatArray:
    """Advance the plant from t_s to t_s + dt_s, shape (N, 6) -> (N, 6).

    The input ``u`` (N, 3) is held constant over dt_s (zero-order hold; saturate it first with
    :func:`saturate_input`). Each of the ``substeps`` classic RK4 sub-steps evaluates the wind at
    the stage times and stage positions, and is followed by the state projection: v clamped to
    [v_min, v_max], gamma to [-gamma_max, gamma_max], chi wrapped to (-pi, pi].

    Internally the state is kept transposed, (6, N), so that every variable is one contiguous
    row; the buffers are allocated once per call.
    """
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    if not dt_s > 0.0:
        raise ValueError("dt_s must be > 0")
    n = x.shape[0]
    h = dt_s / substeps
    xt = np.array(x.T, dtype=np.float64, order="C")
    ut = np.ascontiguousarray(u.T, dtype=np.float64)
    k1, k2, k3, k4, stage = (np.empty((6, n)) for _ in range(5))

    def deriv(state: FloatArray, t: float, out: FloatArray) -> None:
        w = wind.velocity(t, state[0:3].T)
        _derivative_rows(state, ut, w.T, out)

    for j in range(substeps):
        t0 = t_s + j * h
        deriv(xt, t0, k1)
        np.multiply(k1, 0.5 * h, out=stage)
        stage += xt
        deriv(stage, t0 + 0.5 * h, k2)
        np.multiply(k2, 0.5 * h, out=stage)
        stage += xt
        deriv(stage, t0 + 0.5 * h, k3)
        np.multiply(k3, h, out=stage)
        stage += xt
        deriv(stage, t0 + h, k4)
        # x += h/6 (k1 + 2 k2 + 2 k3 + k4), reusing k2 as the accumulator
        k2 += k3
        k2 *= 2.0
        k2 += k1
        k2 += k4
        k2 *= h / 6.0
        xt += k2
        np.clip(xt[3], limits.v_min_mps, limits.v_max_mps, out=xt[3])
        np.clip(xt[5], -limits.gamma_max_rad, limits.gamma_max_rad, out=xt[5])
        xt[4] = wrap_angle(xt[4])
    return np.ascontiguousarray(xt.T)
