"""Properties of neighbour estimation (docs/model.md section 4; paper eqs. 4-8): exact
recovery of a constant-velocity neighbour, the air-state and plant inverses, and the polynomial
track's end derivatives (docs/faults.md, "A delay-aware DMPC").

Moved from tests/unit/test_estimation.py (tests/README.md: property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.estimation import assert_state_close
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from strategies import heading, pitch

from agents.estimation import (
    NeighbourEstimator,
    air_state,
    end_derivatives,
    input_from_state_rate,
    state_rate,
)
from swarm.core.dynamics import state_derivative
from swarm.core.frames import direction, wrap_angle

speed = st.floats(1.0, 30.0)
wind3 = arrays(np.float64, 3, elements=st.floats(-5.0, 5.0))
pos3 = arrays(np.float64, 3, elements=st.floats(-100.0, 100.0))


@settings(max_examples=200, deadline=None)
@given(
    v=speed,
    chi=heading,
    gamma=st.floats(-1.2, 1.2),
    wind=wind3,
    p0=pos3,
    dts=st.tuples(st.floats(0.02, 0.5), st.floats(0.02, 0.5)),
)
def test_difference_recovers_constant_velocity_neighbour(
    v: float,
    chi: float,
    gamma: float,
    wind: np.ndarray,
    p0: np.ndarray,
    dts: tuple[float, float],
) -> None:
    """Exact positions: velocity and state after two measurements, zero rate after three."""
    air = v * direction(chi, gamma)
    ground = air + wind
    times = [1.0, 1.0 + dts[0], 1.0 + dts[0] + dts[1]]  # irregular: dt is the true gap
    est = NeighbourEstimator(method="difference")
    est.update(3, p0 + ground * times[0], times[0], wind)
    est.update(3, p0 + ground * times[1], times[1], wind)
    two = est.estimate(3, times[1], fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert two is not None
    scale = 1.0 + float(np.abs(p0).max()) / min(dts)
    np.testing.assert_allclose(two.ground_velocity_mps, ground, atol=1e-12 * scale)
    assert_state_close(two.state, np.array([v, chi, gamma]), atol=1e-9 * scale)
    np.testing.assert_allclose(
        two.pos_m, p0 + ground * times[1], atol=1e-12 * (1 + np.abs(p0).max())
    )
    assert two.age_s == 0.0
    est.update(3, p0 + ground * times[2], times[2], wind)
    three = est.estimate(3, times[2], fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert three is not None
    np.testing.assert_allclose(three.state_rate, 0.0, atol=1e-8 * scale)
    np.testing.assert_allclose(three.input_mps2, 0.0, atol=1e-7 * scale)


@settings(max_examples=300, deadline=None)
@given(v=st.floats(0.1, 50.0), chi=heading, gamma=pitch)
def test_air_state_inverts_direction(v: float, chi: float, gamma: float) -> None:
    s = air_state(v * direction(chi, gamma))
    assert s[0] == pytest.approx(v, rel=1e-12)
    assert float(wrap_angle(s[1] - chi)) == pytest.approx(0.0, abs=1e-9)
    assert s[2] == pytest.approx(gamma, abs=1e-9)
    assert -math.pi <= s[1] <= math.pi


@settings(max_examples=200, deadline=None)
@given(
    v=speed,
    chi=heading,
    gamma=st.floats(-1.2, 1.2),
    u=arrays(np.float64, 3, elements=st.floats(-10.0, 10.0)),
)
def test_input_from_state_rate_inverts_the_plant(
    v: float, chi: float, gamma: float, u: np.ndarray
) -> None:
    x = np.array([[0.0, 0.0, 0.0, v, chi, gamma]])
    rate = state_derivative(x, u[None, :], np.zeros((1, 3)))[0, 3:]
    np.testing.assert_allclose(
        input_from_state_rate(np.array([v, chi, gamma]), rate), u, rtol=1e-12, atol=1e-12
    )


@settings(max_examples=200, deadline=None)
@given(
    coefficients=arrays(np.float64, (4, 3), elements=st.floats(-5.0, 5.0)),
    gaps=st.tuples(*[st.sampled_from([0.1, 0.2, 0.3])] * 3),
    n=st.integers(2, 4),
)
def test_end_derivatives_are_exact_for_a_polynomial_of_the_sample_degree(
    coefficients: np.ndarray, gaps: tuple[float, float, float], n: int
) -> None:
    """Irregular gaps (lost measurements): velocity and acceleration at the newest sample of a
    polynomial of degree n - 1 through n samples are exact (zero acceleration for n = 2)."""
    times = 5.0 + np.concatenate([[0.0], np.cumsum(gaps)])[:n]
    c = coefficients[:n]  # p(t) = sum_k c_k (t - 5)^k
    x = times - 5.0
    positions = sum(c[k][None, :] * x[:, None] ** k for k in range(n))
    end = x[-1]
    velocity = sum(k * c[k] * end ** (k - 1) for k in range(1, n))
    acceleration = sum(k * (k - 1) * c[k] * end ** (k - 2) for k in range(2, n)) + np.zeros(3)
    got = end_derivatives(times, positions)
    np.testing.assert_allclose(got[0], velocity, atol=1e-8)
    np.testing.assert_allclose(got[1], acceleration, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(v=speed, chi=heading, gamma=pitch, accel=arrays(np.float64, 3, elements=st.floats(-5, 5)))
def test_state_rate_is_the_derivative_of_the_air_state(
    v: float, chi: float, gamma: float, accel: np.ndarray
) -> None:
    air = v * direction(chi, gamma)
    h = 1e-6
    numeric = (air_state(air + h * accel) - air_state(air - h * accel)) / (2 * h)
    numeric[1] = float(wrap_angle(numeric[1] * 2 * h)) / (2 * h)
    np.testing.assert_allclose(state_rate(air, accel), numeric, rtol=1e-5, atol=1e-5)
