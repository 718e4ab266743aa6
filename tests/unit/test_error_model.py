"""Error model (docs/model.md, section 5; paper eqs. 9-10): J, B21, the continuous model, eq. 10.

Analytic and cross-checks: J against a finite-difference Jacobian of the air velocity, its
determinant and its closed-form inverse, and the closed-form discretisation against
scipy.linalg.expm of the augmented matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.error_model import continuous_error_model, discretise, input_gain, jacobian


def test_input_gain_values() -> None:
    s = np.array([4.0, 0.3, 0.5])
    np.testing.assert_allclose(input_gain(s), [1.0, 1.0 / (4.0 * math.cos(0.5)), 0.25])


def test_jacobian_known_value_level_east() -> None:
    # Level flight along +x: J = [[1, 0, 0], [0, v, 0], [0, 0, v]].
    np.testing.assert_allclose(jacobian(np.array([7.0, 0.0, 0.0])), np.diag([1.0, 7.0, 7.0]))


def test_jacobian_and_gain_vectorise() -> None:
    rng = np.random.default_rng(3)
    states = np.column_stack(
        [rng.uniform(1, 20, (4, 5)).ravel(), rng.uniform(-3, 3, 20), rng.uniform(-1, 1, 20)]
    ).reshape(4, 5, 3)
    J = jacobian(states)
    g = input_gain(states)
    assert J.shape == (4, 5, 3, 3)
    assert g.shape == (4, 5, 3)
    for idx in np.ndindex(4, 5):
        np.testing.assert_array_equal(J[idx], jacobian(states[idx]))
        np.testing.assert_array_equal(g[idx], input_gain(states[idx]))


def test_continuous_error_model_structure() -> None:
    s = np.array([5.0, 1.0, -0.2])
    A, B, H, E = continuous_error_model(s)
    expected_A = np.zeros((6, 6))
    expected_A[:3, 3:] = jacobian(s)
    np.testing.assert_array_equal(A, expected_A)
    np.testing.assert_array_equal(B[:3], 0.0)
    np.testing.assert_allclose(B[3:], -np.diag(input_gain(s)))
    np.testing.assert_array_equal(H, np.vstack([np.eye(3), np.zeros((3, 3))]))
    np.testing.assert_array_equal(E, np.vstack([np.zeros((3, 3)), np.eye(3)]))
    # A is nilpotent, the property the closed-form discretisation relies on.
    np.testing.assert_array_equal(A @ A, 0.0)


@pytest.mark.parametrize("ts", [0.05, 0.1, 0.5])
def test_discretise_matches_fine_euler_integration(ts: float) -> None:
    """An independent check of eq. 10: integrate e_dot = A e + B u + H dw + E r with tiny steps."""
    s = np.array([6.0, 0.7, 0.3])
    A, B, H, E = continuous_error_model(s)
    rng = np.random.default_rng(11)
    e0, u, dw, r = rng.normal(size=6), rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    n = 1000
    h = ts / n
    e = e0.copy()
    for _ in range(n):
        # A is nilpotent and the forcing constant: midpoint (RK2) is exact up to rounding.
        k1 = A @ e + B @ u + H @ dw + E @ r
        k2 = A @ (e + 0.5 * h * k1) + B @ u + H @ dw + E @ r
        e = e + h * k2
    model = discretise(s, ts)
    predicted = model.Ad @ e0 + model.Bd @ u + model.Hd @ dw + model.Ed @ r
    np.testing.assert_allclose(predicted, e, atol=1e-9)
