"""AgentLogic on the world's own sensor bundles: the error it reports against the truth.

A WorldModel produces each step's Sensors bundles; the agents turn them into inputs, which
drive the world. With noise-free sensors the reconstructed neighbour positions are exact, so
the telemetry error can be computed independently from the world's true state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import msgspec
import numpy as np
import pytest

from agents.agent import AgentLogic, AgentOutput, agent_rng
from agents.interface import ControlResult
from agents.prediction import TrackingProblem
from swarm.core.config import Scenario, load_scenario, sensing_targets
from swarm.core.frames import circular_mean, wrap_angle
from swarm.core.messages import Sensors
from world.simulation import WorldModel


@dataclass(frozen=True)
class Step:
    t_s: float
    x: np.ndarray  # (N, 6) true state when the bundles were taken
    bundles: list[Sensors]
    outputs: list[AgentOutput]


def _scenario(name: str, *, steps: int = 15, calm: bool = False, **changes: object) -> Scenario:
    scenario = load_scenario(name)
    scenario = msgspec.structs.replace(
        scenario, time=msgspec.structs.replace(scenario.time, steps=steps)
    )
    if calm:
        scenario = msgspec.structs.replace(
            scenario, wind=msgspec.structs.replace(scenario.wind, components=[])
        )
    if changes:
        scenario = msgspec.structs.replace(scenario, **changes)
    return scenario


def _fly(scenario: Scenario, *, drive: bool = True, states: np.ndarray | None = None) -> list[Step]:
    """Run world and agents in lockstep; ``drive=False`` feeds the world zero commands."""
    world = WorldModel(scenario)
    if states is not None:
        world.x = states.copy()
    agents = [AgentLogic(scenario, i) for i in range(1, scenario.n_agents + 1)]
    log = []
    for _ in range(scenario.time.steps):
        bundles = world.sensor_bundles()
        outputs = [agent.step(b) for agent, b in zip(agents, bundles, strict=True)]
        log.append(Step(world.t_s, world.x.copy(), bundles, outputs))
        commands = np.array([o.u_mps2 for o in outputs])
        world.advance(commands if drive else np.zeros_like(commands))
    return log


def _rotation_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _true_error(scenario: Scenario, x: np.ndarray, i: int) -> np.ndarray:
    """e = mean_j x_ref_ij - x_i from the true states, follower index i (0-based)."""
    offsets = np.asarray(scenario.formation.offsets_m)
    targets = sensing_targets(scenario)[i]
    refs = []
    for j in targets:
        d = offsets[i] - offsets[j]
        if scenario.formation.frame == "heading":
            d = _rotation_z(x[j, 4] - scenario.reference.heading_rad) @ d
        refs.append(x[j, :3] + d)
    e_pos = np.mean(refs, axis=0) - x[i, :3]
    s = x[targets, 3:]
    mean_s = np.array([s[:, 0].mean(), *circular_mean(s[:, 1:], axis=0)])
    e_s = mean_s - x[i, 3:]
    e_s[1] = float(wrap_angle(e_s[1]))
    return np.concatenate([e_pos, e_s])


@pytest.mark.parametrize("name", ["paper-straight", "paper-turn", "paper-8"])
def test_follower_position_error_is_the_true_error(name: str) -> None:
    """Noise-free vision reconstructs neighbours exactly, in closed loop with the paper wind."""
    scenario = _scenario(name, steps=12)
    targets = sensing_targets(scenario)
    for step in _fly(scenario):
        for i in range(1, scenario.n_agents):
            out = step.outputs[i]
            assert out.neighbours_seen == len(targets[i])
            assert out.result is not None
            expected = _true_error(scenario, step.x, i)
            np.testing.assert_allclose(out.error[:3], expected[:3], atol=1e-9)


def _spread_states(scenario: Scenario) -> np.ndarray:
    """Distinct straight-flight states (level, varied speed and heading) at the start."""
    world = WorldModel(scenario)
    x = world.x.copy()
    n = scenario.n_agents
    x[:, 3] = np.linspace(4.0, 8.0, n)
    x[:, 4] = wrap_angle(np.pi / 2 + np.linspace(-0.6, 0.6, n) + np.array([0, 3.0, 0, -3.0])[:n])
    x[:, 5] = 0.0
    return x


@pytest.mark.parametrize("frame", ["inertial", "heading"])
def test_follower_full_error_with_constant_velocity_neighbours(frame: str) -> None:
    """Zero commands in calm air: neighbours fly straight, so from the second measurement on
    the difference estimator is exact and the whole error (position and state) is the truth."""
    scenario = _scenario("paper-straight", steps=8, calm=True)
    scenario = msgspec.structs.replace(
        scenario, formation=msgspec.structs.replace(scenario.formation, frame=frame)
    )
    log = _fly(scenario, drive=False, states=_spread_states(scenario))
    for step in log[1:]:
        for i in range(1, scenario.n_agents):
            np.testing.assert_allclose(
                step.outputs[i].error, _true_error(scenario, step.x, i), atol=1e-8
            )
    # Before a second measurement the neighbour's velocity is unknown: its state is taken
    # as the agent's own, so the state error is zero; the position error is still exact.
    first = log[0]
    for i in range(1, scenario.n_agents):
        np.testing.assert_allclose(first.outputs[i].error[3:], 0.0, atol=1e-12)
        if frame == "inertial":
            np.testing.assert_allclose(
                first.outputs[i].error[:3], _true_error(scenario, first.x, i)[:3], atol=1e-9
            )


def test_leader_tracks_the_reference() -> None:
    scenario = _scenario("paper-turn", steps=30)
    world = WorldModel(scenario)
    for step in _fly(scenario):
        out = step.outputs[0]
        assert out.result is not None
        assert out.neighbours_seen == 1
        ref = world.reference.sample(step.t_s)
        expected = np.concatenate([ref.pos_m - step.x[0, :3], ref.state - step.x[0, 3:]])
        expected[4] = float(wrap_angle(expected[4]))
        np.testing.assert_allclose(out.error, expected, atol=1e-12)
        assert step.bundles[0].reference is not None
        assert all(b.reference is None for b in step.bundles[1:])


def test_problem_wind_terms(monkeypatch: pytest.MonkeyPatch) -> None:
    """Leader: dw = -w (the navigator is not blown), dw_dot = -dw/dt by differences.
    Followers: the reference moves with the same (uniform) wind, dw = 0, dw_dot = 0."""
    scenario = _scenario("paper-straight", steps=6)
    world = WorldModel(scenario)
    agents = [AgentLogic(scenario, i) for i in range(1, scenario.n_agents + 1)]
    seen: list[list[TrackingProblem]] = [[] for _ in agents]
    for index, agent in enumerate(agents):
        solve = agent.controller.solver.solve

        def spy(problem: TrackingProblem, _solve: Any = solve, _i: int = index) -> ControlResult:
            seen[_i].append(problem)
            result: ControlResult = _solve(problem)
            return result

        monkeypatch.setattr(agent.controller.solver, "solve", spy)
    winds = []
    for _ in range(scenario.time.steps):
        winds.append(world.wind_now()[0].copy())
        outs = [a.step(b) for a, b in zip(agents, world.sensor_bundles(), strict=True)]
        world.advance(np.array([o.u_mps2 for o in outs]))
    ts = scenario.time.ts_s
    for k, problem in enumerate(seen[0]):
        np.testing.assert_allclose(problem.own_wind_mps, winds[k], atol=1e-12)
        np.testing.assert_allclose(problem.wind_difference_mps, -winds[k], atol=1e-12)
        expected_rate = np.zeros(3) if k == 0 else -(winds[k] - winds[k - 1]) / ts
        np.testing.assert_allclose(problem.wind_difference_rate_mps2, expected_rate, atol=1e-9)
    assert np.any(seen[0][-1].wind_difference_rate_mps2 != 0.0)
    for problems in seen[1:]:
        for problem in problems:
            np.testing.assert_allclose(problem.wind_difference_mps, 0.0, atol=1e-12)
            np.testing.assert_array_equal(problem.wind_difference_rate_mps2, 0.0)


def test_follower_without_any_neighbour_holds_its_input() -> None:
    scenario = _scenario("paper-straight")
    world = WorldModel(scenario)
    bundle = world.sensor_bundles()[3]  # UAV 4 observes 2 and 3
    agent = AgentLogic(scenario, 4)
    blind = msgspec.structs.replace(bundle, vision=[])
    out = agent.step(blind)
    assert out.result is None
    assert out.neighbours_seen == 0
    np.testing.assert_array_equal(out.u_mps2, 0.0)
    np.testing.assert_array_equal(out.error, 0.0)
    # A measurement of a UAV it does not observe (the leader) is not a neighbour either.
    leader_view = world.sensor_bundles()[1].vision  # UAV 2 looking at UAV 1
    foreign = msgspec.structs.replace(blind, step=1, vision=leader_view)
    out = agent.step(foreign)
    assert out.result is None and out.neighbours_seen == 0


def test_leader_without_reference_holds_its_last_input() -> None:
    scenario = _scenario("paper-straight")
    world = WorldModel(scenario)
    agent = AgentLogic(scenario, 1)
    first = agent.step(world.sensor_bundles()[0])
    assert first.result is not None
    assert np.any(first.u_mps2 != 0.0)
    world.advance(np.array([first.u_mps2, np.zeros(3), np.zeros(3), np.zeros(3)]))
    bundle = msgspec.structs.replace(world.sensor_bundles()[0], reference=None)
    held = agent.step(bundle)
    assert held.result is None
    assert held.neighbours_seen == 0
    np.testing.assert_array_equal(held.u_mps2, first.u_mps2)


def test_follower_keeps_flying_on_a_stale_track() -> None:
    """A lost frame: the neighbour is predicted forward by its age (exact at constant velocity)."""
    scenario = _scenario("paper-straight", steps=4, calm=True)
    states = _spread_states(scenario)
    world = WorldModel(scenario)
    world.x = states.copy()
    agent = AgentLogic(scenario, 2)  # observes the leader only
    for k in range(4):
        bundle = world.sensor_bundles()[1]
        if k == 3:
            bundle = msgspec.structs.replace(bundle, vision=[])
        out = agent.step(bundle)
        if k >= 1:
            assert out.result is not None and out.neighbours_seen == 1
            np.testing.assert_allclose(out.error, _true_error(scenario, world.x, 1), atol=1e-8)
        world.advance(np.zeros((scenario.n_agents, 3)))


@pytest.mark.parametrize("kind", ["backstepping", "dmpc", "qp"])
def test_agents_are_deterministic(kind: str) -> None:
    scenario = _scenario("paper-straight", steps=6)
    scenario = msgspec.structs.replace(
        scenario, controller=msgspec.structs.replace(scenario.controller, kind=kind)
    )
    a, b = _fly(scenario), _fly(scenario)
    for sa, sb in zip(a, b, strict=True):
        np.testing.assert_array_equal(sa.x, sb.x)
        for oa, ob in zip(sa.outputs, sb.outputs, strict=True):
            np.testing.assert_array_equal(oa.u_mps2, ob.u_mps2)
            np.testing.assert_array_equal(oa.error, ob.error)
    # The input sent is the controller's, within the input set.
    lim = scenario.vehicle
    for step in a:
        for out in step.outputs:
            assert out.result is not None
            np.testing.assert_array_equal(out.u_mps2, out.result.u_mps2)
            assert np.all(np.abs(out.u_mps2) <= np.asarray(lim.a_max_mps2) + 1e-8)


def test_agent_generators_are_distinct_and_reproducible() -> None:
    draws = [agent_rng(7, i).random(4) for i in (1, 2, 1)]
    np.testing.assert_array_equal(draws[0], draws[2])
    assert not np.array_equal(draws[0], draws[1])
    assert not np.array_equal(agent_rng(7, 1).random(4), agent_rng(8, 1).random(4))
