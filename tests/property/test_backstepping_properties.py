"""Properties of the backstepping law (docs/model.md section 6; paper Theorem 1, eqs. 13-31):
the inverse-free law equals the matrix formula, and the Lyapunov derivative on the linearised
error model is -k1 |e1|^2 - k2 |delta2|^2.

Moved from tests/unit/test_backstepping.py (tests/README.md: property tests)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.backstepping import V_MIN, law, matrix_law
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from strategies import heading

from agents.backstepping import closed_loop_matrix
from agents.error_model import continuous_error_model, jacobian

vec3 = arrays(np.float64, 3, elements=st.floats(-10.0, 10.0))
vec6 = arrays(np.float64, 6, elements=st.floats(-10.0, 10.0))
gain = st.floats(0.01, 20.0)


@settings(max_examples=300, deadline=None)
@given(
    e=vec6,
    v=st.floats(0.0, 30.0),
    chi=heading,
    gamma=st.floats(-1.2, 1.2),
    k1=gain,
    k2=gain,
    rate=vec3,
    dw=vec3,
    dw_dot=vec3,
)
def test_law_equals_matrix_formula(
    e: np.ndarray,
    v: float,
    chi: float,
    gamma: float,
    k1: float,
    k2: float,
    rate: np.ndarray,
    dw: np.ndarray,
    dw_dot: np.ndarray,
) -> None:
    s = np.array([v, chi, gamma])  # v below v_min exercises the clamp
    expected = matrix_law(e, s, k1, k2, rate, dw, dw_dot, V_MIN)
    got = law(e, s, k1, k2, rate, dw, dw_dot)
    scale = 1.0 + float(np.max(np.abs(expected)))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * scale)


def _linear_error_rate(
    e: np.ndarray, s: np.ndarray, u: np.ndarray, dw: np.ndarray, rate: np.ndarray
) -> np.ndarray:
    A, B, H, E = continuous_error_model(s)
    result: np.ndarray = A @ e + B @ u + H @ dw + E @ rate
    return result


@settings(max_examples=200, deadline=None)
@given(
    e=vec6,
    v=st.floats(V_MIN, 30.0),
    chi=heading,
    gamma=st.floats(-1.2, 1.2),
    k1=gain,
    k2=gain,
    rate=vec3,
    dw=vec3,
)
def test_lyapunov_derivative_on_linearised_model(
    e: np.ndarray,
    v: float,
    chi: float,
    gamma: float,
    k1: float,
    k2: float,
    rate: np.ndarray,
    dw: np.ndarray,
) -> None:
    """V = |e1|^2/2 + |delta2|^2/2 decays as -k1 |e1|^2 - k2 |delta2|^2 (J frozen, dw constant)."""
    s = np.array([v, chi, gamma])
    J = jacobian(s)
    J_inv = np.linalg.inv(J)
    u = law(e, s, k1, k2, rate, dw, np.zeros(3))

    def delta2(x: np.ndarray) -> np.ndarray:
        d: np.ndarray = x[3:] - J_inv @ (-k1 * x[:3] - dw)
        return d

    def lyapunov(x: np.ndarray) -> float:
        return 0.5 * float(x[:3] @ x[:3]) + 0.5 * float(delta2(x) @ delta2(x))

    e_dot = _linear_error_rate(e, s, u, dw, rate)
    # V is quadratic in e, so the central difference along e_dot is exact up to rounding.
    h = 1e-3
    v_dot = (lyapunov(e + h * e_dot) - lyapunov(e - h * e_dot)) / (2.0 * h)
    d2 = delta2(e)
    expected = -k1 * float(e[:3] @ e[:3]) - k2 * float(d2 @ d2)
    scale = 1.0 + abs(expected) + float(e_dot @ e_dot)
    assert v_dot == pytest.approx(expected, abs=1e-7 * scale)
    # The same closed loop in (e1, delta2) is eq. 28's matrix.
    x = np.concatenate([e[:3], d2])
    x_dot = np.concatenate([e_dot[:3], e_dot[3:] + k1 * J_inv @ e_dot[:3]])
    np.testing.assert_allclose(
        x_dot, closed_loop_matrix(J, k1, k2) @ x, atol=1e-8 * (1.0 + np.abs(x_dot).max())
    )
