"""DMPC prediction and rollout (docs/model.md, section 7; paper eqs. 11-12).

The compiled rollout is checked against the backstepping law it claims to apply (first input),
against a plain numpy re-implementation written from its docstring, and against cases with an
analytic cost; predict() against exact straight-line and circular motion.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.backstepping import backstepping_input
from agents.prediction import (
    CostWeights,
    InputLimits,
    TrackingProblem,
    predict,
    rollout,
    warm_up,
)
from swarm.core.config import ReferenceConfig
from swarm.core.dynamics import PlantLimits, saturate_input
from swarm.core.frames import direction, wrap_angle
from world.reference import ReferenceTrajectory

N = 5
TS = 0.1
WEIGHTS = CostWeights(
    p_diag=np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1]),
    g_diag=np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0]),
    q_diag=np.full(3, 0.1),
    r_diag=np.full(3, 0.1),
)
LIMITS = InputLimits(
    a_max_mps2=np.full(3, 5.0),
    da_max_mps2=np.full(3, 5.0),
    v_min_mps=1.0,
    v_max_mps=20.0,
    gamma_max_rad=0.6,
)
seeds = st.integers(0, 2**32 - 1)


def _problem(
    *,
    own_pos: np.ndarray,
    own_state: np.ndarray,
    ref_pos: np.ndarray,
    ref_state: np.ndarray,
    u_prev: np.ndarray | None = None,
    ref_rate: np.ndarray | None = None,
    ref_wind: np.ndarray | None = None,
    ref_input: np.ndarray | None = None,
    own_wind: np.ndarray | None = None,
    wind_rate: np.ndarray | None = None,
    limits: InputLimits = LIMITS,
) -> TrackingProblem:
    n = ref_pos.shape[0]
    return TrackingProblem(
        own_pos_m=np.asarray(own_pos, dtype=np.float64),
        own_state=np.asarray(own_state, dtype=np.float64),
        u_prev_mps2=np.zeros(3) if u_prev is None else u_prev,
        ref_pos_m=np.asarray(ref_pos, dtype=np.float64),
        ref_state=np.asarray(ref_state, dtype=np.float64),
        ref_state_rate=np.zeros((n, 3)) if ref_rate is None else ref_rate,
        ref_wind_mps=np.zeros((n, 3)) if ref_wind is None else ref_wind,
        ref_input_mps2=np.zeros((n, 3)) if ref_input is None else ref_input,
        own_wind_mps=np.zeros(3) if own_wind is None else own_wind,
        wind_difference_rate_mps2=np.zeros(3) if wind_rate is None else wind_rate,
        ts_s=TS,
        limits=limits,
    )


def _random_limits(rng: np.random.Generator) -> InputLimits:
    return InputLimits(
        a_max_mps2=rng.uniform(0.5, 6.0, 3),
        da_max_mps2=rng.uniform(0.2, 6.0, 3),
        v_min_mps=1.0,
        v_max_mps=20.0,
        gamma_max_rad=0.6,
    )


def _random_problem(rng: np.random.Generator, n_refs: int) -> TrackingProblem:
    limits = _random_limits(rng)
    own_pos = rng.normal(0.0, 5.0, 3)
    return _problem(
        own_pos=own_pos,
        own_state=np.array(
            [rng.uniform(1.0, 20.0), rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5)]
        ),
        u_prev=rng.uniform(-limits.a_max_mps2, limits.a_max_mps2),
        ref_pos=own_pos + rng.normal(0.0, 5.0, (n_refs, 3)),
        ref_state=np.column_stack(
            [
                rng.uniform(1.0, 15.0, n_refs),
                rng.uniform(-math.pi, math.pi, n_refs),
                rng.uniform(-0.4, 0.4, n_refs),
            ]
        ),
        ref_rate=rng.normal(0.0, 1.0, (n_refs, 3)) * [0.5, 0.3, 0.05],
        ref_wind=rng.normal(0.0, 1.0, (n_refs, 3)),
        ref_input=rng.normal(0.0, 1.0, (n_refs, 3)),
        own_wind=rng.normal(0.0, 1.0, 3),
        wind_rate=rng.normal(0.0, 0.3, 3),
        limits=limits,
    )


def _random_gains(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(0.01, 20.0, (m, N)), rng.uniform(0.01, 20.0, (m, N))


def _reference_rollout(
    problem: TrackingProblem, weights: CostWeights, k1: np.ndarray, k2: np.ndarray
) -> tuple[float, np.ndarray]:
    """One gain sequence, in plain numpy, from the rollout's documented scheme.

    The law is agents.backstepping.backstepping_input against the mean reference, clipped to
    the intersection of the amplitude box and the rate window about the previous input; own
    motion is Euler in [v, chi, gamma] with the plant's clamps and trapezoidal in position.
    """
    lim = problem.limits
    refs = predict(problem, N)
    x = np.concatenate([problem.own_pos_m, problem.own_state])
    x[3] = min(max(x[3], lim.v_min_mps), lim.v_max_mps)
    up = problem.u_prev_mps2.copy()
    dw = problem.ref_wind_mps.mean(axis=0) - problem.own_wind_mps
    cost = 0.0
    inputs = np.empty((N, 3))
    for step in range(N + 1):
        w = weights.p_diag if step < N else weights.g_diag
        for j in range(problem.ref_pos_m.shape[0]):
            d = refs.ref_each[step, j] - x
            d[4] = wrap_angle(d[4])
            cost += float(np.sum(w * d * d))
        if step == N:
            break
        e = refs.ref_mean[step] - x
        e[4] = wrap_angle(e[4])
        u = backstepping_input(
            e,
            x[3:],
            k1=k1[step],
            k2=k2[step],
            ref_state_rate=problem.ref_state_rate.mean(axis=0),
            wind_difference_mps=dw,
            wind_difference_rate_mps2=problem.wind_difference_rate_mps2,
            v_min_mps=lim.v_min_mps,
        )
        lo = np.maximum(up - lim.da_max_mps2, -lim.a_max_mps2)
        hi = np.minimum(up + lim.da_max_mps2, lim.a_max_mps2)
        u = np.minimum(np.maximum(u, lo), hi)
        inputs[step] = u
        cost += float(np.sum(weights.r_diag * (u - problem.ref_input_mps2) ** 2))
        if step > 0:
            cost += float(np.sum(weights.q_diag * (u - up) ** 2))
        up = u
        v, chi, gamma = x[3:]
        v2 = min(max(v + TS * u[0], lim.v_min_mps), lim.v_max_mps)
        chi2 = chi + TS * u[1] / (v * math.cos(gamma))
        gamma2 = min(max(gamma + TS * u[2] / v, -lim.gamma_max_rad), lim.gamma_max_rad)
        air0 = v * direction(chi, gamma)
        air1 = v2 * direction(chi2, gamma2)
        x[:3] += TS * (0.5 * (air0 + air1) + problem.own_wind_mps)
        x[3:] = [v2, chi2, gamma2]
    return cost, inputs


def test_warm_up_is_idempotent() -> None:
    warm_up()
    warm_up()


@settings(max_examples=150, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_rollout_matches_numpy_reimplementation(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    k1, k2 = _random_gains(rng, 3)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    for i in range(3):
        cost, inputs = _reference_rollout(problem, WEIGHTS, k1[i], k2[i])
        np.testing.assert_allclose(result.inputs_mps2[i], inputs, rtol=1e-9, atol=1e-9)
        assert result.cost[i] == pytest.approx(cost, rel=1e-9, abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(seed=seeds)
def test_first_input_is_clipped_backstepping_law(seed: int) -> None:
    """Single reference, v >= v_min: u(0) = clip(eq. 31 at the current state, U_i about u_prev)."""
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, 1)
    k1, k2 = _random_gains(rng, 4)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    e = np.concatenate(
        [problem.ref_pos_m[0] - problem.own_pos_m, problem.ref_state[0] - problem.own_state]
    )
    e[4] = wrap_angle(e[4])
    lim = problem.limits
    for i in range(4):
        u = backstepping_input(
            e,
            problem.own_state,
            k1=k1[i, 0],
            k2=k2[i, 0],
            ref_state_rate=problem.ref_state_rate[0],
            wind_difference_mps=problem.ref_wind_mps[0] - problem.own_wind_mps,
            wind_difference_rate_mps2=problem.wind_difference_rate_mps2,
            v_min_mps=lim.v_min_mps,
        )
        u = np.clip(u, problem.u_prev_mps2 - lim.da_max_mps2, problem.u_prev_mps2 + lim.da_max_mps2)
        u = np.clip(u, -lim.a_max_mps2, lim.a_max_mps2)
        np.testing.assert_allclose(result.inputs_mps2[i, 0], u, rtol=1e-9, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_inputs_respect_amplitude_and_rate_bounds(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    k1, k2 = _random_gains(rng, 16)
    U = rollout(problem, predict(problem, N), WEIGHTS, k1, k2).inputs_mps2
    lim = problem.limits
    tol = 1e-12
    assert np.all(np.abs(U) <= lim.a_max_mps2 + tol)
    previous = np.concatenate([np.broadcast_to(problem.u_prev_mps2, (16, 1, 3)), U[:, :-1]], axis=1)
    assert np.all(np.abs(U - previous) <= lim.da_max_mps2 + tol)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturation_matches_plant_when_previous_input_is_far_outside_the_box(sign: float) -> None:
    u_prev = np.array([sign * 12.0, 0.0, 0.0])  # further than da_max = 5 outside a_max = 5
    problem = _problem(
        own_pos=np.zeros(3),
        own_state=np.array([6.0, 0.0, 0.0]),
        ref_pos=np.zeros((1, 3)),
        ref_state=np.array([[6.0, 0.0, 0.0]]),
        u_prev=u_prev,
    )
    ones = np.ones((1, N))
    u0 = rollout(problem, predict(problem, N), WEIGHTS, ones, ones).inputs_mps2[0, 0]
    plant = PlantLimits(
        v_min_mps=1.0,
        v_max_mps=20.0,
        gamma_max_rad=0.6,
        a_max_mps2=LIMITS.a_max_mps2,
        da_max_mps2=LIMITS.da_max_mps2,
    )
    # The law's unsaturated u is 0 here (on the reference); the plant would apply:
    expected = saturate_input(np.zeros((1, 3)), u_prev[None, :], plant)[0]
    np.testing.assert_allclose(u0, expected)


@settings(max_examples=100, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_cost_nonnegative_and_monotone_in_weights(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    refs = predict(problem, N)
    k1, k2 = _random_gains(rng, 8)
    base = rollout(problem, refs, WEIGHTS, k1, k2).cost
    assert np.all(base >= 0.0)
    heavier = CostWeights(
        p_diag=WEIGHTS.p_diag + rng.uniform(0, 2, 6),
        g_diag=WEIGHTS.g_diag + rng.uniform(0, 2, 6),
        q_diag=WEIGHTS.q_diag + rng.uniform(0, 2, 3),
        r_diag=WEIGHTS.r_diag + rng.uniform(0, 2, 3),
    )
    assert np.all(rollout(problem, refs, heavier, k1, k2).cost >= base)
    double = CostWeights(
        p_diag=2 * WEIGHTS.p_diag,
        g_diag=2 * WEIGHTS.g_diag,
        q_diag=2 * WEIGHTS.q_diag,
        r_diag=2 * WEIGHTS.r_diag,
    )
    np.testing.assert_allclose(rollout(problem, refs, double, k1, k2).cost, 2 * base, rtol=1e-12)


def test_cost_each_term_has_its_weight() -> None:
    """Zero the weights one group at a time: P, G, Q, R each contribute, and only they."""
    problem = _random_problem(np.random.default_rng(9), 2)
    refs = predict(problem, N)
    k1, k2 = _random_gains(np.random.default_rng(10), 4)
    zero6, zero3 = np.zeros(6), np.zeros(3)
    none = CostWeights(zero6, zero6, zero3, zero3)
    np.testing.assert_array_equal(rollout(problem, refs, none, k1, k2).cost, 0.0)
    total = rollout(problem, refs, WEIGHTS, k1, k2).cost
    parts = [
        CostWeights(WEIGHTS.p_diag, zero6, zero3, zero3),
        CostWeights(zero6, WEIGHTS.g_diag, zero3, zero3),
        CostWeights(zero6, zero6, WEIGHTS.q_diag, zero3),
        CostWeights(zero6, zero6, zero3, WEIGHTS.r_diag),
    ]
    each = [rollout(problem, refs, w, k1, k2).cost for w in parts]
    assert all(np.all(c >= 0.0) and np.any(c > 0.0) for c in each)
    np.testing.assert_allclose(sum(each), total, rtol=1e-12)


@pytest.mark.parametrize("chi", [0.0, math.pi / 2, -2.5, math.pi])
@pytest.mark.parametrize("v", [1.0, 6.0, 19.0])
def test_on_reference_cost_and_inputs_are_zero(chi: float, v: float) -> None:
    state = np.array([v, chi, 0.0])
    pos = np.array([3.0, -4.0, 10.0])
    problem = _problem(own_pos=pos, own_state=state, ref_pos=pos[None], ref_state=state[None])
    rng = np.random.default_rng(1)
    k1, k2 = _random_gains(rng, 6)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    np.testing.assert_allclose(result.inputs_mps2, 0.0, atol=1e-10)
    np.testing.assert_allclose(result.cost, 0.0, atol=1e-18)


@pytest.mark.parametrize("offset", [(3.0, 0.0, 0.0), (3.0, 2.0, 1.0), (0.0, -4.0, 0.0)])
def test_two_references_symmetric_about_the_uav(offset: tuple[float, float, float]) -> None:
    """Their mean is the UAV itself: u = 0 and the cost is the two constant offsets' error terms."""
    d = np.array(offset)
    state = np.array([6.0, math.pi / 2, 0.0])
    pos = np.array([1.0, 2.0, 0.0])
    problem = _problem(
        own_pos=pos,
        own_state=state,
        ref_pos=np.stack([pos + d, pos - d]),
        ref_state=np.stack([state, state]),
    )
    k1, k2 = _random_gains(np.random.default_rng(2), 5)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    np.testing.assert_allclose(result.inputs_mps2, 0.0, atol=1e-10)
    position = float(d @ d)  # P and G are isotropic on e1
    expected = 2 * position * (N * WEIGHTS.p_diag[0] + WEIGHTS.g_diag[0])
    np.testing.assert_allclose(result.cost, expected, rtol=1e-12)


@settings(max_examples=100, deadline=None)
@given(seed=seeds, n_refs=st.integers(2, 4))
def test_multi_reference_cost_is_sum_of_single_costs_without_control(
    seed: int, n_refs: int
) -> None:
    """With a_max = 0 the own path ignores the references, so eq. 12 splits per neighbour."""
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    problem = replace(
        problem,
        u_prev_mps2=np.zeros(3),
        limits=replace(problem.limits, a_max_mps2=np.zeros(3)),
    )
    k1, k2 = _random_gains(rng, 3)
    joint = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    np.testing.assert_array_equal(joint.inputs_mps2, 0.0)
    singles = np.zeros(3)
    for j in range(n_refs):
        one = replace(
            problem,
            ref_pos_m=problem.ref_pos_m[j : j + 1],
            ref_state=problem.ref_state[j : j + 1],
            ref_state_rate=problem.ref_state_rate[j : j + 1],
            ref_wind_mps=problem.ref_wind_mps[j : j + 1],
            ref_input_mps2=problem.ref_input_mps2[j : j + 1],
        )
        singles += rollout(one, predict(one, N), WEIGHTS, k1, k2).cost
    np.testing.assert_allclose(joint.cost, singles, rtol=1e-12)


@settings(max_examples=150, deadline=None)
@given(
    v=st.floats(0.5, 30.0),
    chi=st.floats(-math.pi, math.pi),
    gamma=st.floats(-1.2, 1.2),
    wind=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-5, 5)),
)
def test_predict_straight_reference_exactly(
    v: float, chi: float, gamma: float, wind: tuple[float, float, float]
) -> None:
    p0 = np.array([5.0, -3.0, 2.0])
    w = np.array(wind)
    problem = _problem(
        own_pos=np.zeros(3),
        own_state=np.array([5.0, 0.0, 0.0]),
        ref_pos=p0[None],
        ref_state=np.array([[v, chi, gamma]]),
        ref_wind=w[None],
    )
    pred = predict(problem, N)
    t = TS * np.arange(N + 1)[:, None]
    expected = p0 + t * (v * direction(chi, gamma) + w)
    np.testing.assert_allclose(pred.ref_each[:, 0, :3], expected, atol=1e-12 * (1 + v))
    np.testing.assert_allclose(pred.ref_each[:, 0, 3:], np.tile([v, chi, gamma], (N + 1, 1)))
    np.testing.assert_allclose(pred.ref_mean, pred.ref_each[:, 0], atol=1e-12 * (1 + v))
    np.testing.assert_allclose(pred.wind_difference, w)


@settings(max_examples=150, deadline=None)
@given(
    v=st.floats(1.0, 20.0),
    chi=st.floats(-math.pi, math.pi),
    gamma=st.floats(-0.5, 0.5),
    omega=st.floats(-1.0, 1.0).filter(lambda x: abs(x) > 1e-3),
)
def test_predict_turning_reference_follows_its_rate(
    v: float, chi: float, gamma: float, omega: float
) -> None:
    """chi(l) = chi + omega l Ts; positions are the circle within the trapezoid rule's error."""
    p0 = np.array([1.0, 2.0, 3.0])
    problem = _problem(
        own_pos=np.zeros(3),
        own_state=np.array([5.0, 0.0, 0.0]),
        ref_pos=p0[None],
        ref_state=np.array([[v, chi, gamma]]),
        ref_rate=np.array([[0.0, omega, 0.0]]),
    )
    pred = predict(problem, N)
    t = TS * np.arange(N + 1)
    np.testing.assert_allclose(
        wrap_angle(pred.ref_each[:, 0, 4] - (chi + omega * t)), 0.0, atol=1e-12
    )
    np.testing.assert_allclose(pred.ref_each[:, 0, 3], v)
    np.testing.assert_allclose(pred.ref_each[:, 0, 5], gamma)
    vh = v * math.cos(gamma)
    heading = chi + omega * t
    exact = np.column_stack(
        [
            p0[0] + vh / omega * (np.sin(heading) - math.sin(chi)),
            p0[1] - vh / omega * (np.cos(heading) - math.cos(chi)),
            p0[2] + v * math.sin(gamma) * t,
        ]
    )
    # Trapezoid rule: |error| <= steps * Ts^3 / 12 * max |d^2/dt^2 velocity| = ... * vh omega^2.
    bound = N * TS**3 / 12.0 * vh * omega**2 * 1.01 + 1e-12
    assert np.max(np.abs(pred.ref_each[:, 0, :3] - exact)) <= bound


def test_predict_turn_agrees_with_world_reference() -> None:
    """The world's closed-form constant-radius turn, sampled N steps ahead, and predict()."""
    cfg = ReferenceConfig(
        kind="turn", speed_mps=6.0, radius_start_m=20.0, radius_end_m=20.0, turn_start_s=0.0
    )
    trajectory = ReferenceTrajectory.from_config(cfg, duration_s=15.0)
    t0 = 3.0
    now = trajectory.sample(t0)
    problem = _problem(
        own_pos=np.zeros(3),
        own_state=np.array([5.0, 0.0, 0.0]),
        ref_pos=now.pos_m[None],
        ref_state=now.state[None],
        ref_rate=now.state_rate[None],
    )
    pred = predict(problem, N)
    for step in range(N + 1):
        later = trajectory.sample(t0 + step * TS)
        np.testing.assert_allclose(pred.ref_each[step, 0, :3], later.pos_m, atol=2e-4)
        assert float(wrap_angle(pred.ref_each[step, 0, 4] - later.state[1])) == pytest.approx(
            0.0, abs=1e-12
        )


def test_predict_mean_heading_is_circular() -> None:
    state = np.array([[6.0, math.pi - 0.1, 0.0], [8.0, -math.pi + 0.1, 0.2]])
    problem = _problem(
        own_pos=np.zeros(3),
        own_state=np.array([5.0, 0.0, 0.0]),
        ref_pos=np.array([[0.0, 0.0, 0.0], [2.0, 4.0, 6.0]]),
        ref_state=state,
    )
    pred = predict(problem, 1)
    assert float(wrap_angle(pred.ref_mean[0, 4] - math.pi)) == pytest.approx(0.0, abs=1e-12)
    assert pred.ref_mean[0, 3] == pytest.approx(7.0)
    assert pred.ref_mean[0, 5] == pytest.approx(0.1)
    np.testing.assert_allclose(pred.ref_mean[0, :3], [1.0, 2.0, 3.0])


@settings(max_examples=30, deadline=None)
@given(seed=seeds, n_refs=st.integers(1, 3))
def test_rollout_is_deterministic_and_vectorised(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _random_problem(rng, n_refs)
    refs = predict(problem, N)
    k1, k2 = _random_gains(rng, 12)
    batch = rollout(problem, refs, WEIGHTS, k1, k2)
    again = rollout(problem, refs, WEIGHTS, k1, k2)
    np.testing.assert_array_equal(batch.cost, again.cost)
    np.testing.assert_array_equal(batch.inputs_mps2, again.inputs_mps2)
    assert batch.cost.shape == (12,)
    assert batch.inputs_mps2.shape == (12, N, 3)
    for i in range(12):
        one = rollout(problem, refs, WEIGHTS, k1[i : i + 1], k2[i : i + 1])
        np.testing.assert_array_equal(one.cost[0], batch.cost[i])
        np.testing.assert_array_equal(one.inputs_mps2[0], batch.inputs_mps2[i])
    # The problem's arrays are inputs only.
    np.testing.assert_array_equal(predict(problem, N).ref_each, refs.ref_each)
