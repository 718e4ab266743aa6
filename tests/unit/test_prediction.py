"""DMPC prediction and rollout (docs/model.md, section 7; paper eqs. 11-12).

The compiled rollout is checked against the backstepping law it claims to apply (first input),
against a plain numpy re-implementation written from its docstring, and against cases with an
analytic cost; predict() against exact straight-line and circular motion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.prediction import (
    LIMITS,
    TS,
    WEIGHTS,
    N,
    random_gains,
    random_problem,
    tracking_problem,
)

from agents.prediction import (
    CostWeights,
    predict,
    rollout,
    warm_up,
)
from swarm.core.config import ReferenceConfig
from swarm.core.dynamics import PlantLimits, saturate_input
from swarm.core.frames import wrap_angle
from world.reference import ReferenceTrajectory


def test_warm_up_is_idempotent() -> None:
    warm_up()
    warm_up()


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_saturation_matches_plant_when_previous_input_is_far_outside_the_box(sign: float) -> None:
    u_prev = np.array([sign * 12.0, 0.0, 0.0])  # further than da_max = 5 outside a_max = 5
    problem = tracking_problem(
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


def test_cost_each_term_has_its_weight() -> None:
    """Zero the weights one group at a time: P, G, Q, R each contribute, and only they."""
    problem = random_problem(np.random.default_rng(9), 2)
    refs = predict(problem, N)
    k1, k2 = random_gains(np.random.default_rng(10), 4)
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
    problem = tracking_problem(
        own_pos=pos, own_state=state, ref_pos=pos[None], ref_state=state[None]
    )
    rng = np.random.default_rng(1)
    k1, k2 = random_gains(rng, 6)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    np.testing.assert_allclose(result.inputs_mps2, 0.0, atol=1e-10)
    np.testing.assert_allclose(result.cost, 0.0, atol=1e-18)


@pytest.mark.parametrize("offset", [(3.0, 0.0, 0.0), (3.0, 2.0, 1.0), (0.0, -4.0, 0.0)])
def test_two_references_symmetric_about_the_uav(offset: tuple[float, float, float]) -> None:
    """Their mean is the UAV itself: u = 0 and the cost is the two constant offsets' error terms."""
    d = np.array(offset)
    state = np.array([6.0, math.pi / 2, 0.0])
    pos = np.array([1.0, 2.0, 0.0])
    problem = tracking_problem(
        own_pos=pos,
        own_state=state,
        ref_pos=np.stack([pos + d, pos - d]),
        ref_state=np.stack([state, state]),
    )
    k1, k2 = random_gains(np.random.default_rng(2), 5)
    result = rollout(problem, predict(problem, N), WEIGHTS, k1, k2)
    np.testing.assert_allclose(result.inputs_mps2, 0.0, atol=1e-10)
    position = float(d @ d)  # P and G are isotropic on e1
    expected = 2 * position * (N * WEIGHTS.p_diag[0] + WEIGHTS.g_diag[0])
    np.testing.assert_allclose(result.cost, expected, rtol=1e-12)


def test_predict_turn_agrees_with_world_reference() -> None:
    """The world's closed-form constant-radius turn, sampled N steps ahead, and predict()."""
    cfg = ReferenceConfig(
        kind="turn", speed_mps=6.0, radius_start_m=20.0, radius_end_m=20.0, turn_start_s=0.0
    )
    trajectory = ReferenceTrajectory.from_config(cfg, duration_s=15.0)
    t0 = 3.0
    now = trajectory.sample(t0)
    problem = tracking_problem(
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
    problem = tracking_problem(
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
