"""Virtual navigator: straight line and variable-radius turn."""

from __future__ import annotations

import math

import numpy as np
import pytest
from msgspec.structs import replace
from scipy.integrate import solve_ivp

from swarm.core.config import ReferenceConfig, VehicleConfig
from swarm.core.dynamics import PlantLimits, step_rk4
from swarm.core.frames import direction
from world.reference import ReferenceTrajectory
from world.wind import ConstantWindField

CALM = ConstantWindField(np.zeros(3))
DURATION = 15.0
TURN = ReferenceConfig(
    kind="turn",
    speed_mps=6.0,
    heading_rad=math.pi / 2,
    turn_start_s=2.0,
    radius_start_m=40.0,
    radius_end_m=20.0,
)


def _velocity(ref: ReferenceTrajectory, t: float) -> np.ndarray:
    v, chi, gamma = ref.sample(t).state
    return np.asarray(v * direction(chi, gamma))


def _radius(t: float, cfg: ReferenceConfig = TURN) -> float:
    frac = min(max((t - cfg.turn_start_s) / (DURATION - cfg.turn_start_s), 0.0), 1.0)
    return cfg.radius_start_m + frac * (cfg.radius_end_m - cfg.radius_start_m)


def test_straight_line() -> None:
    cfg = ReferenceConfig(start_m=(1.0, 2.0, 3.0), speed_mps=7.0, heading_rad=0.3, climb_rad=0.1)
    ref = ReferenceTrajectory.from_config(cfg, duration_s=DURATION)
    d = np.array([math.cos(0.1) * math.cos(0.3), math.cos(0.1) * math.sin(0.3), math.sin(0.1)])
    for t in (0.0, 1.0, 7.5, 30.0):
        s = ref.sample(t)
        np.testing.assert_allclose(s.pos_m, [1.0, 2.0, 3.0] + 7.0 * t * d, atol=1e-12)
        np.testing.assert_allclose(s.state, [7.0, 0.3, 0.1])
        np.testing.assert_array_equal(s.state_rate, 0.0)
        np.testing.assert_array_equal(s.input_mps2, 0.0)
    h = 1e-3
    speed = np.linalg.norm(ref.sample(5.0 + h).pos_m - ref.sample(5.0 - h).pos_m) / (2 * h)
    assert speed == pytest.approx(7.0, rel=1e-10)


@pytest.mark.parametrize("direction", ["left", "right"])
def test_turn_heading_rate_and_input(direction: str) -> None:
    cfg = replace(TURN, turn_direction=direction)
    ref = ReferenceTrajectory.from_config(cfg, duration_s=DURATION)
    sign = 1.0 if direction == "left" else -1.0
    h = 1e-4
    for t in (2.5, 5.0, 10.0, 14.9, 20.0):
        s = ref.sample(t)
        rate = sign * 6.0 / _radius(t)
        assert s.state_rate[1] == pytest.approx(rate, rel=1e-12)
        dchi = math.remainder(ref.sample(t + h).state[1] - ref.sample(t - h).state[1], 2 * math.pi)
        assert dchi / (2 * h) == pytest.approx(rate, rel=1e-6)
        np.testing.assert_allclose(s.input_mps2, [0.0, 6.0 * rate, 0.0], rtol=1e-12)
        assert s.state[0] == 6.0 and s.state[2] == 0.0


def test_turn_position_is_the_integral_of_the_velocity() -> None:
    ref = ReferenceTrajectory.from_config(TURN, duration_s=DURATION)
    h = 1e-4
    for t in np.linspace(0.1, 25.0, 40):
        fd = (ref.sample(t + h).pos_m - ref.sample(t - h).pos_m) / (2 * h)
        np.testing.assert_allclose(fd, _velocity(ref, t), atol=1e-6)
        assert np.linalg.norm(fd) == pytest.approx(6.0, rel=1e-6)
    sol = solve_ivp(
        lambda t, _p: _velocity(ref, t),
        (0.0, 25.0),
        ref.sample(0.0).pos_m,
        rtol=1e-11,
        atol=1e-11,
        t_eval=[2.0, 8.0, 15.0, 25.0],
    )
    for k, t in enumerate(sol.t):
        np.testing.assert_allclose(ref.sample(t).pos_m, sol.y[:, k], atol=1e-6)


def test_turn_is_continuous_at_the_segment_joints() -> None:
    ref = ReferenceTrajectory.from_config(TURN, duration_s=DURATION)
    for joint in (TURN.turn_start_s, DURATION):
        before, after = ref.sample(joint - 1e-9), ref.sample(joint + 1e-9)
        np.testing.assert_allclose(before.pos_m, after.pos_m, atol=1e-7)
        assert before.state[1] == pytest.approx(after.state[1], abs=1e-8)
    straight_part = ReferenceTrajectory.from_config(
        replace(TURN, kind="straight"), duration_s=DURATION
    )
    np.testing.assert_allclose(ref.sample(1.5).pos_m, straight_part.sample(1.5).pos_m)


def test_constant_radius_climbing_turn_is_a_helix() -> None:
    cfg = replace(TURN, radius_start_m=30.0, radius_end_m=30.0, climb_rad=0.2, turn_start_s=0.0)
    ref = ReferenceTrajectory.from_config(cfg, duration_s=DURATION)
    p0 = ref.sample(0.0).pos_m
    centre = p0[:2] + 30.0 * np.array([-math.sin(cfg.heading_rad), math.cos(cfg.heading_rad)])
    for t in (1.0, 9.0, 40.0):
        s = ref.sample(t)
        assert np.linalg.norm(s.pos_m[:2] - centre) == pytest.approx(30.0, rel=1e-12)
        assert s.pos_m[2] == pytest.approx(p0[2] + 6.0 * math.sin(0.2) * t, rel=1e-12)
        assert s.state_rate[1] == pytest.approx(6.0 * math.cos(0.2) / 30.0)


def test_plant_driven_by_the_reference_input_follows_it() -> None:
    """Sign conventions of u_ref agree with the plant: open loop, ZOH of u_ref(t_k)."""
    ref = ReferenceTrajectory.from_config(TURN, duration_s=DURATION)
    limits = PlantLimits.from_config(VehicleConfig())
    s0 = ref.sample(0.0)
    x = np.array([[*s0.pos_m, *s0.state]])
    dt = 0.1
    for k in range(150):
        u = ref.sample(k * dt + dt / 2).input_mps2[None, :]  # midpoint hold
        x = step_rk4(x, u, t_s=k * dt, dt_s=dt, substeps=4, wind=CALM, limits=limits)
    assert np.linalg.norm(x[0, :3] - ref.sample(15.0).pos_m) < 0.05
