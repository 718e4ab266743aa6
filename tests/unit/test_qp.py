"""The exact-QP reference solver: condensed cost vs a direct simulation, optimality, constraints.

The condensed cost is checked against an independent simulation of the linear error model
(discretised here with scipy.linalg.expm, not agents.error_model), the solution against the
unconstrained minimiser, random feasible sequences and SLSQP.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from conftest import dmpc_solves, scenario
from helpers.prediction import TS, WEIGHTS, N
from helpers.qp import assert_input_constraints, direct_cost, random_problem, satisfies_rows

from agents.controllers import cost_weights
from agents.prediction import InputLimits, TrackingProblem
from agents.qp import QpController, condense, solve_condensed
from swarm.core.config import load_scenario


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> list[TrackingProblem]:
    """Problems seen by the DMPC agents in a 20-step paper-straight run."""
    out = tmp_path_factory.mktemp("qp") / "run.mcap"
    problems = [
        problem for problem, _result in dmpc_solves(scenario("paper-straight", steps=20), out)
    ]
    assert len(problems) == 80
    return problems


def test_condensed_cost_on_recorded_problems(recorded: list[TrackingProblem]) -> None:
    rng = np.random.default_rng(0)
    for problem in recorded[::5]:
        qp = condense(problem, WEIGHTS, N)
        U = rng.uniform(-5.0, 5.0, 3 * N)
        assert qp.cost(U) == pytest.approx(direct_cost(problem, WEIGHTS, U), rel=1e-9)


def test_solution_satisfies_bounds_on_recorded_problems(recorded: list[TrackingProblem]) -> None:
    for problem in recorded:
        U = solve_condensed(condense(problem, WEIGHTS, N))
        assert_input_constraints(problem, U)


def test_unconstrained_solution_is_the_stationary_point() -> None:
    """No constraint active: U = -H^-1 f (and the gradient vanishes)."""
    wide = InputLimits(
        a_max_mps2=np.full(3, 1e3),
        da_max_mps2=np.full(3, 1e3),
        v_min_mps=0.5,
        v_max_mps=100.0,
        gamma_max_rad=1.5,
    )
    rng = np.random.default_rng(4)
    for n_refs in (1, 2, 3):
        problem = random_problem(rng, n_refs, limits=wide, spread=0.3)
        qp = condense(problem, WEIGHTS, N)
        U = solve_condensed(qp)
        stationary = -np.linalg.solve(qp.H, qp.f)
        z = np.concatenate([stationary, qp.A @ stationary])
        assert np.all(z > qp.lower + 1e-3) and np.all(z < qp.upper - 1e-3)  # really inactive
        np.testing.assert_allclose(U, stationary, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(qp.H @ U + qp.f, 0.0, atol=1e-7 * (1 + np.abs(qp.f).max()))
        # The constant term makes the minimum the cost, which is >= 0 as a sum of squares.
        assert qp.cost(U) >= -1e-9
        assert qp.cost(U) == pytest.approx(direct_cost(problem, WEIGHTS, U), rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("axis", [0, 2])
def test_speed_and_pitch_limits_hold_when_feasible(axis: int) -> None:
    """A reference far ahead and above pulls u_x, u_z up; v_max and gamma_max stop them."""
    limits = InputLimits(
        a_max_mps2=np.full(3, 5.0),
        da_max_mps2=np.full(3, 5.0),
        v_min_mps=1.0,
        v_max_mps=8.0,
        gamma_max_rad=0.3,
    )
    own_state = np.array([7.9, 0.0, 0.29])
    ref_state = np.array([[15.0, 0.0, 0.6]])
    problem = TrackingProblem(
        own_pos_m=np.zeros(3),
        own_state=own_state,
        u_prev_mps2=np.zeros(3),
        ref_pos_m=np.array([[30.0, 0.0, 20.0]]),
        ref_state=ref_state,
        ref_state_rate=np.zeros((1, 3)),
        ref_wind_mps=np.zeros((1, 3)),
        ref_input_mps2=np.zeros((1, 3)),
        own_wind_mps=np.zeros(3),
        wind_difference_rate_mps2=np.zeros(3),
        ts_s=TS,
        limits=limits,
    )
    qp = condense(problem, WEIGHTS, N)
    U = solve_condensed(qp)
    u = U.reshape(N, 3)
    v = own_state[0] + TS * np.cumsum(u[:, 0])
    gamma = own_state[2] + TS / own_state[0] * np.cumsum(u[:, 2])
    predicted = v if axis == 0 else gamma
    bound = limits.v_max_mps if axis == 0 else limits.gamma_max_rad
    # Soft rows: DAQP trades a violation of order rho_soft x gradient (~1e-5) for cost.
    assert np.all(predicted <= bound + 1e-4)
    # ... and they bind: without them the optimum would go past the bound.
    free = -np.linalg.solve(qp.H, qp.f).reshape(N, 3)
    unconstrained = (
        own_state[0] + TS * np.cumsum(free[:, 0])
        if axis == 0
        else own_state[2] + TS / own_state[0] * np.cumsum(free[:, 2])
    )
    assert np.max(unconstrained) > bound + 1e-3


def test_hessian_is_positive_definite(recorded: list[TrackingProblem]) -> None:
    for problem in recorded[::10]:
        H = condense(problem, WEIGHTS, N).H
        assert np.linalg.eigvalsh(H).min() > 0.0


@pytest.mark.parametrize("index", [0, 5, 17, 33, 50, 79])
def test_solution_matches_slsqp(recorded: list[TrackingProblem], index: int) -> None:
    """An independent solver on the hard-constrained problem reaches the same optimum."""
    problem = recorded[index]
    qp = condense(problem, WEIGHTS, N)
    U = solve_condensed(qp)
    if not satisfies_rows(qp, U, 1e-7):
        pytest.skip("soft rows relaxed: not the hard-constrained problem SLSQP solves")
    n_u = 3 * N
    constraints = [
        {"type": "ineq", "fun": lambda x: qp.upper[n_u:] - qp.A @ x, "jac": lambda x: -qp.A},
        {"type": "ineq", "fun": lambda x: qp.A @ x - qp.lower[n_u:], "jac": lambda x: qp.A},
    ]
    ref = scipy.optimize.minimize(
        qp.cost,
        np.zeros(n_u),
        jac=lambda x: qp.H @ x + qp.f,
        bounds=list(zip(qp.lower[:n_u], qp.upper[:n_u], strict=True)),
        constraints=constraints,
        method="SLSQP",
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert qp.cost(U) <= ref.fun + 1e-6 * (1.0 + abs(ref.fun))
    assert qp.cost(U) == pytest.approx(ref.fun, rel=1e-5, abs=1e-6)


def test_qp_controller_result(recorded: list[TrackingProblem]) -> None:
    controller = QpController(horizon=N, weights=cost_weights(load_scenario().controller.dmpc))
    for problem in recorded[::9]:
        result = controller.solve(problem)
        qp = condense(problem, WEIGHTS, N)
        U = solve_condensed(qp)
        np.testing.assert_allclose(result.plan_mps2.ravel(), U)
        np.testing.assert_array_equal(result.plan_mps2[0], result.u_mps2)
        assert result.cost == pytest.approx(qp.cost(U))
        assert result.gains.shape == (0, 2)
