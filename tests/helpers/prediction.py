"""Horizon, sample time, weights, limits and tracking problems (fixed and random) shared by
the unit and property tests of the prediction and the QP (docs/model.md sections 7-8)."""

from __future__ import annotations

import math

import numpy as np

from agents.prediction import (
    CostWeights,
    InputLimits,
    TrackingProblem,
)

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


def tracking_problem(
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


def random_limits(rng: np.random.Generator) -> InputLimits:
    return InputLimits(
        a_max_mps2=rng.uniform(0.5, 6.0, 3),
        da_max_mps2=rng.uniform(0.2, 6.0, 3),
        v_min_mps=1.0,
        v_max_mps=20.0,
        gamma_max_rad=0.6,
    )


def random_problem(rng: np.random.Generator, n_refs: int) -> TrackingProblem:
    limits = random_limits(rng)
    own_pos = rng.normal(0.0, 5.0, 3)
    return tracking_problem(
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


def random_gains(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    return rng.uniform(0.01, 20.0, (m, N)), rng.uniform(0.01, 20.0, (m, N))
