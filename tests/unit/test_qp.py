"""The exact-QP reference solver: condensed cost vs a direct simulation, optimality, constraints.

The condensed cost is checked against an independent simulation of the linear error model
(discretised here with scipy.linalg.expm, not agents.error_model), the solution against the
unconstrained minimiser, random feasible sequences and SLSQP.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.controllers import DmpcController, cost_weights
from agents.interface import ControlResult
from agents.prediction import CostWeights, InputLimits, TrackingProblem
from agents.qp import CondensedQp, QpController, condense, solve_condensed
from swarm.core.config import load_scenario
from swarm.core.frames import wrap_angle
from swarm.run.sim import run_sim

N = 5
TS = 0.1
WEIGHTS = CostWeights(
    p_diag=np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1]),
    g_diag=np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0]),
    q_diag=np.full(3, 0.1),
    r_diag=np.full(3, 0.1),
)
seeds = st.integers(0, 2**32 - 1)


def _random_problem(
    rng: np.random.Generator, n_refs: int, *, limits: InputLimits | None = None, spread: float = 5.0
) -> TrackingProblem:
    if limits is None:
        limits = InputLimits(
            a_max_mps2=rng.uniform(0.5, 6.0, 3),
            da_max_mps2=rng.uniform(0.2, 6.0, 3),
            v_min_mps=1.0,
            v_max_mps=20.0,
            gamma_max_rad=0.6,
        )
    own_pos = rng.normal(0.0, 5.0, 3)
    own_state = np.array(
        [rng.uniform(1.0, 20.0), rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5)]
    )
    return TrackingProblem(
        own_pos_m=own_pos,
        own_state=own_state,
        u_prev_mps2=rng.uniform(-1.0, 1.0, 3) * np.minimum(limits.a_max_mps2, 1e3),
        ref_pos_m=own_pos + rng.normal(0.0, spread, (n_refs, 3)),
        ref_state=own_state
        + rng.normal(0.0, 1.0, (n_refs, 3)) * np.array([spread, spread, 0.05 * spread]),
        ref_state_rate=rng.normal(0.0, 1.0, (n_refs, 3)) * [0.5, 0.3, 0.05],
        ref_wind_mps=rng.normal(0.0, 1.0, (n_refs, 3)),
        ref_input_mps2=rng.normal(0.0, 1.0, (n_refs, 3)),
        own_wind_mps=rng.normal(0.0, 1.0, 3),
        wind_difference_rate_mps2=rng.normal(0.0, 0.3, 3),
        ts_s=TS,
        limits=limits,
    )


def _direct_cost(problem: TrackingProblem, weights: CostWeights, U: np.ndarray) -> float:
    """Eq. 12 by simulating e(l+1) = Ad e + Bd u + Hd dw + Ed s_ref_dot per reference."""
    s = problem.own_state.copy()
    s[0] = max(s[0], problem.limits.v_min_mps)
    v, chi, gamma = s
    cc, sc, cg, sg = math.cos(chi), math.sin(chi), math.cos(gamma), math.sin(gamma)
    J = np.array(
        [
            [cg * cc, -v * cg * sc, -v * sg * cc],
            [cg * sc, v * cg * cc, -v * sg * sc],
            [sg, 0.0, v * cg],
        ]
    )
    M = np.zeros((15, 15))
    M[:3, 3:6] = J
    M[3:6, 6:9] = -np.diag([1.0, 1.0 / (v * cg), 1.0 / v])
    M[:3, 9:12] = np.eye(3)
    M[3:6, 12:15] = np.eye(3)
    Phi = scipy.linalg.expm(M * problem.ts_s)
    Ad, Bd, Hd, Ed = Phi[:6, :6], Phi[:6, 6:9], Phi[:6, 9:12], Phi[:6, 12:15]
    u = U.reshape(-1, 3)
    horizon = u.shape[0]
    P, G = np.diag(weights.p_diag), np.diag(weights.g_diag)
    Q, R = np.diag(weights.q_diag), np.diag(weights.r_diag)
    cost = 0.0
    for j in range(problem.ref_pos_m.shape[0]):
        e = np.concatenate(
            [problem.ref_pos_m[j] - problem.own_pos_m, problem.ref_state[j] - problem.own_state]
        )
        e[4] = float(wrap_angle(e[4]))
        forcing = (
            Hd @ (problem.ref_wind_mps[j] - problem.own_wind_mps) + Ed @ problem.ref_state_rate[j]
        )
        for step in range(horizon):
            du = u[step] - problem.ref_input_mps2[j]
            cost += float(e @ P @ e + du @ R @ du)
            e = Ad @ e + Bd @ u[step] + forcing
        cost += float(e @ G @ e)
    for step in range(1, horizon):
        d = u[step] - u[step - 1]
        cost += float(d @ Q @ d)
    return cost


def _random_feasible(rng: np.random.Generator, problem: TrackingProblem, count: int) -> np.ndarray:
    """Input sequences inside the amplitude box and the rate windows (hard rows of the QP)."""
    lim = problem.limits
    out = np.empty((count, N, 3))
    prev = np.broadcast_to(problem.u_prev_mps2, (count, 3)).copy()
    for step in range(N):
        lo = np.maximum(prev - lim.da_max_mps2, -lim.a_max_mps2)
        hi = np.minimum(prev + lim.da_max_mps2, lim.a_max_mps2)
        out[:, step] = rng.uniform(lo, hi)
        prev = out[:, step]
    return out.reshape(count, 3 * N)


def _satisfies_rows(qp: CondensedQp, U: np.ndarray, tol: float) -> bool:
    n_u = U.shape[0]
    z = np.concatenate([U, qp.A @ U])
    lower = qp.lower[: n_u + qp.A.shape[0]]
    upper = qp.upper[: n_u + qp.A.shape[0]]
    return bool(np.all(z >= lower - tol) and np.all(z <= upper + tol))


def _assert_input_constraints(problem: TrackingProblem, U: np.ndarray, tol: float = 1e-8) -> None:
    lim = problem.limits
    u = U.reshape(N, 3)
    assert np.all(np.abs(u) <= lim.a_max_mps2 + tol)
    previous = np.vstack([problem.u_prev_mps2, u[:-1]])
    assert np.all(np.abs(u - previous) <= lim.da_max_mps2 + tol)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> list[TrackingProblem]:
    """Problems seen by the DMPC agents in a 20-step paper-straight run."""
    scenario = load_scenario("paper-straight")
    scenario = msgspec.structs.replace(
        scenario, time=msgspec.structs.replace(scenario.time, steps=20)
    )
    problems: list[TrackingProblem] = []
    original = DmpcController.solve

    def spy(self: DmpcController, problem: TrackingProblem) -> ControlResult:
        problems.append(problem)
        return original(self, problem)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(DmpcController, "solve", spy)
        run_sim(scenario, out=tmp_path_factory.mktemp("qp") / "run.mcap")
    assert len(problems) == 80
    return problems


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_condensed_cost_equals_direct_simulation(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    qp = condense(problem, WEIGHTS, N)
    np.testing.assert_allclose(qp.H, qp.H.T)
    for U in rng.normal(0.0, 3.0, (3, 3 * N)):
        direct = _direct_cost(problem, WEIGHTS, U)
        assert qp.cost(U) == pytest.approx(direct, rel=1e-9, abs=1e-9)


def test_condensed_cost_on_recorded_problems(recorded: list[TrackingProblem]) -> None:
    rng = np.random.default_rng(0)
    for problem in recorded[::5]:
        qp = condense(problem, WEIGHTS, N)
        U = rng.uniform(-5.0, 5.0, 3 * N)
        assert qp.cost(U) == pytest.approx(_direct_cost(problem, WEIGHTS, U), rel=1e-9)


def test_solution_satisfies_bounds_on_recorded_problems(recorded: list[TrackingProblem]) -> None:
    for problem in recorded:
        U = solve_condensed(condense(problem, WEIGHTS, N))
        _assert_input_constraints(problem, U)


@settings(max_examples=100, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_solution_feasible_and_no_worse_than_random_feasible(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    qp = condense(problem, WEIGHTS, N)
    U = solve_condensed(qp)
    _assert_input_constraints(problem, U)
    best = qp.cost(U)
    fully_feasible = _satisfies_rows(qp, U, 1e-7)
    for candidate in _random_feasible(rng, problem, 64):
        # Compare only against candidates that also meet the soft speed and pitch rows
        # (the QP may relax those when they cannot be met).
        if fully_feasible and _satisfies_rows(qp, candidate, 0.0):
            assert best <= qp.cost(candidate) + 1e-9 * (1.0 + abs(best))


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
        problem = _random_problem(rng, n_refs, limits=wide, spread=0.3)
        qp = condense(problem, WEIGHTS, N)
        U = solve_condensed(qp)
        stationary = -np.linalg.solve(qp.H, qp.f)
        z = np.concatenate([stationary, qp.A @ stationary])
        assert np.all(z > qp.lower + 1e-3) and np.all(z < qp.upper - 1e-3)  # really inactive
        np.testing.assert_allclose(U, stationary, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(qp.H @ U + qp.f, 0.0, atol=1e-7 * (1 + np.abs(qp.f).max()))
        # The constant term makes the minimum the cost, which is >= 0 as a sum of squares.
        assert qp.cost(U) >= -1e-9
        assert qp.cost(U) == pytest.approx(_direct_cost(problem, WEIGHTS, U), rel=1e-9, abs=1e-9)


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_speed_and_pitch_rows_predict_the_linearised_state(seed: int) -> None:
    """A rows after the rate rows: v(l+1) - v0 = Ts sum a_x, gamma(l+1) - g0 = Ts/v sum a_z."""
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, 1)
    qp = condense(problem, WEIGHTS, N)
    U = rng.normal(0.0, 3.0, 3 * N)
    u = U.reshape(N, 3)
    rows = qp.A[3 * N :] @ U
    v = max(problem.own_state[0], problem.limits.v_min_mps)
    np.testing.assert_allclose(rows[:N], TS * np.cumsum(u[:, 0]), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rows[N:], TS / v * np.cumsum(u[:, 2]), rtol=1e-12, atol=1e-12)
    # The same increments as the linear error model: e2 changes by -Ts B21 u per step.
    lim = problem.limits
    v0, g0 = problem.own_state[0], problem.own_state[2]
    np.testing.assert_allclose(
        qp.upper[6 * N :], [lim.v_max_mps - v0] * N + [lim.gamma_max_rad - g0] * N
    )
    np.testing.assert_allclose(
        qp.lower[6 * N :], [lim.v_min_mps - v0] * N + [-lim.gamma_max_rad - g0] * N
    )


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
    if not _satisfies_rows(qp, U, 1e-7):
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
