"""Properties of the exact-QP baseline (docs/model.md section 8): the condensed cost equals a
direct simulation, the solution is feasible and no worse than random feasible sequences, and
the speed and pitch rows predict the linearised state.

Moved from tests/unit/test_qp.py (tests/README.md: property tests)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.prediction import TS, WEIGHTS, N
from helpers.qp import assert_input_constraints, direct_cost, random_problem, satisfies_rows
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import seeds

from agents.prediction import TrackingProblem
from agents.qp import condense, solve_condensed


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


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_condensed_cost_equals_direct_simulation(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n_refs)
    qp = condense(problem, WEIGHTS, N)
    np.testing.assert_allclose(qp.H, qp.H.T)
    for U in rng.normal(0.0, 3.0, (3, 3 * N)):
        direct = direct_cost(problem, WEIGHTS, U)
        assert qp.cost(U) == pytest.approx(direct, rel=1e-9, abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_solution_feasible_and_no_worse_than_random_feasible(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, n_refs)
    qp = condense(problem, WEIGHTS, N)
    U = solve_condensed(qp)
    assert_input_constraints(problem, U)
    best = qp.cost(U)
    fully_feasible = satisfies_rows(qp, U, 1e-7)
    for candidate in _random_feasible(rng, problem, 64):
        # Compare only against candidates that also meet the soft speed and pitch rows
        # (the QP may relax those when they cannot be met).
        if fully_feasible and satisfies_rows(qp, candidate, 0.0):
            assert best <= qp.cost(candidate) + 1e-9 * (1.0 + abs(best))


@settings(max_examples=50, deadline=None)
@given(seed=seeds)
def test_speed_and_pitch_rows_predict_the_linearised_state(seed: int) -> None:
    """A rows after the rate rows: v(l+1) - v0 = Ts sum a_x, gamma(l+1) - g0 = Ts/v sum a_z."""
    rng = np.random.default_rng(seed)
    problem = random_problem(rng, 1)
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
