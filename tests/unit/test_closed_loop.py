"""Closed-loop runs of every built-in scenario and controller on the nonlinear plant (issue 2).

These are the numbers the issue asks for: on paper-straight and paper-turn every error below
0.5 m from t = 10 s to the end, for all three controllers; paper-8 to the end with no NaN and
every error below 1 m from t = 10 s; and the paper's claim that Algorithm II has a smaller IAE
of the formation error than Algorithm I.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest

from swarm.core import config as cfg
from swarm.core.metrics import formation_errors
from swarm.recording.writer import read_recording
from swarm.run.sim import SimResult, run_sim

CONTROLLERS = ("backstepping", "dmpc", "qp")


@cache
def _run(scenario: str, controller: str, tmp: str) -> tuple[SimResult, np.ndarray]:
    s = cfg.apply_overrides(cfg.load_scenario(scenario), source=scenario, controller=controller)
    out = Path(tmp) / f"{scenario}-{controller}.mcap"
    result = run_sim(s, out=out)
    truth = [m for key, _t, m in read_recording(out).messages if key.endswith("world/truth")]
    reference = np.array([m.reference_pos_m for m in truth])  # type: ignore[attr-defined]
    errors = formation_errors(
        result.states[:, :, :3], reference, np.asarray(s.formation.offsets_m, dtype=np.float64)
    )
    return result, errors


@pytest.fixture(scope="module")
def tmp(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(tmp_path_factory.mktemp("closed_loop"))


def _after(errors: np.ndarray, t_s: float, ts_s: float = 0.1) -> np.ndarray:
    return errors[round(t_s / ts_s) :]


@pytest.mark.parametrize("controller", CONTROLLERS)
@pytest.mark.parametrize("scenario", ["paper-straight", "paper-turn"])
def test_four_uav_formation_converges_below_half_a_metre(
    scenario: str, controller: str, tmp: str
) -> None:
    result, errors = _run(scenario, controller, tmp)
    assert np.all(np.isfinite(result.states))
    assert errors.shape == (151, 4)
    late = _after(errors, 10.0)
    assert late.max() < 0.5, (
        f"max error after 10 s: {late.max():.3f} m (per UAV {late.max(axis=0)})"
    )
    assert result.summary.metrics.settling_time_s is not None


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_eight_uavs_converge_below_one_metre(controller: str, tmp: str) -> None:
    result, errors = _run("paper-8", controller, tmp)
    assert np.all(np.isfinite(result.states))
    assert result.states.shape == (151, 8, 6)
    late = _after(errors, 10.0)
    assert late.max() < 1.0, (
        f"max error after 10 s: {late.max():.3f} m (per UAV {late.max(axis=0)})"
    )


@pytest.mark.parametrize("scenario", ["paper-straight", "paper-turn"])
def test_algorithm_two_has_smaller_iae_than_algorithm_one(scenario: str, tmp: str) -> None:
    dmpc, _ = _run(scenario, "dmpc", tmp)
    backstepping, _ = _run(scenario, "backstepping", tmp)
    assert dmpc.summary.metrics.iae_m_s < backstepping.summary.metrics.iae_m_s


def test_plant_limits_hold_along_every_run(tmp: str) -> None:
    s = cfg.load_scenario("paper-straight")
    for controller in CONTROLLERS:
        result, _ = _run("paper-straight", controller, tmp)
        v = result.states[:, :, 3]
        gamma = result.states[:, :, 5]
        assert v.min() >= s.vehicle.v_min_mps - 1e-12
        assert v.max() <= s.vehicle.v_max_mps + 1e-12
        assert np.abs(gamma).max() <= s.vehicle.gamma_max_rad + 1e-12
        truth = [
            m
            for key, _t, m in read_recording(result.summary.mcap).messages
            if key.endswith("world/truth")
        ]
        u = np.array([m.inputs_mps2 for m in truth])  # type: ignore[attr-defined]
        assert np.abs(u).max() <= max(s.vehicle.a_max_mps2) + 1e-12
        assert np.abs(np.diff(u, axis=0)).max() <= max(s.vehicle.da_max_mps2) + 1e-9


def test_generated_sixteen_uav_formation_runs_and_converges(tmp_path: Path) -> None:
    base = cfg.load_scenario("paper-straight")
    s = cfg.apply_overrides(base, source="generated", agents=16, steps=200)
    result = run_sim(s, out=tmp_path / "g16.mcap")
    assert np.all(np.isfinite(result.states))
    assert result.summary.agents == 16
    assert result.summary.metrics.formation_final_m < 1.0


def _gain_steps(scenario: cfg.Scenario, out: Path) -> float:
    """Mean |k(t) - k(t - Ts)| of the DMPC followers' gains over a run."""
    run_sim(scenario, out=out)
    gains: dict[int, list[list[float]]] = {}
    for key, _t, m in read_recording(out).messages:
        if key.endswith("/telemetry") and m.agent != 1:  # type: ignore[attr-defined]
            gains.setdefault(m.agent, []).append(list(m.gains[:2]))  # type: ignore[attr-defined]
    steps = [np.abs(np.diff(np.asarray(g), axis=0)).mean() for g in gains.values()]
    return float(np.mean(steps))


def test_gain_change_penalty_steadies_the_gains_and_still_converges(tmp_path: Path) -> None:
    """controller.dmpc.gain_change_weight: the search keeps the gains it had unless a change
    pays; the formation still converges (docs/faults.md)."""
    base = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="t", controller="dmpc")
    free = _gain_steps(base, tmp_path / "w0.mcap")
    steady_scenario = cfg.set_fields(base, {"controller.dmpc.gain_change_weight": 1.0}, source="t")
    steady = _gain_steps(steady_scenario, tmp_path / "w1.mcap")
    assert steady < 0.5 * free, (free, steady)
    truth = [
        m
        for key, _t, m in read_recording(tmp_path / "w1.mcap").messages
        if key.endswith("world/truth")
    ]
    positions = np.array([m.states for m in truth])[:, :, :3]  # type: ignore[attr-defined]
    reference = np.array([m.reference_pos_m for m in truth])  # type: ignore[attr-defined]
    offsets = np.asarray(base.formation.offsets_m, dtype=np.float64)
    errors = formation_errors(positions, reference, offsets)
    assert _after(errors, 10.0).max() < 0.5
