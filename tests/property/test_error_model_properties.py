"""Properties of the error model (docs/model.md section 5; paper eqs. 9-10): J against finite
differences, its determinant and closed-form inverse, eq. 10 against scipy.linalg.expm.

Moved from tests/unit/test_error_model.py (tests/README.md: property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import heading

from agents.error_model import continuous_error_model, discretise, input_gain, jacobian
from swarm.core.frames import velocity_to_inertial

speed = st.floats(0.5, 30.0)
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
