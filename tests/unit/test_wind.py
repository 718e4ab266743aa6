"""Wind fields: paper formula, 1-cosine gust, Dryden statistics, sums, the scenario builder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.core.config import ConstantWind, DrydenWind, GustWind, PaperWind, WindConfig
from world.wind import (
    ConstantWindField,
    DrydenWindField,
    GustWindField,
    PaperWindField,
    SumWindField,
    build_wind,
    is_uniform,
    uniform_velocity,
)

POS = np.zeros((4, 3))


def _dryden(seed: int, **kw: float) -> DrydenWindField:
    args: dict[str, float] = {"airspeed_mps": 10.0, "duration_s": 4000.0, "dt_s": 0.05} | kw
    return DrydenWindField.generate(
        sigma_mps=(1.0, 0.8, 0.5),
        length_m=(20.0, 20.0, 10.0),
        rng=np.random.default_rng(seed),
        **args,
    )


def _autocorrelation(x: np.ndarray, lag: int) -> float:
    x = x - x.mean()
    return float(np.dot(x[:-lag], x[lag:]) / np.dot(x, x))


@pytest.mark.parametrize("t", [0.0, 1.0, 2.5, 13.7])
def test_paper_wind_exact_values(t: float) -> None:
    field = PaperWindField(np.array([0.7, 0.6, 0.9]), np.array([0.5, 0.7, 0.6]))
    w = field.velocity(t, POS)
    expected = [0.7 * math.sin(0.5 * t), 0.6 * math.sin(0.7 * t), 0.9 * math.sin(0.6 * t)]
    assert w.shape == (4, 3)
    np.testing.assert_allclose(w, np.tile(expected, (4, 1)), rtol=0, atol=1e-15)


def test_gust_shape() -> None:
    amp = np.array([0.0, 3.0, -1.0])
    gust = GustWindField(start_s=5.0, duration_s=2.0, amplitude_mps=amp)

    def at(t: float) -> np.ndarray:
        return gust.velocity(t, POS)[0]

    np.testing.assert_array_equal(at(0.0), 0.0)
    np.testing.assert_array_equal(at(4.999), 0.0)
    np.testing.assert_allclose(at(5.0), 0.0, atol=1e-15)
    np.testing.assert_allclose(at(5.5), amp / 2, atol=1e-12)
    np.testing.assert_allclose(at(6.0), amp, atol=1e-15)
    np.testing.assert_allclose(at(7.0), 0.0, atol=1e-12)
    np.testing.assert_array_equal(at(7.001), 0.0)


def test_dryden_seeded_reproducibility() -> None:
    a, b, c = _dryden(7, duration_s=50.0), _dryden(7, duration_s=50.0), _dryden(8, duration_s=50.0)
    np.testing.assert_array_equal(a.samples_mps, b.samples_mps)
    assert not np.allclose(a.samples_mps, c.samples_mps)


def test_dryden_std_matches_sigma() -> None:
    field = _dryden(1)
    std = field.samples_mps.std(axis=0)
    np.testing.assert_allclose(std, [1.0, 0.8, 0.5], rtol=0.15)
    assert np.all(np.abs(field.samples_mps.mean(axis=0)) < 0.2 * np.array([1.0, 0.8, 0.5]))


def test_dryden_correlation_time() -> None:
    field = _dryden(2)
    dt, speed = 0.05, 10.0
    tau_u = 20.0 / speed  # L_u / V = 2 s
    u = field.samples_mps[:, 0]
    # longitudinal: exp(-t / tau)
    assert _autocorrelation(u, round(tau_u / dt)) == pytest.approx(math.exp(-1.0), abs=0.08)
    first_below = next(k for k in range(1, 10_000) if _autocorrelation(u, k) < math.exp(-1.0))
    assert 0.7 * tau_u < first_below * dt < 1.3 * tau_u
    # lateral / vertical: exp(-t / tau) (1 - t / (2 tau)), zero at t = 2 tau
    for axis, length in ((1, 20.0), (2, 10.0)):
        tau = length / speed
        x = field.samples_mps[:, axis]
        assert _autocorrelation(x, round(tau / dt)) == pytest.approx(0.5 * math.exp(-1.0), abs=0.08)
        assert abs(_autocorrelation(x, round(2 * tau / dt))) < 0.08


def test_dryden_interpolates_linearly_and_holds_at_the_ends() -> None:
    field = DrydenWindField(dt_s=0.5, samples_mps=np.array([[0.0, 0, 0], [1, 2, 3], [3, 2, 1]]))
    np.testing.assert_allclose(field.velocity(0.25, POS)[0], [0.5, 1.0, 1.5])
    np.testing.assert_allclose(field.velocity(0.75, POS)[0], [2.0, 2.0, 2.0])
    np.testing.assert_allclose(field.velocity(-1.0, POS)[0], [0, 0, 0])
    np.testing.assert_allclose(field.velocity(10.0, POS)[0], [3, 2, 1])


def test_dryden_heading_rotates_horizontal_gusts() -> None:
    east = _dryden(4, duration_s=20.0)
    north = _dryden(4, duration_s=20.0, heading_rad=math.pi / 2)
    np.testing.assert_allclose(north.samples_mps[:, 1], east.samples_mps[:, 0], atol=1e-12)
    np.testing.assert_allclose(north.samples_mps[:, 0], -east.samples_mps[:, 1], atol=1e-12)
    np.testing.assert_array_equal(north.samples_mps[:, 2], east.samples_mps[:, 2])


def test_sum_adds_components() -> None:
    paper = PaperWindField(np.array([0.7, 0.6, 0.9]), np.array([0.5, 0.7, 0.6]))
    const = ConstantWindField(np.array([1.0, -2.0, 0.5]))
    gust = GustWindField(start_s=0.0, duration_s=4.0, amplitude_mps=np.array([0.0, 3.0, 0.0]))
    total = SumWindField((paper, const, gust))
    for t in (0.0, 1.3, 2.0, 5.0):
        expected = sum(f.velocity(t, POS) for f in (paper, const, gust))
        np.testing.assert_allclose(total.velocity(t, POS), expected, atol=1e-15)


def test_build_wind_from_config() -> None:
    rng = np.random.default_rng(0)
    paper = build_wind(WindConfig(), duration_s=10, dt_s=0.05, airspeed_mps=6.0, rng=rng)
    assert isinstance(paper, PaperWindField)
    calm = build_wind(WindConfig(components=[]), duration_s=10, dt_s=0.05, airspeed_mps=6, rng=rng)
    np.testing.assert_array_equal(calm.velocity(3.0, POS), 0.0)

    cfg = WindConfig(
        components=[PaperWind(), ConstantWind(velocity_mps=(1.0, 0.0, 0.0)), GustWind()]
    )
    total = build_wind(cfg, duration_s=10, dt_s=0.05, airspeed_mps=6.0, rng=rng)
    t = 6.0
    paper_w = [0.7 * math.sin(0.5 * t), 0.6 * math.sin(0.7 * t), 0.9 * math.sin(0.6 * t)]
    constant_plus_gust_peak = np.array([1.0, 3.0, 0.0])
    expected = np.asarray(paper_w) + constant_plus_gust_peak
    np.testing.assert_allclose(total.velocity(t, POS)[0], expected, atol=1e-12)


def test_build_wind_dryden_default_airspeed() -> None:
    def build(comp: DrydenWind, speed: float) -> np.ndarray:
        field = build_wind(
            WindConfig(components=[comp]),
            duration_s=30.0,
            dt_s=0.05,
            airspeed_mps=speed,
            rng=np.random.default_rng(5),
        )
        assert isinstance(field, DrydenWindField)
        return field.samples_mps

    implicit = build(DrydenWind(), 6.0)
    np.testing.assert_array_equal(implicit, build(DrydenWind(airspeed_mps=6.0), 99.0))
    assert not np.allclose(implicit, build(DrydenWind(), 12.0))


def test_uniform_velocity_is_every_row_of_velocity() -> None:
    """The integrator's per-time wind (swarm/core/dynamics.py) equals, to the last bit, the row each
    position gets from ``velocity``, for every model and their sum."""
    rng = np.random.default_rng(5)
    paper = PaperWindField(np.array([0.7, 0.6, 0.9]), np.array([0.5, 0.7, 0.6]))
    gust = GustWindField(start_s=1.0, duration_s=2.0, amplitude_mps=np.array([1.0, 2.0, -0.5]))
    dryden = DrydenWindField.generate(
        sigma_mps=(1.0, 1.0, 0.5),
        length_m=(100.0, 100.0, 30.0),
        airspeed_mps=15.0,
        duration_s=10.0,
        dt_s=0.05,
        rng=rng,
    )
    constant = ConstantWindField(np.array([0.3, -0.2, 0.1]))
    fields = [paper, gust, dryden, constant, SumWindField((paper, gust, dryden, constant))]
    pos = rng.normal(0.0, 50.0, (5, 3))
    for field in fields:
        assert is_uniform(field)
        for t in [*rng.uniform(-1.0, 12.0, 40), 0.0, 1.0, 2.0, 3.0]:
            rows = field.velocity(float(t), pos)
            for row in rows:
                np.testing.assert_array_equal(uniform_velocity(field, float(t)), row)
