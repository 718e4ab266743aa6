"""Plant model: analytic trims, RK4 order, state projection, input saturation."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from swarm.core.config import VehicleConfig
from swarm.core.dynamics import (
    PlantLimits,
    air_velocity,
    ground_velocity,
    state_derivative,
    step_rk4,
    step_rk4_numpy,
)
from world.wind import (
    ConstantWindField,
    DrydenWindField,
    GustWindField,
    PaperWindField,
    SumWindField,
    WindField,
    is_uniform,
)

LIMITS = PlantLimits.from_config(VehicleConfig())
CALM = ConstantWindField(np.zeros(3))
PAPER = PaperWindField(np.array([0.7, 0.6, 0.9]), np.array([0.5, 0.7, 0.6]))


def _fly(
    x: np.ndarray,
    u: np.ndarray,
    *,
    steps: int,
    dt_s: float,
    substeps: int,
    wind: WindField = CALM,
) -> np.ndarray:
    for k in range(steps):
        x = step_rk4(x, u, t_s=k * dt_s, dt_s=dt_s, substeps=substeps, wind=wind, limits=LIMITS)
    return x


def test_from_config_copies_limits() -> None:
    cfg = VehicleConfig(v_min_mps=2.0, a_max_mps2=(1.0, 2.0, 3.0))
    lim = PlantLimits.from_config(cfg)
    assert lim.v_min_mps == 2.0
    np.testing.assert_array_equal(lim.a_max_mps2, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError):
        PlantLimits.from_config(VehicleConfig(v_min_mps=0.0))


def test_straight_line_trim_is_exact() -> None:
    x0 = np.array([[1.0, 2.0, 3.0, 8.0, 2.5, 0.2], [-4.0, 0.0, 0.0, 12.0, -1.0, -0.3]])
    x0_before = x0.copy()
    x = _fly(x0, np.zeros((2, 3)), steps=50, dt_s=0.1, substeps=4)
    np.testing.assert_array_equal(x0, x0_before)  # the step does not write into its input
    t = 5.0
    expected = x0[:, :3] + t * air_velocity(x0)
    np.testing.assert_allclose(x[:, :3], expected, rtol=0, atol=1e-10)
    np.testing.assert_allclose(x[:, 3:], x0[:, 3:], rtol=0, atol=1e-12)


def test_coordinated_level_turn_stays_on_circle() -> None:
    v, radius, chi0 = 10.0, 50.0, 0.4
    x0 = np.array([[0.0, 0.0, 0.0, v, chi0, 0.0]])
    u = np.array([[0.0, v**2 / radius, 0.0]])
    centre = np.array([-radius * math.sin(chi0), radius * math.cos(chi0)])
    x = x0
    for k in range(200):  # 20 s, more than half a revolution
        x = step_rk4(x, u, t_s=0.1 * k, dt_s=0.1, substeps=4, wind=CALM, limits=LIMITS)
        assert abs(np.linalg.norm(x[0, :2] - centre) - radius) < 1e-6
    assert x[0, 2] == 0.0
    expected_chi = math.remainder(chi0 + v / radius * 20.0, 2 * math.pi)
    assert x[0, 4] == pytest.approx(expected_chi, abs=1e-9)


def test_rk4_error_shrinks_sixteenfold_when_substeps_double() -> None:
    x0 = np.array([[0.0, 0.0, 0.0, 8.0, 0.3, 0.05], [5.0, -3.0, 1.0, 12.0, -2.0, -0.1]])
    u = np.array([[0.5, 3.0, 0.4], [-0.6, -2.5, 0.3]])

    def one_step(substeps: int) -> np.ndarray:
        return step_rk4(x0, u, t_s=0.3, dt_s=2.0, substeps=substeps, wind=PAPER, limits=LIMITS)

    exact = one_step(512)
    err = [np.abs(one_step(n) - exact).max() for n in (2, 4, 8)]
    assert err[0] > err[1] > err[2] > 0.0
    for coarse, fine in itertools.pairwise(err):
        assert 13.0 < coarse / fine < 19.0


def test_state_projection_after_every_call() -> None:
    rng = np.random.default_rng(3)
    n = 200
    x = np.column_stack(
        [
            rng.normal(0, 50, (n, 3)),
            rng.uniform(LIMITS.v_min_mps, LIMITS.v_max_mps, n),
            rng.uniform(-math.pi, math.pi, n),
            rng.uniform(-LIMITS.gamma_max_rad, LIMITS.gamma_max_rad, n),
        ]
    )
    for k in range(60):
        u = rng.uniform(-1, 1, (n, 3)) * LIMITS.a_max_mps2
        x = step_rk4(x, u, t_s=0.1 * k, dt_s=0.1, substeps=4, wind=PAPER, limits=LIMITS)
        assert np.all(x[:, 3] >= LIMITS.v_min_mps)
        assert np.all(x[:, 3] <= LIMITS.v_max_mps)
        assert np.all(np.abs(x[:, 5]) <= LIMITS.gamma_max_rad)
        assert np.all((x[:, 4] > -math.pi) & (x[:, 4] <= math.pi))


def test_braking_holds_v_at_v_min() -> None:
    x0 = np.array([[0.0, 0.0, 0.0, 2.0, 0.0, 0.0]])
    x = _fly(x0, np.array([[-5.0, 0.0, 0.0]]), steps=10, dt_s=0.1, substeps=4)
    assert x[0, 3] == LIMITS.v_min_mps


def test_wind_adds_to_position_rate_only() -> None:
    rng = np.random.default_rng(1)
    x = np.column_stack(
        [rng.normal(size=(5, 3)), rng.uniform(2, 10, 5), rng.normal(size=5), rng.normal(size=5) / 4]
    )
    u = rng.normal(size=(5, 3))
    w = rng.normal(size=(5, 3))
    diff = state_derivative(x, u, w) - state_derivative(x, u, np.zeros((5, 3)))
    np.testing.assert_allclose(diff[:, :3], w, atol=1e-14)
    np.testing.assert_array_equal(diff[:, 3:], 0.0)


def test_state_derivative_matches_model() -> None:
    x = np.array([[0.0, 0.0, 0.0, 5.0, 0.5, 0.3]])
    u = np.array([[1.0, 2.0, 3.0]])
    d = state_derivative(x, u, np.zeros((1, 3)))[0]
    cg = math.cos(0.3)
    np.testing.assert_allclose(
        d,
        [5 * cg * math.cos(0.5), 5 * cg * math.sin(0.5), 5 * math.sin(0.3), 1.0, 2 / (5 * cg), 0.6],
        rtol=1e-14,
    )


def test_constant_wind_shifts_position_only() -> None:
    x0 = np.array([[0.0, 0.0, 0.0, 9.0, 1.0, 0.1]])
    u = np.array([[0.3, 1.0, -0.2]])
    w = np.array([1.5, -2.0, 0.25])
    calm = _fly(x0, u, steps=20, dt_s=0.1, substeps=4)
    windy = _fly(x0, u, steps=20, dt_s=0.1, substeps=4, wind=ConstantWindField(w))
    np.testing.assert_allclose(windy[:, :3] - calm[:, :3], [2.0 * w], atol=1e-10)
    np.testing.assert_allclose(windy[:, 3:], calm[:, 3:], atol=1e-12)


def test_ground_velocity_is_air_plus_wind() -> None:
    x = np.array([[0.0, 0.0, 0.0, 7.0, -2.0, 0.4]])
    w = np.array([[0.1, 0.2, 0.3]])
    assert np.linalg.norm(air_velocity(x)) == pytest.approx(7.0)
    np.testing.assert_allclose(ground_velocity(x, w), air_velocity(x) + w)


def test_step_rejects_bad_arguments() -> None:
    x = np.array([[0.0, 0.0, 0.0, 7.0, 0.0, 0.0]])
    with pytest.raises(ValueError):
        step_rk4(x, np.zeros((1, 3)), t_s=0, dt_s=0.1, substeps=0, wind=CALM, limits=LIMITS)


# -- the compiled integrator against its numpy reference ----------------------------------------


def _winds() -> list[WindField]:
    rng = np.random.default_rng(7)
    dryden = DrydenWindField.generate(
        sigma_mps=(1.0, 0.8, 0.5),
        length_m=(200.0, 200.0, 50.0),
        airspeed_mps=20.0,
        duration_s=60.0,
        dt_s=0.0125,
        rng=rng,
    )
    gust = GustWindField(start_s=2.0, duration_s=3.0, amplitude_mps=np.array([2.0, -1.0, 0.5]))
    constant = ConstantWindField(np.array([1.0, -2.0, 0.3]))
    return [CALM, PAPER, constant, SumWindField((PAPER, gust, dryden))]


def test_compiled_rk4_equals_the_numpy_reference_bit_for_bit() -> None:
    """The compiled kernel repeats the numpy integrator's every operation in order: the same
    states to the last bit, including the clamps (v, gamma beyond their limits) and the wrap
    of chi, for 1 to 5 sub-steps, 1 to 70 UAVs, every wind model and a long closed trajectory."""
    rng = np.random.default_rng(3)
    limits = PlantLimits(10.0, 30.0, 0.5, np.full(3, 3.0), np.ones(3))
    for wind in _winds():
        for _ in range(60):
            n = int(rng.integers(1, 71))
            x = np.column_stack(
                [
                    rng.normal(0.0, 100.0, (n, 3)),
                    rng.uniform(5.0, 35.0, n),  # beyond [v_min, v_max] on both sides
                    rng.uniform(-4.0, 4.0, n),  # chi to be wrapped
                    rng.uniform(-0.7, 0.7, n),  # beyond gamma_max
                ]
            )
            u = rng.normal(0.0, 3.0, (n, 3))
            t_s = float(rng.uniform(0.0, 50.0))
            substeps = int(rng.integers(1, 6))
            for _ in range(4):
                args = {"t_s": t_s, "dt_s": 0.1, "substeps": substeps, "wind": wind}
                fast = step_rk4(x, u, **args, limits=limits)  # type: ignore[arg-type]
                reference = step_rk4_numpy(x, u, **args, limits=limits)  # type: ignore[arg-type]
                np.testing.assert_array_equal(fast, reference)
                x, t_s = fast, t_s + 0.1
    x = np.array([[0.0, 0.0, 100.0, 20.0, 0.3, 0.05], [5.0, -3.0, 90.0, 18.0, -2.9, -0.1]])
    u = np.array([[0.5, 2.0, -0.3], [-0.2, -1.5, 0.4]])
    fast, reference = x, x
    for k in range(600):
        args = {"t_s": 0.1 * k, "dt_s": 0.1, "substeps": 4, "wind": PAPER, "limits": LIMITS}
        fast = step_rk4(fast, u, **args)  # type: ignore[arg-type]
        reference = step_rk4_numpy(reference, u, **args)  # type: ignore[arg-type]
    np.testing.assert_array_equal(fast, reference)


def test_a_wind_that_is_not_uniform_takes_the_numpy_path() -> None:
    class Shear:
        """Wind growing with height: not one of world/wind.py's uniform models."""

        def velocity(self, t_s: float, pos_m: np.ndarray) -> np.ndarray:
            return np.column_stack([0.01 * pos_m[:, 2], np.zeros(len(pos_m)), np.zeros(len(pos_m))])

    shear = Shear()
    assert not is_uniform(shear)
    assert all(is_uniform(w) for w in _winds())
    x = np.array([[0.0, 0.0, 100.0, 20.0, 0.3, 0.05], [0.0, 5.0, 0.0, 20.0, 0.3, 0.05]])
    args = {"t_s": 0.0, "dt_s": 0.1, "substeps": 4, "wind": shear, "limits": LIMITS}
    out = step_rk4(x, np.zeros((2, 3)), **args)  # type: ignore[arg-type]
    np.testing.assert_array_equal(out, step_rk4_numpy(x, np.zeros((2, 3)), **args))  # type: ignore[arg-type]
    assert out[0, 0] - out[1, 0] == pytest.approx(0.1 * 0.01 * 100.0, rel=1e-6)


def test_compiled_rk4_does_not_write_into_its_inputs_and_checks_its_arguments() -> None:
    x = np.array([[1.0, 2.0, 3.0, 8.0, 2.5, 0.2]])
    u = np.array([[0.1, 0.2, 0.3]])
    x_before, u_before = x.copy(), u.copy()
    step_rk4(x, u, t_s=0.0, dt_s=0.1, substeps=4, wind=PAPER, limits=LIMITS)
    np.testing.assert_array_equal(x, x_before)
    np.testing.assert_array_equal(u, u_before)
    with pytest.raises(ValueError):
        step_rk4(x, u, t_s=0.0, dt_s=0.0, substeps=4, wind=PAPER, limits=LIMITS)
