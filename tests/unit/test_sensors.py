"""Sensors: vision geometry and its inverse, masking, noise and the generator contract."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.sensors import IDEAL, uav_state

from swarm.core.config import SensorConfig
from swarm.core.dynamics import air_velocity
from swarm.core.vision import reconstruct_position
from world.sensors import navigation, vision

NOISY = SensorConfig(
    vision_noise_std=(0.5, 0.02, 0.03),
    nav_position_noise_std_m=1.0,
    nav_velocity_noise_std_mps=0.2,
    nav_angle_noise_std_rad=0.01,
)


def _random_states(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack(
        [
            rng.normal(0, 30, (n, 3)),
            rng.uniform(1, 20, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(-0.6, 0.6, n),
        ]
    )


def test_reconstruct_is_vectorised_over_edges() -> None:
    rng = np.random.default_rng(11)
    x = _random_states(rng, 50)
    obs = rng.integers(0, 50, 200)
    tgt = rng.integers(0, 50, 200)
    r = vision(x, obs, tgt, IDEAL, rng)
    p_hat = reconstruct_position(
        x[obs, :3], x[obs, 4], x[obs, 5], r.range_m, r.azimuth_rad, r.elevation_rad
    )
    np.testing.assert_allclose(p_hat, x[tgt, :3], atol=1e-9)


def test_zero_attitude_is_the_paper_eq8_form() -> None:
    p_i = np.array([1.0, 2.0, 3.0])
    d = np.array([4.0, -6.0, 2.5])
    x = np.array([uav_state(tuple(p_i)), uav_state(tuple(p_i + d), 2.0, 0.1)])
    r = vision(x, np.array([0]), np.array([1]), IDEAL, np.random.default_rng(0))
    lng, b, e = r.range_m[0], r.azimuth_rad[0], r.elevation_rad[0]
    assert b == pytest.approx(math.atan2(d[1], d[0]))
    assert e == pytest.approx(math.atan2(d[2], math.hypot(d[0], d[1])))
    explicit = p_i + lng * np.array(
        [math.cos(e) * math.cos(b), math.cos(e) * math.sin(b), math.sin(e)]
    )
    np.testing.assert_allclose(reconstruct_position(p_i, 0.0, 0.0, lng, b, e), explicit)
    np.testing.assert_allclose(explicit, p_i + d, atol=1e-12)


def test_azimuth_sign_left_is_positive() -> None:
    chi = 0.7
    left = (-math.sin(chi) * 10, math.cos(chi) * 10, 0.0)  # heading turned by +90 deg
    ahead_right = (math.cos(chi - 0.3) * 10, math.sin(chi - 0.3) * 10, 0.0)
    x = np.array([uav_state((0.0, 0.0, 0.0), chi, 0.2), uav_state(left), uav_state(ahead_right)])
    r = vision(x, np.array([0, 0]), np.array([1, 2]), IDEAL, np.random.default_rng(0))
    assert r.azimuth_rad[0] == pytest.approx(math.pi / 2)
    assert r.azimuth_rad[1] == pytest.approx(-0.3, abs=0.05)


def test_elevation_is_relative_to_the_pitched_velocity_frame() -> None:
    gamma = 0.4
    along = (math.cos(gamma) * 10, 0.0, math.sin(gamma) * 10)
    x = np.array(
        [uav_state((0.0, 0.0, 0.0), 0.0, gamma), uav_state(along), uav_state((0.0, 0.0, 5.0))]
    )
    r = vision(x, np.array([0, 0]), np.array([1, 2]), IDEAL, np.random.default_rng(0))
    assert r.azimuth_rad[0] == pytest.approx(0.0, abs=1e-12)
    assert r.elevation_rad[0] == pytest.approx(0.0, abs=1e-12)
    assert r.elevation_rad[1] == pytest.approx(math.pi / 2 - gamma)


def test_zero_range_reads_zero_angles() -> None:
    x = np.array([uav_state((1.0, 1.0, 1.0), 2.0, 0.3), uav_state((1.0, 1.0, 1.0))])
    r = vision(x, np.array([0]), np.array([1]), IDEAL, np.random.default_rng(0))
    assert (r.range_m[0], r.azimuth_rad[0], r.elevation_rad[0]) == (0.0, 0.0, 0.0)
    assert r.visible[0]


def test_range_and_field_of_view_masking() -> None:
    cfg = SensorConfig(fov_half_angle_rad=math.radians(60), max_range_m=50.0)
    targets = [
        (10.0, 0.0, 0.0),  # ahead: visible
        (10.0, 10.0, 0.0),  # 45 deg left: visible
        (0.0, 10.0, 0.0),  # 90 deg: outside the cone
        (-10.0, 0.0, 0.0),  # behind
        (100.0, 0.0, 0.0),  # ahead but too far
        (10.0, 0.0, -15.0),  # 56 deg below: visible
    ]
    x = np.array([uav_state((0.0, 0.0, 0.0))] + [uav_state(p) for p in targets])
    obs = np.zeros(len(targets), dtype=int)
    tgt = np.arange(1, len(targets) + 1)
    r = vision(x, obs, tgt, cfg, np.random.default_rng(0))
    assert r.visible.tolist() == [True, True, False, False, False, True]
    unlimited = vision(x, obs, tgt, IDEAL, np.random.default_rng(0))
    assert unlimited.visible.all()
    np.testing.assert_array_equal(unlimited.range_m, r.range_m)


def test_field_of_view_follows_the_pitch() -> None:
    cfg = SensorConfig(fov_half_angle_rad=0.2)
    gamma = 0.5
    x = np.array(
        [
            uav_state((0.0, 0.0, 0.0), 0.0, gamma),
            uav_state((math.cos(gamma) * 20, 0.0, math.sin(gamma) * 20)),
            uav_state((20.0, 0.0, 0.0)),
        ]
    )
    r = vision(x, np.array([0, 0]), np.array([1, 2]), cfg, np.random.default_rng(0))
    assert r.visible.tolist() == [True, False]


def test_noise_free_sensors_draw_nothing() -> None:
    rng = np.random.default_rng(42)
    before = rng.bit_generator.state
    x = _random_states(np.random.default_rng(0), 10)
    navigation(x, np.ones((10, 3)), IDEAL, rng)
    vision(x, np.arange(1, 10), np.arange(9), IDEAL, rng)
    assert rng.bit_generator.state == before


def test_noisy_vision_has_the_configured_spread() -> None:
    x = _random_states(np.random.default_rng(1), 2000)
    x[:, :3] *= 10  # keep the targets far, so the range clip at 0 does not bias the spread
    obs, tgt = np.arange(1, 2000), np.arange(1999)
    truth = vision(x, obs, tgt, IDEAL, np.random.default_rng(0))
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    noisy = vision(x, obs, tgt, NOISY, rng)
    assert rng.bit_generator.state != before
    np.testing.assert_array_equal(noisy.visible, truth.visible)
    err = np.column_stack(
        [
            noisy.range_m - truth.range_m,
            np.remainder(noisy.azimuth_rad - truth.azimuth_rad + math.pi, 2 * math.pi) - math.pi,
            noisy.elevation_rad - truth.elevation_rad,
        ]
    )
    np.testing.assert_allclose(err.std(axis=0), NOISY.vision_noise_std, rtol=0.1)
    again = vision(x, obs, tgt, NOISY, np.random.default_rng(5))
    np.testing.assert_array_equal(again.range_m, noisy.range_m)


def test_navigation_noise_free_is_the_truth() -> None:
    x = _random_states(np.random.default_rng(2), 7)
    w = np.random.default_rng(3).normal(size=(7, 3))
    nav = navigation(x, w, IDEAL, np.random.default_rng(0))
    np.testing.assert_array_equal(nav.pos_m, x[:, :3])
    np.testing.assert_allclose(nav.ground_velocity_mps, air_velocity(x) + w)
    np.testing.assert_array_equal(nav.airspeed_mps, x[:, 3])
    np.testing.assert_array_equal(nav.chi_rad, x[:, 4])
    np.testing.assert_array_equal(nav.gamma_rad, x[:, 5])
    nav.pos_m[0, 0] = 1e9  # the reading owns its arrays
    assert x[0, 0] != 1e9


def test_navigation_noise() -> None:
    x = _random_states(np.random.default_rng(2), 5000)
    w = np.zeros((5000, 3))
    nav = navigation(x, w, NOISY, np.random.default_rng(9))
    assert np.std(nav.pos_m - x[:, :3]) == pytest.approx(1.0, rel=0.05)
    assert np.std(nav.ground_velocity_mps - air_velocity(x)) == pytest.approx(0.2, rel=0.05)
    assert np.std(nav.gamma_rad - x[:, 5]) == pytest.approx(0.01, rel=0.05)
    assert np.all((nav.chi_rad > -math.pi) & (nav.chi_rad <= math.pi))
    assert np.all(nav.airspeed_mps >= 0.0)
