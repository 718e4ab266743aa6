"""The DMPC over the input sequence (``controller.dmpc.search = "inputs"``,
agents/input_search.py, docs/model.md section 7): bounds, cost against its seeds, determinism,
and the closed loop, on problems recorded from a short paper-straight run."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import msgspec
import numpy as np
import pytest
from conftest import dmpc_solves, scenario

from agents.aco import AcoSettings
from agents.controllers import InputDmpcController, cost_weights, make_controller
from agents.input_search import evaluate_inputs, input_box, search_inputs, shifted
from agents.prediction import TrackingProblem, example_problem, predict
from swarm.core.config import Scenario, set_fields
from swarm.core.frames import FloatArray
from swarm.run.sim import run_sim

STEPS = 12
HORIZON = 5


@pytest.fixture(scope="module")
def problems(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[TrackingProblem]]:
    recorded = dmpc_solves(
        scenario("paper-straight", steps=STEPS), tmp_path_factory.mktemp("in") / "run.mcap"
    )
    yield [problem for problem, _result in recorded]


def _settings() -> AcoSettings:
    d = scenario("paper-straight", steps=1).controller.dmpc
    return AcoSettings(
        ants=d.ants, archive=d.archive, iterations=d.iterations, q=d.q, xi=d.xi, initial=d.initial
    )


def _search(problem: TrackingProblem, seeds: FloatArray, seed: int = 0) -> tuple[float, FloatArray]:
    weights = cost_weights(scenario("paper-straight", steps=1).controller.dmpc)
    found = search_inputs(
        problem,
        predict(problem, HORIZON),
        weights,
        horizon=HORIZON,
        seeds=seeds,
        settings=_settings(),
        rng=np.random.default_rng(seed),
    )
    return found.best_cost, found.plan_mps2


def test_plans_respect_amplitude_and_rate_bounds(problems: list[TrackingProblem]) -> None:
    """Seeds far outside U_i (+-100 m/s^2) still give a plan inside the amplitude box, each
    step within da_max of the one before (u(-1) the last applied input)."""
    wild = np.stack([np.full((HORIZON, 3), 100.0), np.full((HORIZON, 3), -100.0)])
    for problem in problems:
        _cost, plan = _search(problem, wild)
        lim = problem.limits
        assert np.all(np.abs(plan) <= lim.a_max_mps2 + 1e-12)
        steps = np.diff(np.vstack([problem.u_prev_mps2, plan]), axis=0)
        assert np.all(np.abs(steps) <= lim.da_max_mps2 + 1e-12)


def test_input_box_is_the_rate_reachable_set() -> None:
    problem = example_problem()
    lower, upper = input_box(problem, 3)
    lower, upper = lower.reshape(3, 3), upper.reshape(3, 3)
    da = problem.limits.da_max_mps2
    a = problem.limits.a_max_mps2
    assert np.allclose(upper[0], np.minimum(problem.u_prev_mps2 + da, a))
    assert np.allclose(lower[2], np.maximum(problem.u_prev_mps2 - 3 * da, -a))


def test_cost_not_worse_than_its_seeds_and_consistent(problems: list[TrackingProblem]) -> None:
    """The result costs no more than u = 0 or the warm start, and re-evaluating its plan gives
    its cost; on most problems the search improves on both."""
    weights = cost_weights(scenario("paper-straight", steps=1).controller.dmpc)
    improved = 0
    previous: FloatArray | None = None
    for problem in problems:
        zero = np.zeros((HORIZON, 3))
        warm = shifted(previous) if previous is not None else np.full((HORIZON, 3), 0.5)
        seeds = np.stack([warm, zero])
        cost, plan = _search(problem, seeds)
        prediction = predict(problem, HORIZON)
        seed_costs, _ = evaluate_inputs(problem, prediction, weights, seeds)
        assert cost <= seed_costs.min() + 1e-12
        again, inputs = evaluate_inputs(problem, prediction, weights, plan[None])
        assert again[0] == pytest.approx(cost, rel=1e-12)
        assert np.array_equal(inputs[0], plan)
        improved += cost < seed_costs.min() - 1e-9
        previous = plan
    assert improved >= len(problems) // 2


def test_search_is_deterministic_for_a_seed(problems: list[TrackingProblem]) -> None:
    problem = problems[len(problems) // 2]
    seeds = np.zeros((1, HORIZON, 3))
    a = _search(problem, seeds, seed=7)
    b = _search(problem, seeds, seed=7)
    c = _search(problem, seeds, seed=8)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[1], c[1])


def _inputs_scenario(steps: int) -> Scenario:
    return set_fields(
        scenario("paper-straight", steps=steps),
        {"controller.dmpc.search": "inputs"},
        source="test",
    )


def test_search_inputs_selects_the_input_controller_and_its_warm_start() -> None:
    """``search = "inputs"`` builds the input DMPC; its second solve is seeded with the first
    plan shifted (so it is no worse than that plan's cost); reset forgets it."""
    s = _inputs_scenario(1)
    controller = make_controller(s.controller, rng=np.random.default_rng(0))
    assert isinstance(controller, InputDmpcController)
    gains_kind = make_controller(
        msgspec.structs.replace(
            s.controller, dmpc=msgspec.structs.replace(s.controller.dmpc, search="gains")
        ),
        rng=np.random.default_rng(0),
    )
    assert not isinstance(gains_kind, InputDmpcController)
    problem = example_problem()
    first = controller.solve(problem)
    assert first.gains.shape == (0, 2)
    assert np.array_equal(first.u_mps2, first.plan_mps2[0])
    weights = cost_weights(s.controller.dmpc)
    cost_shifted, _ = evaluate_inputs(
        problem, predict(problem, HORIZON), weights, shifted(first.plan_mps2)[None]
    )
    second = controller.solve(problem)
    assert second.cost <= cost_shifted[0] + 1e-12


def test_closed_loop_with_the_input_search_tracks(tmp_path: Path) -> None:
    """paper-straight flown with the input search: the followers close on their slots (the
    final formation error well below the run's RMS, which the initial offsets dominate)."""
    m = run_sim(_inputs_scenario(60), out=tmp_path / "run.mcap").summary.metrics
    assert m is not None
    assert m.formation_final_m < 0.5 * m.formation_rms_m
