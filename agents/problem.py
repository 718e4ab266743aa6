"""The tracking problem of one observation: the built-in controllers' view of the API.

An :class:`~agents.api.Observation` (docs/controllers.md) becomes the
:class:`~agents.prediction.TrackingProblem` the built-ins solve (docs/model.md sections 5-7):
one reference per followed UAV, p_ref_ij = p_j + (d_i - d_j) for a neighbour j (paper eq. 9),
or the navigator itself for the leader (Assumption 1), moved by the wind the agent estimates
(the navigator by none).
"""

from __future__ import annotations

import numpy as np

from agents.api import Observation, Setup
from agents.prediction import TrackingProblem
from swarm.core.frames import FloatArray


def reference_points(observation: Observation) -> tuple[FloatArray, FloatArray]:
    """(n, 3) reference positions p_ref and (n, 3) reference states s_ref, one per followed
    UAV (the navigator for the leader; neighbours otherwise), in neighbour order."""
    ref = observation.reference
    if ref is not None:
        return np.array([np.asarray(ref.pos_m)]), np.array([np.asarray(ref.state)])
    return (
        np.array([n.pos_m + n.offset_m for n in observation.neighbours]),
        np.array([n.state for n in observation.neighbours]),
    )


def tracking_problem(observation: Observation, setup: Setup) -> TrackingProblem:
    """The built-ins' control problem for ``observation`` (at least one reference)."""
    own = observation.own
    ref = observation.reference
    pos, state = reference_points(observation)
    plan: FloatArray | None = None
    if ref is not None:
        rate = np.array([np.asarray(ref.state_rate)])
        wind = np.zeros((1, 3))  # the virtual navigator is not moved by the wind
        inputs = np.array([np.asarray(ref.input_mps2)])
        wind_difference_rate: FloatArray = -own.wind_rate_mps2
    else:
        neighbours = observation.neighbours
        rate = np.array([n.state_rate for n in neighbours])
        wind = np.array([own.wind_mps for _ in neighbours])
        inputs = np.array([n.input_mps2 for n in neighbours])
        wind_difference_rate = np.zeros(3)  # uniform wind moves neighbour and self alike
        plans = [n.plan_mps2 for n in neighbours]
        if plans and all(p is not None for p in plans):
            plan = np.stack([p for p in plans if p is not None], axis=1)
    return TrackingProblem(
        own_pos_m=own.pos_m,
        own_state=own.state,
        u_prev_mps2=observation.u_prev_mps2.copy(),
        ref_pos_m=pos,
        ref_state=state,
        ref_state_rate=rate,
        ref_wind_mps=wind,
        ref_input_mps2=inputs,
        own_wind_mps=own.wind_mps,
        wind_difference_rate_mps2=wind_difference_rate,
        ts_s=setup.ts_s,
        limits=setup.limits,
        ref_input_plan_mps2=plan,
    )
