"""Backstepping law (docs/model.md, section 6; paper Theorem 1, eqs. 13-31).

The inverse-free law against the matrix formula with an explicit inverse, the closed-loop
eigenvalues of eq. 28, the Lyapunov derivative on the linearised error model, and broadcasting.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from agents.backstepping import backstepping_input, closed_loop_matrix
from agents.error_model import continuous_error_model, jacobian

V_MIN = 1.0

vec3 = arrays(np.float64, 3, elements=st.floats(-10.0, 10.0))
vec6 = arrays(np.float64, 6, elements=st.floats(-10.0, 10.0))
gain = st.floats(0.01, 20.0)


def _matrix_law(
    e: np.ndarray,
    s: np.ndarray,
    k1: float,
    k2: float,
    rate: np.ndarray,
    dw: np.ndarray,
    dw_dot: np.ndarray,
    v_min: float,
) -> np.ndarray:
    """u = B21^-1 [s_ref_dot + (k1+k2) e2 + J^T e1 + k1 k2 J^-1 e1 + J^-1 ((k1+k2) dw + dw_dot)]."""
    s = np.array([max(s[0], v_min), s[1], s[2]])
    J = jacobian(s)
    J_inv = np.linalg.inv(J)
    B21 = np.diag([1.0, 1.0 / (s[0] * math.cos(s[2])), 1.0 / s[0]])
    e1, e2 = e[:3], e[3:]
    bracket = (
        rate + (k1 + k2) * e2 + J.T @ e1 + k1 * k2 * J_inv @ e1 + J_inv @ ((k1 + k2) * dw + dw_dot)
    )
    result: np.ndarray = np.linalg.inv(B21) @ bracket
    return result


def _law(
    e: np.ndarray,
    s: np.ndarray,
    k1: float | np.ndarray,
    k2: float | np.ndarray,
    rate: np.ndarray,
    dw: np.ndarray,
    dw_dot: np.ndarray,
) -> np.ndarray:
    return backstepping_input(
        e,
        s,
        k1=k1,
        k2=k2,
        ref_state_rate=rate,
        wind_difference_mps=dw,
        wind_difference_rate_mps2=dw_dot,
        v_min_mps=V_MIN,
    )


@settings(max_examples=300, deadline=None)
@given(
    e=vec6,
    v=st.floats(0.0, 30.0),
    chi=st.floats(-math.pi, math.pi),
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
    expected = _matrix_law(e, s, k1, k2, rate, dw, dw_dot, V_MIN)
    got = _law(e, s, k1, k2, rate, dw, dw_dot)
    scale = 1.0 + float(np.max(np.abs(expected)))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9 * scale)


def test_law_is_zero_on_the_reference() -> None:
    u = _law(
        np.zeros(6), np.array([6.0, 0.4, 0.1]), 0.5, 8.0, np.zeros(3), np.zeros(3), np.zeros(3)
    )
    np.testing.assert_array_equal(u, 0.0)


def test_law_feeds_forward_a_coordinated_turn() -> None:
    # On a turning reference with zero error the law returns the turn's lateral input v cg chi_dot.
    v, gamma, chi_dot = 6.0, 0.2, 0.3
    u = _law(
        np.zeros(6),
        np.array([v, 1.0, gamma]),
        0.5,
        8.0,
        np.array([0.0, chi_dot, 0.0]),
        np.zeros(3),
        np.zeros(3),
    )
    np.testing.assert_allclose(u, [0.0, v * math.cos(gamma) * chi_dot, 0.0], atol=1e-12)


def test_closed_loop_eigenvalues_have_negative_real_parts() -> None:
    """Eq. 28 for 600 random own states and gain pairs (k1, k2) in (0.01, 20)."""
    rng = np.random.default_rng(20240601)
    n = 600
    v = rng.uniform(V_MIN, 30.0, n)
    chi = rng.uniform(-math.pi, math.pi, n)
    gamma = rng.uniform(-1.2, 1.2, n)
    k1 = rng.uniform(0.01, 20.0, n)
    k2 = rng.uniform(0.01, 20.0, n)
    for i in range(n):
        J = jacobian(np.array([v[i], chi[i], gamma[i]]))
        M = closed_loop_matrix(J, k1[i], k2[i])
        re = np.linalg.eigvals(M).real
        tol = 1e-8 * (1.0 + np.linalg.norm(M))
        assert np.all(re < 0.0)
        assert np.all(re <= -min(k1[i], k2[i]) + tol)
        assert np.all(re >= -max(k1[i], k2[i]) - tol)


def test_closed_loop_matrix_analytic_modes_level_flight() -> None:
    # Level east flight: J = diag(1, v, v); per channel lambda^2 + (k1+k2) lambda + k1 k2 + s^2.
    v, k1, k2 = 6.0, 0.5, 8.0
    M = closed_loop_matrix(jacobian(np.array([v, 0.0, 0.0])), k1, k2)
    expected: list[complex] = []
    for sigma in (1.0, v, v):
        expected.extend(np.roots([1.0, k1 + k2, k1 * k2 + sigma * sigma]))
    got = np.sort_complex(np.linalg.eigvals(M))
    np.testing.assert_allclose(got, np.sort_complex(np.array(expected)), atol=1e-10)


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
    chi=st.floats(-math.pi, math.pi),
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
    u = _law(e, s, k1, k2, rate, dw, np.zeros(3))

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


def test_law_broadcasts_over_a_batch_of_gains() -> None:
    rng = np.random.default_rng(5)
    e = rng.normal(size=6)
    s = np.array([4.0, -2.5, 0.3])
    rate, dw, dw_dot = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    k1 = rng.uniform(0.1, 10.0, 7)
    k2 = rng.uniform(0.1, 10.0, 7)
    batch = _law(e, s, k1, k2, rate, dw, dw_dot)
    assert batch.shape == (7, 3)
    for i in range(7):
        np.testing.assert_allclose(batch[i], _law(e, s, k1[i], k2[i], rate, dw, dw_dot), rtol=1e-14)


def test_law_broadcasts_over_a_batch_of_errors_and_states() -> None:
    rng = np.random.default_rng(6)
    m = 9
    e = rng.normal(size=(m, 6))
    s = np.column_stack([rng.uniform(0.5, 20, m), rng.uniform(-3, 3, m), rng.uniform(-1, 1, m)])
    rate, dw, dw_dot = rng.normal(size=(m, 3)), rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    k1 = rng.uniform(0.1, 10.0, m)
    k2 = rng.uniform(0.1, 10.0, m)
    batch = _law(e, s, k1, k2, rate, dw, dw_dot)
    assert batch.shape == (m, 3)
    for i in range(m):
        expected = _matrix_law(e[i], s[i], k1[i], k2[i], rate[i], dw[i], dw_dot[i], V_MIN)
        np.testing.assert_allclose(batch[i], expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("k1, k2", [(0.5, 8.0), (1.0, 1.5), (3.0, 0.2)])
def test_linearised_closed_loop_converges(k1: float, k2: float) -> None:
    """Integrating the linear model under the law (J frozen) drives e1 to 0 at rate >= min(k)."""
    s = np.array([6.0, 0.8, 0.1])
    A, B, H, _E = continuous_error_model(s)
    e = np.array([3.0, -2.0, 1.0, 0.5, 0.3, -0.1])
    dw = np.array([0.3, -0.2, 0.1])
    h, t_end = 1e-2, 8.0 / min(k1, k2)
    for _ in range(int(t_end / h)):
        u = _law(e, s, k1, k2, np.zeros(3), dw, np.zeros(3))
        e = e + h * (A @ e + B @ u + H @ dw)
    assert np.linalg.norm(e[:3]) < 1e-2
