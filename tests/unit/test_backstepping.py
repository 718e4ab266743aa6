"""Backstepping law (docs/model.md, section 6; paper Theorem 1, eqs. 13-31).

The inverse-free law against the matrix formula with an explicit inverse, the closed-loop
eigenvalues of eq. 28, the Lyapunov derivative on the linearised error model, and broadcasting.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.backstepping import V_MIN, law, matrix_law

from agents.backstepping import closed_loop_matrix
from agents.error_model import continuous_error_model, jacobian


def test_law_is_zero_on_the_reference() -> None:
    u = law(np.zeros(6), np.array([6.0, 0.4, 0.1]), 0.5, 8.0, np.zeros(3), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(u, 0.0)


def test_law_feeds_forward_a_coordinated_turn() -> None:
    # On a turning reference with zero error the law returns the turn's lateral input v cg chi_dot.
    v, gamma, chi_dot = 6.0, 0.2, 0.3
    u = law(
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


def test_law_broadcasts_over_a_batch_of_gains() -> None:
    rng = np.random.default_rng(5)
    e = rng.normal(size=6)
    s = np.array([4.0, -2.5, 0.3])
    rate, dw, dw_dot = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    k1 = rng.uniform(0.1, 10.0, 7)
    k2 = rng.uniform(0.1, 10.0, 7)
    batch = law(e, s, k1, k2, rate, dw, dw_dot)
    assert batch.shape == (7, 3)
    for i in range(7):
        np.testing.assert_allclose(batch[i], law(e, s, k1[i], k2[i], rate, dw, dw_dot), rtol=1e-14)


def test_law_broadcasts_over_a_batch_of_errors_and_states() -> None:
    rng = np.random.default_rng(6)
    m = 9
    e = rng.normal(size=(m, 6))
    s = np.column_stack([rng.uniform(0.5, 20, m), rng.uniform(-3, 3, m), rng.uniform(-1, 1, m)])
    rate, dw, dw_dot = rng.normal(size=(m, 3)), rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    k1 = rng.uniform(0.1, 10.0, m)
    k2 = rng.uniform(0.1, 10.0, m)
    batch = law(e, s, k1, k2, rate, dw, dw_dot)
    assert batch.shape == (m, 3)
    for i in range(m):
        expected = matrix_law(e[i], s[i], k1[i], k2[i], rate[i], dw[i], dw_dot[i], V_MIN)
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
        u = law(e, s, k1, k2, np.zeros(3), dw, np.zeros(3))
        e = e + h * (A @ e + B @ u + H @ dw)
    assert np.linalg.norm(e[:3]) < 1e-2


def _eq31(e: np.ndarray, s: np.ndarray, rate: np.ndarray, dw: np.ndarray, dw_dot: np.ndarray):
    from agents.backstepping import backstepping_input

    return backstepping_input(
        e,
        s,
        k1=0.5,
        k2=8.0,
        ref_state_rate=rate,
        wind_difference_mps=dw,
        wind_difference_rate_mps2=dw_dot,
        v_min_mps=V_MIN,
        law="eq31",
    )


_E = np.array([1.0, 2.0, -1.0, 0.5, 0.1, -0.2])
_RATE = np.array([0.0, 0.3, 0.0])
_DW = np.array([0.4, -0.2, 0.1])
_DW_DOT = np.array([0.1, 0.2, -0.3])


@pytest.mark.parametrize(
    ("chi", "expected"),
    [
        # chi = 0, gamma = 0: C_VI = I, q = e1, D = diag(1, 6, 6), k1 + k2 = 8.5, by hand:
        # u = D (s_ref_dot + 8.5 e2) + D^2 e1 + dw_dot
        #   = (4.25 + 1 + 0.1, 6 (0.3 + 0.85) + 72 + 0.2, 6 (-1.7) - 36 - 0.3)
        (0.0, [5.35, 79.1, -46.5]),
        # chi = pi/2: q = C_VI^T e1 = (e1_y, -e1_x, e1_z) = (2, -1, -1) and
        # C_VI^T dw_dot = (0.2, -0.1, -0.3): (4.25 + 2 + 0.2, 6.9 - 36 - 0.1, -10.2 - 36 - 0.3)
        (math.pi / 2, [6.45, -29.2, -46.5]),
    ],
)
def test_eq31_against_a_hand_computed_value(chi: float, expected: list[float]) -> None:
    """The printed eq. 31 (docs/model.md section 6): u = B21^-1 [s_ref_dot + (k1 + k2) e2 +
    J^T e1 + J^-1 dw_dot], here at v = 6 m/s, gamma = 0."""
    u = _eq31(_E, np.array([6.0, chi, 0.0]), _RATE, _DW, _DW_DOT)
    np.testing.assert_allclose(u, expected, atol=1e-12)


def test_eq31_is_eq25_without_the_virtual_control_terms() -> None:
    """eq. 25 - eq. 31 = B21^-1 J^-1 (k1 k2 e1 + (k1 + k2) dw) = C_VI^T (4 e1 + 8.5 dw); eq. 31
    does not depend on dw at all."""
    s = np.array([6.0, 0.0, 0.0])
    u25 = law(_E, s, 0.5, 8.0, _RATE, _DW, _DW_DOT)
    u31 = _eq31(_E, s, _RATE, _DW, _DW_DOT)
    np.testing.assert_allclose(u25 - u31, 4.0 * _E[:3] + 8.5 * _DW, atol=1e-12)
    np.testing.assert_array_equal(_eq31(_E, s, _RATE, 5.0 * _DW, _DW_DOT), u31)


def test_an_unknown_law_is_a_clear_error() -> None:
    from agents.backstepping import is_eq31

    with pytest.raises(ValueError, match="'eq25' or 'eq31', got 'eq13'"):
        is_eq31("eq13")  # type: ignore[arg-type]
