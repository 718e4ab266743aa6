"""Plans as a record (controller.plan_use = "record"): the inputs a neighbour applied, from its
plans, carry a late vision measurement to the present (agents/input_record.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from agents.input_record import RECORD_STEPS, InputRecord, propagate
from cli import app
from swarm import config as cfg
from swarm.launcher import RunOptions, run_distributed
from swarm.recorder import read_recording
from swarm.sim import run_sim
from swarm.sweep import formation_rms_last
from world.dynamics import PlantLimits, step_rk4_numpy
from world.wind import PaperWindField, uniform_velocity

VISION_FAULTS = {"faults.vision.loss_p": 0.3, "faults.vision.latency_s": 0.2}
"""The issue's condition: 30 % Bernoulli vision loss and 0.2 s of vision latency."""


def test_the_record_keeps_the_first_input_of_each_plan_and_refuses_gaps() -> None:
    record = InputRecord()
    record.add(10, [[1.0, 0.0, 0.0], [9.0, 9.0, 9.0]])
    record.add(11, [[2.0, 0.0, 0.0]])
    record.add(11, [[7.0, 7.0, 7.0]])  # a repeat of step 11 changes nothing
    record.add(12, [])  # an empty plan tells nothing
    np.testing.assert_array_equal(record.over(10, 12), [[1.0, 0, 0], [2.0, 0, 0]])
    assert record.over(10, 10) is not None and record.over(10, 10).shape == (0, 3)  # type: ignore[union-attr]
    assert record.over(10, 13) is None  # step 12 unknown: a plan predicting it is no record
    assert record.over(9, 11) is None
    for step in range(13, 13 + RECORD_STEPS):
        record.add(step, [[0.0, 0.0, 0.0]])
    assert len(record.applied) == RECORD_STEPS and min(record.applied) == 13


def test_propagation_is_the_worlds_integration_of_the_same_inputs() -> None:
    wind = PaperWindField(
        amplitude_mps=np.array([0.7, 0.6, 0.9]), omega_radps=np.array([0.5, 0.7, 0.6])
    )
    limits = PlantLimits(
        v_min_mps=1.0, v_max_mps=40.0, gamma_max_rad=1.2, a_max_mps2=np.full(3, 50.0),
        da_max_mps2=np.full(3, 50.0),
    )  # fmt: skip
    rng = np.random.default_rng(3)
    x0 = np.array([[1.0, -2.0, 0.5, 4.0, 0.7, 0.05]])
    inputs = rng.normal(0.0, 0.5, (6, 3))
    t0 = 3.7
    x = x0
    for k, u in enumerate(inputs):
        x = step_rk4_numpy(
            x, u[None, :], t_s=t0 + 0.1 * k, dt_s=0.1, substeps=1, wind=wind, limits=limits
        )
    pos, state = propagate(
        x0[0, :3], x0[0, 3:], inputs, lambda tau: uniform_velocity(wind, t0 + tau), 0.1
    )
    np.testing.assert_allclose(pos, x[0, :3], atol=1e-12)
    np.testing.assert_allclose(state, x[0, 3:], atol=1e-12)
    # With no inputs it stays where it was.
    pos0, state0 = propagate(x0[0, :3], x0[0, 3:], np.zeros((0, 3)), lambda _t: np.zeros(3), 0.1)
    np.testing.assert_array_equal(np.concatenate([pos0, state0]), x0[0])


def _truth_states(path: Path) -> list[object]:
    truth = [m for k, _t, m in read_recording(path).messages if k.endswith("world/truth")]
    return [m.states for m in sorted(truth, key=lambda m: m.step)]  # type: ignore[attr-defined]


def _paper8(**fields: object) -> cfg.Scenario:
    return cfg.set_fields(cfg.load_scenario("paper-8"), dict(fields), source="test")


def _last5(tmp_path: Path, name: str, scenario: cfg.Scenario) -> float:
    out = tmp_path / f"{name}.mcap"
    run_sim(scenario, out=out)
    return formation_rms_last(out, scenario)


def test_paper8_dmpc_with_a_record_of_plans_meets_the_fault_ratio(tmp_path: Path) -> None:
    """Issue 4: under 30 % vision loss and 0.2 s latency the last-5-s formation RMS of paper-8
    stays within twice the fault-free value (seed 0; 12 seeds in benchmarks/bench_faults.py);
    the paper's use of plans (over the horizon) does not."""
    record = {"controller.communication": True, "controller.plan_use": "record"}
    free = _last5(tmp_path, "free", _paper8(**record))
    faulted = _last5(tmp_path, "faulted", _paper8(**record, **VISION_FAULTS))
    assert faulted <= 2.0 * free, (free, faulted)
    horizon = {"controller.communication": True, "controller.plan_use": "horizon"}
    h_free = _last5(tmp_path, "h-free", _paper8(**horizon))
    h_faulted = _last5(tmp_path, "h-faulted", _paper8(**horizon, **VISION_FAULTS))
    assert h_faulted > 2.0 * h_free and h_faulted > faulted, (h_free, h_faulted)


def test_late_or_lost_plans_fall_back_to_the_estimator(tmp_path: Path) -> None:
    """Plans as late as the vision never cover the measurement's age: the record is not used,
    and the run is the one without it, to the last bit."""
    both = {**VISION_FAULTS, "faults.plan.latency_s": 0.2, "time.steps": 60}
    with_record = _paper8(
        **both, **{"controller.communication": True, "controller.plan_use": "record"}
    )
    without = _paper8(**both, **{"controller.communication": False})
    run_sim(with_record, out=tmp_path / "a.mcap")
    run_sim(without, out=tmp_path / "b.mcap")
    assert _truth_states(tmp_path / "a.mcap") == _truth_states(tmp_path / "b.mcap")


def test_a_record_without_plans_is_refused_naming_the_field() -> None:
    with pytest.raises(cfg.ScenarioError) as info:
        _paper8(**{"controller.plan_use": "record"})
    assert info.value.field == "controller.plan_use"
    result = CliRunner().invoke(
        app, ["validate", "paper-8", "--set", 'controller.plan_use="record"']
    )
    assert result.exit_code == 2
    assert "controller.plan_use" in " ".join(result.output.split())


@pytest.mark.integration
def test_a_record_of_plans_over_zenoh_gives_the_trajectory_of_sim(tmp_path: Path) -> None:
    """The plan goes out before the command, so a neighbour has it when the world's next bundle
    arrives: the distributed lockstep run is the in-process one."""
    s = _paper8(
        **VISION_FAULTS,
        **{"controller.communication": True, "controller.plan_use": "record", "time.steps": 40},
    )
    run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(agents_per_process=2,
                                                          startup_timeout_s=120)
    )  # fmt: skip
    assert result.exit_code == 0, result.summary["exit"]
    assert result.summary["messages"]["lost"] == 0
    assert _truth_states(tmp_path / "run.mcap") == _truth_states(tmp_path / "sim.mcap")
