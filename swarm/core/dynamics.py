"""Point-mass fixed-wing plant, vectorised over N UAVs (docs/model.md, section 2).

State ``x``: shape (N, 6), columns [x m, y m, z m, v m/s, chi rad, gamma rad]; position in the
inertial ENU frame (z up), v the airspeed, chi the heading, gamma the flight-path angle.
Input ``u``: shape (N, 3), [a_x, a_y, a_z] m/s^2 in each UAV's velocity frame.
Wind: shape (N, 3), m/s, inertial; it moves the position only (paper Assumption 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from swarm.core.config import VehicleConfig
from swarm.core.frames import wrap_angle
from swarm.core.wind_field import WindField, is_uniform, uniform_velocity

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PlantLimits:
    """State set X_i and input set U_i (docs/model.md, section 2; paper section III.B)."""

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
    """dx/dt of the plant, shape (N, 6) (docs/model.md, section 2).

    p_dot = v [cg cc, cg sc, sg] + w,  v_dot = a_x,  chi_dot = a_y / (v cg),  gamma_dot = a_z / v.

    The paper's eq. 3 has typos (seven rows printed for six states, z-down position row,
    chi_dot without cos(gamma), gamma_dot = -a_y / v); docs/model.md §2 is the z-up form, which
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

    A wind uniform in space (every model of world/wind.py) depends on the stage times only: it
    is evaluated once per stage time and the integration runs in one compiled call
    (:func:`_rk4_kernel`), which repeats :func:`step_rk4_numpy` operation for operation and
    gives the same states to the last bit (tests/unit/test_dynamics.py). Any other wind field takes
    :func:`step_rk4_numpy`.
    """
    if not is_uniform(wind):
        return step_rk4_numpy(x, u, t_s=t_s, dt_s=dt_s, substeps=substeps, wind=wind, limits=limits)
    if substeps < 1:
        raise ValueError("substeps must be >= 1")
    if not dt_s > 0.0:
        raise ValueError("dt_s must be > 0")
    h = dt_s / substeps
    winds = np.empty((substeps, 3, 3))
    for j in range(substeps):
        t0 = t_s + j * h  # the stage times exactly as step_rk4_numpy computes them
        winds[j, 0] = uniform_velocity(wind, t0)
        winds[j, 1] = uniform_velocity(wind, t0 + 0.5 * h)
        winds[j, 2] = uniform_velocity(wind, t0 + h)
    out = np.empty((x.shape[0], 6))
    _rk4_kernel(
        np.ascontiguousarray(x, dtype=np.float64),
        np.ascontiguousarray(u, dtype=np.float64),
        winds,
        h,
        limits.v_min_mps,
        limits.v_max_mps,
        limits.gamma_max_rad,
        out,
    )
    return out


_PI = math.pi
_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, nogil=True)
def _clip(a: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    """numpy's clip of one float: max, then min, a NaN passing through."""
    if not math.isnan(a):
        a = a if a > lo else lo
    if not math.isnan(a):
        a = a if a < hi else hi
    return a


@numba.njit(cache=True, nogil=True)
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    """swarm.core.frames.wrap_angle of one float: pi - mod(pi - a, 2 pi), numpy's float mod."""
    b = _PI - a
    m: float = np.fmod(b, _TWO_PI)
    if m != 0.0:
        if (m < 0.0) != (_TWO_PI < 0.0):
            m += _TWO_PI
    else:
        m = math.copysign(0.0, _TWO_PI)
    return _PI - m


@numba.njit(cache=True, nogil=True)
def _rk4_kernel(
    x: FloatArray,
    u: FloatArray,
    winds: FloatArray,
    h: float,
    v_min: float,
    v_max: float,
    gamma_max: float,
    out: FloatArray,
) -> None:  # pragma: no cover - compiled
    """:func:`step_rk4_numpy` for a wind uniform in space, written into ``out`` (N, 6).

    ``winds[j, 0..2]``: the wind at t0, t0 + h/2 and t0 + h of sub-step j. Every product, sum
    and quotient is the numpy version's, in its order (the derivative of :func:`_derivative_rows`,
    the stages k * (h/2) + x, the update x + ((((k2 + k3) * 2) + k1) + k4) * (h/6)), and the
    UAVs are independent, so the states are equal to the last bit.
    """
    half = 0.5 * h
    sixth = h / 6.0
    k = np.empty((4, 6))
    st = np.empty(6)
    for i in range(x.shape[0]):
        xi = x[i].copy()
        u0, u1, u2 = u[i, 0], u[i, 1], u[i, 2]
        for j in range(winds.shape[0]):
            for stage in range(4):
                if stage == 0:
                    for c in range(6):
                        st[c] = xi[c]
                    w = winds[j, 0]
                else:
                    scale = h if stage == 3 else half
                    for c in range(6):
                        st[c] = k[stage - 1, c] * scale + xi[c]
                    w = winds[j, 2] if stage == 3 else winds[j, 1]
                c_chi = math.cos(st[4])
                c_gamma = math.cos(st[5])
                s_chi = math.sin(st[4])
                s_gamma = math.sin(st[5])
                v = st[3]
                vcg = v * c_gamma
                k[stage, 0] = vcg * c_chi + w[0]
                k[stage, 1] = vcg * s_chi + w[1]
                k[stage, 2] = v * s_gamma + w[2]
                k[stage, 3] = u0
                k[stage, 4] = u1 / vcg
                k[stage, 5] = u2 / v
            for c in range(6):
                acc = (k[1, c] + k[2, c]) * 2.0
                acc = acc + k[0, c]
                acc = acc + k[3, c]
                xi[c] = xi[c] + acc * sixth
            xi[3] = _clip(xi[3], v_min, v_max)
            xi[5] = _clip(xi[5], -gamma_max, gamma_max)
            xi[4] = _wrap(xi[4])
        for c in range(6):
            out[i, c] = xi[c]


_warmed_up = False


class _CalmAir:
    """No wind, uniform in space: what :func:`warm_up` compiles the kernel with."""

    uniform_in_space = True

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        return np.zeros((pos_m.shape[0], 3))

    def uniform_velocity(self, t_s: float) -> FloatArray:
        return np.zeros(3)


def warm_up() -> None:
    """Compile (or load from numba's cache) the integrator now, not in the first step."""
    global _warmed_up
    if _warmed_up:
        return
    limits = PlantLimits(
        v_min_mps=1.0,
        v_max_mps=2.0,
        gamma_max_rad=0.5,
        a_max_mps2=np.ones(3),
        da_max_mps2=np.ones(3),
    )
    x = np.array([[0.0, 0.0, 0.0, 1.5, 0.0, 0.0]])
    wind = _CalmAir()
    step_rk4(x, np.zeros((1, 3)), t_s=0.0, dt_s=0.1, substeps=1, wind=wind, limits=limits)
    _warmed_up = True


def step_rk4_numpy(
    x: FloatArray,
    u: FloatArray,
    *,
    t_s: float,
    dt_s: float,
    substeps: int,
    wind: WindField,
    limits: PlantLimits,
) -> FloatArray:
    """:func:`step_rk4` in numpy, the same contract, for any wind field (the reference the
    compiled kernel is tested against). Internally the state is kept
    transposed, (6, N), so that every variable is one contiguous row; the buffers are allocated
    once per call.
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
