"""Neighbour estimation from reconstructed positions (docs/model.md, section 4; paper eqs. 4-8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.estimation import assert_state_close

from agents.estimation import (
    NeighbourEstimator,
    air_state,
    input_from_state_rate,
    state_rate,
)
from swarm.core.frames import wrap_angle


def _expected_state(air_velocity: np.ndarray) -> np.ndarray:
    v = float(np.linalg.norm(air_velocity))
    return np.array(
        [v, math.atan2(air_velocity[1], air_velocity[0]), math.asin(air_velocity[2] / v)]
    )


def test_single_measurement_uses_fallback_velocity() -> None:
    est = NeighbourEstimator()
    wind = np.array([1.0, 0.0, 0.0])
    est.update(2, np.array([1.0, 2.0, 3.0]), 0.5, wind)
    e = est.estimate(2, 0.5, fallback_velocity_mps=np.array([1.0, 6.0, 0.0]), own_wind_mps=wind)
    assert e is not None
    np.testing.assert_allclose(e.ground_velocity_mps, [1.0, 6.0, 0.0])
    assert_state_close(e.state, np.array([6.0, math.pi / 2, 0.0]), 1e-12)
    np.testing.assert_array_equal(e.state_rate, 0.0)
    assert est.estimate(9, 0.5, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind) is None


@pytest.mark.parametrize("method", ["difference", "kalman", "polynomial"])
def test_repeated_or_older_measurement_is_ignored(method: str) -> None:
    est = NeighbourEstimator(method=method)
    wind = np.zeros(3)
    ground = np.array([3.0, 4.0, 0.0])
    for t in (0.0, 0.1, 0.2):
        est.update(1, ground * t, t, wind)
    before = est.estimate(1, 0.2, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    est.update(1, np.array([50.0, -50.0, 9.0]), 0.2, wind)  # repeat of t = 0.2, wrong position
    est.update(1, np.array([-50.0, 50.0, 9.0]), 0.1, wind)  # late, older than the track
    after = est.estimate(1, 0.2, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert before is not None and after is not None
    np.testing.assert_array_equal(after.pos_m, before.pos_m)
    np.testing.assert_array_equal(after.ground_velocity_mps, before.ground_velocity_mps)
    np.testing.assert_array_equal(after.state, before.state)
    np.testing.assert_array_equal(after.state_rate, before.state_rate)


@pytest.mark.parametrize("method", ["difference", "polynomial"])
@pytest.mark.parametrize("age", [0.05, 0.3, 1.0])
def test_stale_neighbour_is_predicted_forward_by_its_age(age: float, method: str) -> None:
    est = NeighbourEstimator(method=method)
    wind = np.array([0.5, -0.3, 0.1])
    ground = np.array([2.0, 5.0, 0.4])
    for t in (0.0, 0.1, 0.2):
        est.update(4, ground * t, t, wind)
    e = est.estimate(4, 0.2 + age, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert e is not None
    assert e.age_s == pytest.approx(age)
    np.testing.assert_allclose(e.pos_m, ground * (0.2 + age), atol=1e-12)
    assert_state_close(e.state, _expected_state(ground - wind), 1e-9)
    # A query from the past is not extrapolated backwards.
    past = est.estimate(4, 0.1, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert past is not None and past.age_s == 0.0


def test_stale_turning_neighbour_state_extrapolates_with_its_rate() -> None:
    """A neighbour turning at omega: chi is predicted as chi + omega * age (wrapped)."""
    v, omega, wind = 6.0, 0.5, np.zeros(3)
    radius = v / omega
    est = NeighbourEstimator()
    ts = 0.01
    times = [k * ts for k in range(3)]
    for t in times:
        phase = omega * t
        est.update(1, radius * np.array([math.sin(phase), 1.0 - math.cos(phase), 0.0]), t, wind)
    age = 0.4
    e = est.estimate(1, times[-1] + age, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert e is not None
    assert e.state_rate[1] == pytest.approx(omega, rel=1e-3)
    # Backward differences lag half a period: chi_hat(t_k) = omega (t_k - ts/2).
    expected_chi = omega * (times[-1] - ts / 2 + age)
    assert float(wrap_angle(e.state[1] - expected_chi)) == pytest.approx(0.0, abs=1e-4)
    assert e.input_mps2[1] == pytest.approx(v * omega, rel=1e-3)


@pytest.mark.parametrize("omega", [0.5, -0.5])
def test_heading_rate_is_wrapped_across_pi(omega: float) -> None:
    """A neighbour whose heading crosses +-pi between measurements turns at omega, not 2 pi/dt."""
    v, ts, wind = 6.0, 0.01, np.zeros(3)
    radius = v / omega
    chi0 = math.copysign(math.pi, omega) - omega * 0.01
    est = NeighbourEstimator()
    # Three measurements: the two backward-difference headings straddle +-pi.
    for k in range(3):
        chi = chi0 + omega * k * ts
        est.update(1, radius * np.array([math.sin(chi), -math.cos(chi), 0.0]), k * ts, wind)
    e = est.estimate(1, 2 * ts + 0.2, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert e is not None
    assert e.state_rate[1] == pytest.approx(omega, rel=1e-3)
    assert -math.pi < e.state[1] <= math.pi
    expected_chi = chi0 + omega * (2 * ts - ts / 2 + 0.2)
    assert float(wrap_angle(e.state[1] - expected_chi)) == pytest.approx(0.0, abs=1e-4)


def test_extrapolated_heading_is_wrapped() -> None:
    """A stale neighbour turning towards +-pi is predicted past it into (-pi, pi]."""
    v, omega, ts, wind = 6.0, 0.5, 0.01, np.zeros(3)
    radius = v / omega
    chi0 = math.pi - 0.2
    est = NeighbourEstimator()
    for k in range(3):
        chi = chi0 + omega * k * ts
        est.update(1, radius * np.array([math.sin(chi), -math.cos(chi), 0.0]), k * ts, wind)
    age = 1.0
    e = est.estimate(1, 2 * ts + age, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert e is not None
    expected_chi = chi0 + omega * (2 * ts - ts / 2 + age)
    assert expected_chi > math.pi  # the prediction crosses the cut
    assert -math.pi < e.state[1] <= math.pi
    assert float(wrap_angle(e.state[1] - expected_chi)) == pytest.approx(0.0, abs=1e-4)


def _textbook_kalman(
    times: list[float], z: np.ndarray, accel_var: float, meas_var: float
) -> tuple[np.ndarray, np.ndarray]:
    """Constant-velocity filter on the 6-state [p; v], initialised like the estimator:
    position from the first fix, velocity from the first difference, P0 = diag(r, 100)."""
    x = np.concatenate([z[0], np.zeros(3)])
    P = np.diag([meas_var] * 3 + [1e2] * 3)
    H = np.hstack([np.eye(3), np.zeros((3, 3))])
    for k in range(1, len(times)):
        dt = times[k] - times[k - 1]
        if k == 1:
            x[3:] = (z[1] - z[0]) / dt
        F = np.block([[np.eye(3), dt * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
        G = np.vstack([0.5 * dt * dt * np.eye(3), dt * np.eye(3)])
        x = F @ x
        P = F @ P @ F.T + accel_var * G @ G.T
        S = H @ P @ H.T + meas_var * np.eye(3)
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (z[k] - H @ x)
        P = (np.eye(6) - K @ H) @ P
    return x[:3], x[3:]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kalman_matches_a_textbook_filter(seed: int) -> None:
    rng = np.random.default_rng(seed)
    times = list(np.cumsum(rng.uniform(0.05, 0.3, 30)))
    truth = np.array([1.0, -2.0, 0.5]) + np.outer(times, [3.0, 1.0, -0.2])
    z = truth + rng.normal(0.0, 0.2, truth.shape)
    accel_std, pos_std = 1.5, 0.2
    est = NeighbourEstimator(method="kalman", accel_std_mps2=accel_std, position_std_m=pos_std)
    for k, t in enumerate(times):
        est.update(5, z[k], float(t), np.zeros(3))
        if k >= 1:
            pos, vel = _textbook_kalman(times[: k + 1], z[: k + 1], accel_std**2, pos_std**2)
            e = est.estimate(
                5, float(t), fallback_velocity_mps=np.zeros(3), own_wind_mps=np.zeros(3)
            )
            assert e is not None
            np.testing.assert_allclose(e.pos_m, pos, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(e.ground_velocity_mps, vel, rtol=1e-9, atol=1e-9)


def test_kalman_converges_to_true_velocity() -> None:
    est = NeighbourEstimator(method="kalman", accel_std_mps2=2.0, position_std_m=0.1)
    wind = np.array([0.3, 0.2, -0.1])
    ground = np.array([-4.0, 3.0, 0.5])
    p0 = np.array([10.0, -20.0, 5.0])
    for k in range(100):
        t = 0.1 * k
        est.update(2, p0 + ground * t, t, wind)
    e = est.estimate(2, 9.9, fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
    assert e is not None
    np.testing.assert_allclose(e.ground_velocity_mps, ground, atol=1e-6)
    np.testing.assert_allclose(e.pos_m, p0 + ground * 9.9, atol=1e-6)
    assert_state_close(e.state, _expected_state(ground - wind), 1e-6)


def test_kalman_smooths_noisy_positions_better_than_differences() -> None:
    rng = np.random.default_rng(8)
    ground = np.array([5.0, 1.0, 0.0])
    kalman = NeighbourEstimator(method="kalman", accel_std_mps2=0.5, position_std_m=0.1)
    difference = NeighbourEstimator(method="difference")
    errors: dict[str, list[float]] = {"kalman": [], "difference": []}
    for k in range(200):
        t = 0.1 * k
        z = ground * t + rng.normal(0.0, 0.1, 3)
        for name, est in (("kalman", kalman), ("difference", difference)):
            est.update(1, z, t, np.zeros(3))
            if k >= 100:
                e = est.estimate(1, t, fallback_velocity_mps=np.zeros(3), own_wind_mps=np.zeros(3))
                assert e is not None
                errors[name].append(float(np.linalg.norm(e.ground_velocity_mps - ground)))
    assert np.mean(errors["kalman"]) < 0.3
    assert np.mean(errors["kalman"]) < 0.25 * np.mean(errors["difference"])


def test_unknown_method_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown estimator method"):
        NeighbourEstimator(method="magic")


@pytest.mark.parametrize(
    "va, chi",
    [
        ((1.0, 1.0, 0.0), math.pi / 4),
        ((-1.0, 1.0, 0.0), 3 * math.pi / 4),
        ((-1.0, -1.0, 0.0), -3 * math.pi / 4),
        ((1.0, -1.0, 0.0), -math.pi / 4),
        ((-2.0, 0.0, 1.0), math.pi),
        ((0.0, -3.0, -1.0), -math.pi / 2),
    ],
)
def test_air_state_is_quadrant_correct(va: tuple[float, float, float], chi: float) -> None:
    s = air_state(np.array(va))
    assert s[1] == pytest.approx(chi)
    horizontal = math.hypot(va[0], va[1])
    assert s[2] == pytest.approx(math.atan2(va[2], horizontal))
    assert s[0] == pytest.approx(math.sqrt(sum(c * c for c in va)))


# --- the 'polynomial' track (delay-aware; docs/faults.md) ------------------------------------


def _manoeuvring_neighbour(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (n, 3), air state (n, 3) and input (n, 3) of a UAV whose speed and heading vary
    smoothly (a wind-compensating leader), integrated finely from its state."""
    fine = np.linspace(0.0, float(t[-1]), 20001)
    v = 3.0 + 0.5 * np.sin(0.6 * fine)
    chi = 1.5 + 0.4 * np.sin(0.5 * fine)
    velocity = np.stack([v * np.cos(chi), v * np.sin(chi), np.zeros_like(v)], axis=1)
    dt = fine[1] - fine[0]
    pos = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * dt, 0)])
    index = np.searchsorted(fine, t - 1e-9)
    rate = np.stack([0.3 * np.cos(0.6 * fine), 0.2 * np.cos(0.5 * fine), 0 * fine], axis=1)
    state = np.stack([v, chi, np.zeros_like(v)], axis=1)
    inputs = np.array(
        [input_from_state_rate(s, r) for s, r in zip(state[index], rate[index], strict=True)]
    )
    return pos[index], state[index], inputs


def test_polynomial_track_predicts_a_late_lossy_neighbour_better_than_differences() -> None:
    """30 % of the measurements lost (a fixed pattern), the rest 0.2 s late: predicted to the
    present, the polynomial track's position, heading and input errors are a fraction of the
    difference track's (the difference lags half a gap; both hold the acceleration)."""
    ts, latency = 0.1, 0.2
    times = np.round(np.arange(0.0, 20.0 + 1e-9, ts), 10)
    pos, state, inputs = _manoeuvring_neighbour(times)
    lost = {k for k in range(len(times)) if k % 10 in (2, 5, 6)}
    wind = np.zeros(3)
    errors = {}
    for method in ("difference", "polynomial"):
        est = NeighbourEstimator(method=method)
        pos_err, state_err, input_err = [], [], []
        for k, t in enumerate(times):
            arrived = k - round(latency / ts)  # the measurement taken at step k - 2 arrives now
            if arrived >= 0 and arrived not in lost:
                est.update(1, pos[arrived], float(times[arrived]), wind)
            e = est.estimate(1, float(t), fallback_velocity_mps=np.zeros(3), own_wind_mps=wind)
            if t >= 5.0 and e is not None:
                pos_err.append(np.linalg.norm(e.pos_m - pos[k]))
                state_err.append(abs(float(wrap_angle(e.state[1] - state[k, 1]))))
                input_err.append(np.linalg.norm(e.input_mps2 - inputs[k]))
        errors[method] = [
            float(np.sqrt(np.mean(np.square(x)))) for x in (pos_err, state_err, input_err)
        ]
    difference, polynomial = errors["difference"], errors["polynomial"]
    bound = {"position": 0.1, "heading": 0.2, "input": 0.4}  # of the difference track's error
    for name, d, p in zip(bound, difference, polynomial, strict=True):
        assert p < bound[name] * d, (name, d, p)


def test_polynomial_track_recovers_one_measurement_after_a_long_gap() -> None:
    """A neighbour circling at 1 rad/s, unseen for 5 s (a link down): the cubic's derivatives
    at its newest sample are dominated by the newest samples, so from the second measurement
    after the gap the heading is good again (the first, a chord across the gap, is not)."""
    omega, v = 1.0, 3.0
    times = np.round(np.concatenate([np.arange(0.0, 1.01, 0.1), np.arange(6.0, 6.31, 0.1)]), 10)
    chi = omega * times
    pos = np.stack([v / omega * np.sin(chi), -v / omega * np.cos(chi), 0 * chi], axis=1)
    est = NeighbourEstimator(method="polynomial")
    errors = []
    for k, t in enumerate(times):
        est.update(1, pos[k], float(t), np.zeros(3))
        e = est.estimate(1, float(t), fallback_velocity_mps=np.zeros(3), own_wind_mps=np.zeros(3))
        assert e is not None
        errors.append(abs(float(wrap_angle(e.state[1] - chi[k]))))
    first, after = errors[-4], errors[-3:]  # the measurements after the gap
    assert first > 0.5  # what nobody could know
    assert max(after) < 0.03, after


@pytest.mark.parametrize("air", [(0.0, 0.0, 0.0), (0.0, 0.0, 3.0), (1e-9, 0.0, 0.0)])
def test_state_rate_stays_finite_where_the_heading_is_undefined(
    air: tuple[float, float, float],
) -> None:
    """No hover or vertical climb for a fixed-wing, but an estimate may come close."""
    rate = state_rate(np.array(air), np.array([1.0, -2.0, 0.5]))
    assert np.all(np.isfinite(rate))
