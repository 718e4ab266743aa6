"""Plans as a record (controller.plan_use = "record"): the inputs a neighbour applied, from its
plans, carry a late vision measurement to the present (agents/input_record.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from conftest import truth_states
from helpers.parallel_sims import last5_rms_of
from typer.testing import CliRunner

from agents.agent import AgentLogic
from agents.estimation import NeighbourEstimate
from agents.input_record import RECORD_STEPS, InputRecord, propagate
from cli import app
from swarm.core import config as cfg
from swarm.core.dynamics import PlantLimits, step_rk4_numpy
from swarm.core.messages import Plan, Sensors
from swarm.run.launcher import RunOptions, run_distributed
from swarm.run.sim import run_sim
from world.simulation import WorldModel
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


@pytest.mark.parametrize("substeps", [1, 4])
def test_propagation_is_the_worlds_integration_of_the_same_inputs(substeps: int) -> None:
    wind = PaperWindField(
        amplitude_mps=np.array([0.7, 0.6, 0.9]), omega_radps=np.array([0.5, 0.7, 0.6])
    )
    limits = PlantLimits(
        v_min_mps=3.5, v_max_mps=40.0, gamma_max_rad=0.2, a_max_mps2=np.full(3, 50.0),
        da_max_mps2=np.full(3, 50.0),
    )  # fmt: skip
    rng = np.random.default_rng(3)
    x0 = np.array([[1.0, -2.0, 0.5, 4.0, 3.0, 0.05]])  # heading near pi: it wraps
    inputs = rng.normal(0.0, 0.5, (6, 3))
    inputs[:, 0] = -2.0  # decelerating onto v_min: the clamp acts
    inputs[:, 2] = 1.0  # climbing onto gamma_max
    inputs[:, 1] = 1.5
    t0 = 3.7
    x = x0
    for k, u in enumerate(inputs):
        x = step_rk4_numpy(
            x, u[None, :], t_s=t0 + 0.1 * k, dt_s=0.1, substeps=substeps, wind=wind,
            limits=limits,
        )  # fmt: skip
    assert x[0, 3] == limits.v_min_mps and x[0, 5] == limits.gamma_max_rad
    pos, state = propagate(
        x0[0, :3], x0[0, 3:], inputs, lambda tau: uniform_velocity(wind, t0 + tau), 0.1,
        limits=limits, substeps=substeps,
    )  # fmt: skip
    np.testing.assert_allclose(pos, x[0, :3], atol=1e-12)
    np.testing.assert_allclose(state, x[0, 3:], atol=1e-12)
    # With no inputs it stays where it was.
    pos0, state0 = propagate(
        x0[0, :3], x0[0, 3:], np.zeros((0, 3)), lambda _t: np.zeros(3), 0.1, limits=limits
    )
    np.testing.assert_array_equal(np.concatenate([pos0, state0]), x0[0])


def _paper8(**fields: object) -> cfg.Scenario:
    return cfg.set_fields(cfg.load_scenario("paper-8"), dict(fields), source="test")


def test_paper8_dmpc_with_a_record_of_plans_meets_the_fault_ratio(tmp_path: Path) -> None:
    """Issue 4: under 30 % vision loss and 0.2 s latency the last-5-s formation RMS of paper-8
    stays within twice the fault-free value (seed 0; 12 seeds in benchmarks/bench_faults.py);
    the paper's use of plans (over the horizon) does not."""
    record = {"controller.communication": True, "controller.plan_use": "record"}
    horizon = {"controller.communication": True, "controller.plan_use": "horizon"}
    rms = last5_rms_of(
        {
            "free": _paper8(**record),
            "faulted": _paper8(**record, **VISION_FAULTS),
            "h-free": _paper8(**horizon),
            "h-faulted": _paper8(**horizon, **VISION_FAULTS),
        },
        tmp_path,
    )
    assert rms["faulted"] <= 2.0 * rms["free"], rms
    assert rms["h-faulted"] > 2.0 * rms["h-free"] and rms["h-faulted"] > rms["faulted"], rms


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
    assert truth_states(tmp_path / "a.mcap") == truth_states(tmp_path / "b.mcap")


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
    assert result.exit_code == 0, result.summary.exit
    assert result.summary.messages.lost == 0
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")


def test_the_record_carries_a_late_neighbour_to_where_the_world_has_it() -> None:
    """From the neighbour's true state at its measurement (an exact estimator stands in for
    the real one), the record's propagation lands where the world's integration put the
    neighbour, 0.2 s later: the inputs, their steps and the winds are the right ones."""
    s = _paper8(**{"controller.communication": True, "controller.plan_use": "record"})
    world = WorldModel(s)
    agents = [AgentLogic(s, i) for i in range(1, s.n_agents + 1)]
    truth: dict[int, np.ndarray] = {}  # step -> (N, 6) true states
    bundles_by_step: list[list[Sensors]] = []
    ts = s.time.ts_s
    lag = 2  # 0.2 s of vision latency, in steps
    compared: list[float] = []

    newest = [-1]  # the step of the newest measurement the follower has

    def exact_estimate(target: int, t_s: float, **_: object) -> NeighbourEstimate | None:
        if newest[0] < 0:
            return None
        taken = min(newest[0], round(t_s / ts))
        x = truth[taken][target - 1]
        return NeighbourEstimate(
            pos_m=x[:3].copy(), ground_velocity_mps=np.zeros(3), state=x[3:].copy(),
            state_rate=np.zeros(3), input_mps2=np.zeros(3), age_s=t_s - taken * ts,
        )  # fmt: skip

    follower = agents[2]  # UAV 3 observes the leader
    follower._estimator.estimate = exact_estimate  # type: ignore[method-assign]
    through = follower._through_record

    def spy(
        target: int, record: Any, est: NeighbourEstimate, sensors: Sensors, *args: Any
    ) -> NeighbourEstimate | None:
        result = through(target, record, est, sensors, *args)
        if result is not None and est.age_s > 0:
            compared.append(float(np.abs(result.pos_m - world.x[target - 1, :3]).max()))
            np.testing.assert_allclose(result.state, world.x[target - 1, 3:], atol=1e-5)
            assert round(sensors.t_s / ts) == sensors.step
        return result

    follower._through_record = spy  # type: ignore[method-assign]
    previous: list[Any] = []
    for k in range(40):
        truth[k] = world.x.copy()
        bundles = world.sensor_bundles()
        bundles_by_step.append(bundles)
        late = bundles_by_step[k - lag] if k >= lag else None
        newest[0] = k - lag
        outputs = []
        for i, (agent, bundle) in enumerate(zip(agents, bundles, strict=True)):
            vision = late[i].vision if late is not None else []
            for j, out in enumerate(previous, start=1):
                if out.result is not None:
                    agent.record_plan(
                        Plan(publisher=f"agent/{j}", step=k - 1, seq=0, agent=j,
                             inputs_mps2=out.result.plan_mps2.tolist())
                    )  # fmt: skip
            outputs.append(agent.step(msgspec.structs.replace(bundle, vision=vision)))
        previous = outputs
        world.advance(np.array([o.u_mps2 for o in outputs]))
    assert len(compared) > 30
    # What is left is the wind between bundles, which the agent interpolates linearly (the
    # paper wind's curvature: up to 5e-5 m over 0.2 s); one step of input off would be 1e-3.
    assert max(compared) < 2e-4, max(compared)
