"""The controllers behind one interface (Algorithms I and II), on problems from real runs.

The problems are recorded by spying on DmpcController.solve during a short swarm.run.sim run of
each builtin 4-UAV scenario, so they carry the estimator's real references and rates.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable, Iterator

import msgspec
import numpy as np
import pytest
from conftest import dmpc_solves, scenario

from agents.aco import AcoSettings, draw, minimise
from agents.controllers import (
    BacksteppingController,
    DmpcController,
    cost_weights,
    input_limits,
    make_controller,
)
from agents.gain_search import gain_sequences, search_gains
from agents.interface import ControlResult
from agents.prediction import CostWeights, Prediction, TrackingProblem, predict, rollout
from agents.qp import QpController
from swarm.core.config import Scenario, load_scenario

STEPS = 20
Recorded = list[tuple[TrackingProblem, ControlResult]]


def _short(name: str, **controller: object) -> Scenario:
    """The built-in scenario, STEPS steps of the DMPC, with the given DMPC settings."""
    base = scenario(name, steps=STEPS)
    dmpc = msgspec.structs.replace(base.controller.dmpc, **controller)
    return msgspec.structs.replace(
        base, controller=msgspec.structs.replace(base.controller, dmpc=dmpc)
    )


@pytest.fixture(scope="module", params=["paper-straight", "paper-turn"])
def run(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[Scenario, Recorded]]:
    scenario = _short(request.param)
    recorded = dmpc_solves(scenario, tmp_path_factory.mktemp("dmpc") / "run.mcap")
    assert len(recorded) == STEPS * scenario.n_agents
    yield scenario, recorded


def _backstepping(scenario: Scenario) -> BacksteppingController:
    c = scenario.controller
    return BacksteppingController(
        k1=c.backstepping.k1,
        k2=c.backstepping.k2,
        horizon=c.dmpc.horizon,
        weights=cost_weights(c.dmpc),
    )


def test_dmpc_cost_never_above_backstepping_in_a_run(run: tuple[Scenario, Recorded]) -> None:
    """The warm start holds the fixed gains: Algorithm II's predicted cost <= Algorithm I's."""
    scenario, recorded = run
    algorithm_1 = _backstepping(scenario)
    strictly_better = 0
    for problem, result in recorded:
        reference = algorithm_1.solve(problem).cost
        assert result.cost <= reference + 1e-9 * (1.0 + reference)
        strictly_better += result.cost < reference - 1e-9 * (1.0 + reference)
    # The optimiser does something: it beats the fixed gains on many steps.
    assert strictly_better >= len(recorded) // 4


def test_dmpc_result_is_consistent(run: tuple[Scenario, Recorded]) -> None:
    """Gains in the box, plan[0] == u, and (gains -> rollout) reproduces cost and plan."""
    scenario, recorded = run
    dmpc = scenario.controller.dmpc
    weights = cost_weights(dmpc)
    for problem, result in recorded:
        assert result.gains.shape == (dmpc.horizon, 2)
        assert np.all(result.gains >= dmpc.gain_min)
        assert np.all(result.gains <= dmpc.gain_max)
        # One pair for the horizon (gains_per_step = false in the builtins).
        np.testing.assert_array_equal(result.gains, np.tile(result.gains[0], (dmpc.horizon, 1)))
        assert result.plan_mps2.shape == (dmpc.horizon, 3)
        np.testing.assert_array_equal(result.plan_mps2[0], result.u_mps2)
        again = rollout(
            problem,
            predict(problem, dmpc.horizon),
            weights,
            result.gains[None, :, 0],
            result.gains[None, :, 1],
        )
        assert again.cost[0] == pytest.approx(result.cost, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(again.inputs_mps2[0], result.plan_mps2, rtol=1e-12, atol=1e-12)
        lim = problem.limits
        assert np.all(np.abs(result.u_mps2) <= lim.a_max_mps2 + 1e-12)
        assert np.all(np.abs(result.u_mps2 - problem.u_prev_mps2) <= lim.da_max_mps2 + 1e-12)


def test_backstepping_controller_result(run: tuple[Scenario, Recorded]) -> None:
    scenario, recorded = run
    c = scenario.controller
    controller = _backstepping(scenario)
    horizon = c.dmpc.horizon
    for problem, _ in recorded[::7]:
        result = controller.solve(problem)
        np.testing.assert_array_equal(result.plan_mps2[0], result.u_mps2)
        np.testing.assert_array_equal(
            result.gains, np.tile([c.backstepping.k1, c.backstepping.k2], (horizon, 1))
        )
        again = rollout(
            problem,
            predict(problem, horizon),
            cost_weights(c.dmpc),
            np.full((1, horizon), c.backstepping.k1),
            np.full((1, horizon), c.backstepping.k2),
        )
        assert again.cost[0] == result.cost
        np.testing.assert_array_equal(again.inputs_mps2[0], result.plan_mps2)


@pytest.mark.parametrize("per_step", [False, True])
def test_fresh_dmpc_on_recorded_problems(run: tuple[Scenario, Recorded], per_step: bool) -> None:
    """A new controller (both gain parametrisations) also never loses to Algorithm I."""
    scenario, recorded = run
    config = msgspec.structs.replace(scenario.controller.dmpc, gains_per_step=per_step)
    c = scenario.controller
    controller = DmpcController(
        config=config,
        fixed_gains=(c.backstepping.k1, c.backstepping.k2),
        weights=cost_weights(config),
        rng=np.random.default_rng(123),
    )
    algorithm_1 = _backstepping(scenario)
    for problem, _ in recorded[::3]:
        result = controller.solve(problem)
        reference = algorithm_1.solve(problem).cost
        assert result.cost <= reference + 1e-9 * (1.0 + reference)
        assert result.gains.shape == (config.horizon, 2)
        assert np.all((result.gains >= config.gain_min) & (result.gains <= config.gain_max))
        np.testing.assert_array_equal(result.plan_mps2[0], result.u_mps2)


def test_dmpc_warm_starts_from_its_previous_best(run: tuple[Scenario, Recorded]) -> None:
    """Solving the same problem again can only improve: the previous best is a seed."""
    scenario, recorded = run
    c = scenario.controller
    controller = DmpcController(
        config=c.dmpc,
        fixed_gains=(c.backstepping.k1, c.backstepping.k2),
        weights=cost_weights(c.dmpc),
        rng=np.random.default_rng(77),
    )
    for problem, _ in recorded[::2]:
        first = controller.solve(problem).cost
        second = controller.solve(problem).cost
        assert second <= first


def test_dmpc_replays_with_the_same_generator(run: tuple[Scenario, Recorded]) -> None:
    scenario, recorded = run
    c = scenario.controller

    def make(seed: int) -> DmpcController:
        return DmpcController(
            config=c.dmpc,
            fixed_gains=(c.backstepping.k1, c.backstepping.k2),
            weights=cost_weights(c.dmpc),
            rng=np.random.default_rng(seed),
        )

    a, b, other = make(5), make(5), make(6)
    differs = False
    for problem, _ in recorded[:12]:
        ra, rb, ro = a.solve(problem), b.solve(problem), other.solve(problem)
        np.testing.assert_array_equal(ra.gains, rb.gains)
        np.testing.assert_array_equal(ra.plan_mps2, rb.plan_mps2)
        assert ra.cost == rb.cost
        differs |= not np.array_equal(ra.gains, ro.gains)
    assert differs


def test_make_controller_kinds() -> None:
    scenario = load_scenario("paper-straight")
    rng = np.random.default_rng(0)
    for kind, cls in (
        ("backstepping", BacksteppingController),
        ("dmpc", DmpcController),
        ("qp", QpController),
    ):
        config = msgspec.structs.replace(scenario.controller, kind=kind)
        controller = make_controller(config, rng=rng)
        assert isinstance(controller, cls)
        assert controller.name == kind


def test_limits_and_weights_from_config() -> None:
    scenario = load_scenario("paper-straight")
    lim = input_limits(scenario.vehicle)
    np.testing.assert_array_equal(lim.a_max_mps2, scenario.vehicle.a_max_mps2)
    np.testing.assert_array_equal(lim.da_max_mps2, scenario.vehicle.da_max_mps2)
    assert (lim.v_min_mps, lim.v_max_mps, lim.gamma_max_rad) == (
        scenario.vehicle.v_min_mps,
        scenario.vehicle.v_max_mps,
        scenario.vehicle.gamma_max_rad,
    )
    w = cost_weights(scenario.controller.dmpc)
    np.testing.assert_array_equal(w.p_diag, [1, 1, 1, 0.1, 0.1, 0.1])
    np.testing.assert_array_equal(w.g_diag, [10, 10, 10, 1, 1, 1])
    np.testing.assert_array_equal(w.q_diag, [0.1, 0.1, 0.1])
    np.testing.assert_array_equal(w.r_diag, [0.1, 0.1, 0.1])


def _plan_keeping_cost(
    problem: TrackingProblem,
    prediction: Prediction,
    weights: CostWeights,
    horizon: int,
    plans: list[tuple[float, np.ndarray]],
    previous: np.ndarray,
    change_weight: float,
) -> Callable[[np.ndarray], np.ndarray]:
    """The rollout's cost of decision vectors plus the gain-change penalty; appends each
    batch's best (objective, plan)."""

    def cost(x: np.ndarray) -> np.ndarray:
        k1, k2 = gain_sequences(x, horizon)
        result = rollout(problem, prediction, weights, k1, k2)
        objective = result.cost.copy()
        for j in range(x.shape[1]):  # coordinate by coordinate, as the kernel adds them
            objective += change_weight * (x[:, j] - previous[j]) ** 2
        i = int(np.argmin(objective))
        plans.append((float(objective[i]), result.inputs_mps2[i]))
        return objective

    return cost


@pytest.mark.parametrize(("per_step", "change_weight"), [(False, 0.0), (True, 0.0), (False, 1.0)])
def test_compiled_search_replays_aco_over_rollout(
    run: tuple[Scenario, Recorded], per_step: bool, change_weight: float
) -> None:
    """agents/gain_search.py is ACO_R (agents.aco.minimise) over the rollout's cost (plus the
    gain-change penalty), bit for bit: the same draws give the same gains, cost and plan."""
    scenario, recorded = run
    config = msgspec.structs.replace(scenario.controller.dmpc, gains_per_step=per_step)
    horizon = config.horizon
    weights = cost_weights(config)
    settings = AcoSettings(
        ants=config.ants,
        archive=config.archive,
        iterations=config.iterations,
        q=config.q,
        xi=config.xi,
        initial=config.initial,
    )
    d = 2 * horizon if per_step else 2
    lower, upper = np.full(d, config.gain_min), np.full(d, config.gain_max)
    seeds = np.stack([np.full(d, 1.0), np.full(d, 30.0)])  # the second is clipped to the box
    previous = np.full(d, 2.0)
    for index, (problem, _) in enumerate(recorded[::5]):
        prediction = predict(problem, horizon)
        plans: list[tuple[float, np.ndarray]] = []
        reference = minimise(
            _plan_keeping_cost(
                problem, prediction, weights, horizon, plans, previous, change_weight
            ),
            lower=lower,
            upper=upper,
            seeds=seeds,
            settings=settings,
            rng=np.random.default_rng(index),
        )
        found = search_gains(
            problem,
            prediction,
            weights,
            horizon=horizon,
            seeds=seeds,
            lower=lower,
            upper=upper,
            settings=settings,
            draws=draw(
                settings, lower=lower, upper=upper, seeds=2, rng=np.random.default_rng(index)
            ),
            previous=previous,
            change_weight=change_weight,
        )
        np.testing.assert_array_equal(found.best, reference.best)
        penalty = change_weight * float(np.sum((reference.best - previous) ** 2))
        assert found.best_cost == reference.best_cost - penalty  # reported: eq. 12 alone
        best_plan = min(plans, key=lambda p: p[0])[1]  # first of the lowest: what the kernel keeps
        np.testing.assert_array_equal(found.plan_mps2, best_plan)


def test_the_warm_up_compiles_what_a_real_solve_runs() -> None:
    """In a fresh process, after the controllers' warm-up the first real steps add no kernel
    specialisation (a different array type, e.g. read-only or F-ordered, costs seconds of JIT
    in the first control step of every agent process with a cold cache)."""
    script = """
from swarm.core import config as cfg
from agents.agent import AgentLogic
from agents import gain_search, prediction
from world.simulation import WorldModel
s = cfg.load_scenario("paper-straight")
agents = [AgentLogic(s, i) for i in range(1, 5)]
kernels = (gain_search._search_kernel, prediction._predict_kernel, prediction.rollout_kernel)
before = [len(k.signatures) for k in kernels]
world = WorldModel(s)
for _ in range(3):
    for agent, bundle in zip(agents, world.sensor_bundles()):
        agent.step(bundle)
    world.advance(world.u_applied)
print(before, [len(k.signatures) for k in kernels])
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=True
    )
    before, after = done.stdout.strip().split("] [")
    assert before + "]" == "[" + after, done.stdout
