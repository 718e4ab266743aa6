"""Error model (docs/model.md, section 5; paper eqs. 9-10): J, B21, the continuous model, eq. 10.

Analytic and cross-checks: J against a finite-difference Jacobian of the air velocity, its
determinant and its closed-form inverse, and the closed-form discretisation against
scipy.linalg.expm of the augmented matrix.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.error_model import continuous_error_model, discretise, input_gain, jacobian
from swarm.core.frames import velocity_to_inertial

speed = st.floats(0.5, 30.0)
heading = st.floats(-math.pi, math.pi)
pitch = st.floats(-1.3, 1.3)
period = st.floats(0.01, 1.0)


def _air_velocity(s: np.ndarray) -> np.ndarray:
    v, chi, gamma = (float(c) for c in s)
    return v * np.array(
        [math.cos(gamma) * math.cos(chi), math.cos(gamma) * math.sin(chi), math.sin(gamma)]
    )


def _finite_difference_jacobian(s: np.ndarray, h: float = 1e-6) -> np.ndarray:
    J = np.empty((3, 3))
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        J[:, k] = (_air_velocity(s + step) - _air_velocity(s - step)) / (2.0 * h)
    return J


@settings(max_examples=200, deadline=None)
@given(v=speed, chi=heading, gamma=pitch)
def test_jacobian_matches_finite_differences(v: float, chi: float, gamma: float) -> None:
    s = np.array([v, chi, gamma])
    np.testing.assert_allclose(jacobian(s), _finite_difference_jacobian(s), atol=1e-7 * (1 + v))


@settings(max_examples=200, deadline=None)
@given(v=speed, chi=heading, gamma=pitch)
def test_jacobian_determinant(v: float, chi: float, gamma: float) -> None:
    J = jacobian(np.array([v, chi, gamma]))
    assert np.linalg.det(J) == pytest.approx(v * v * math.cos(gamma), rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(v=speed, chi=heading, gamma=pitch)
def test_jacobian_inverse_is_input_gain_times_transposed_rotation(
    v: float, chi: float, gamma: float
) -> None:
    s = np.array([v, chi, gamma])
    closed_form = np.diag(input_gain(s)) @ velocity_to_inertial(chi, gamma).T
    np.testing.assert_allclose(closed_form, np.linalg.inv(jacobian(s)), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(jacobian(s) @ closed_form, np.eye(3), atol=1e-10)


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


@settings(max_examples=150, deadline=None)
@given(v=speed, chi=heading, gamma=pitch, ts=period)
def test_discretise_matches_expm_of_augmented_matrix(
    v: float, chi: float, gamma: float, ts: float
) -> None:
    s = np.array([v, chi, gamma])
    A, B, H, E = continuous_error_model(s)
    M = np.zeros((15, 15))
    M[:6, :6] = A
    M[:6, 6:9] = B
    M[:6, 9:12] = H
    M[:6, 12:15] = E
    Phi = scipy.linalg.expm(M * ts)
    model = discretise(s, ts)
    scale = 1.0 + v
    np.testing.assert_allclose(model.Ad, Phi[:6, :6], atol=1e-10 * scale)
    np.testing.assert_allclose(model.Bd, Phi[:6, 6:9], atol=1e-10 * scale)
    np.testing.assert_allclose(model.Hd, Phi[:6, 9:12], atol=1e-10 * scale)
    np.testing.assert_allclose(model.Ed, Phi[:6, 12:15], atol=1e-10 * scale)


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
