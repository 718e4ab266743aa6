"""Plans as a record: a late neighbour predicted to the present through the inputs it applied.

Beyond the paper (``controller.plan_use = "record"``, communication mode). Vision tells where
neighbour j was when the measurement was taken, at t_m; under link latency and loss that is
0.2-0.5 s ago. Its plans tell what it did since: the first input of the plan j made at step q is
the input it applied over [t_q, t_q + Ts] (the world holds a command over one period, MODEL.md
section 2). Integrating j's point-mass model (MODEL.md section 2, the z-up form of the paper's
eq. 3, as world/dynamics.state_derivative) from its estimated state at t_m through those inputs,
in the wind the agent measures on itself (uniform: j flies in the same wind at the same time),
replaces the estimator's extrapolation with j's own record, and the last input j applied is the
estimate of its input u_j (docs/faults.md, "Plans as a record").

The rest of a plan - j's prediction of its inputs to come - is not used here: with the paper's
gain-sequence DMPC it differs from what j then applies by 0.2 m/s^2 one step ahead (10 times
the change of the applied input per step; docs/faults.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm.frames import FloatArray, wrap_angle

RECORD_STEPS = 100
"""Applied inputs kept per neighbour: 10 s at Ts = 0.1 s, as the agent's own pose history."""


@dataclass
class InputRecord:
    """The input one neighbour applied at each step q: the first input of its plan of step q."""

    applied: dict[int, FloatArray] = field(default_factory=dict)

    def add(self, plan_step: int, inputs_mps2: FloatArray | Sequence[Sequence[float]]) -> None:
        """Fold in the plan made at ``plan_step`` (a repeat or an empty plan adds nothing)."""
        if plan_step in self.applied or len(inputs_mps2) == 0:
            return
        self.applied[plan_step] = np.array(inputs_mps2[0], dtype=np.float64)
        while len(self.applied) > RECORD_STEPS:
            del self.applied[min(self.applied)]

    def over(self, first_step: int, end_step: int) -> FloatArray | None:
        """The applied inputs of steps first_step .. end_step - 1, (K, 3); None unless every
        one is known. A plan lost or still on its way leaves a gap, and no hold fills it as well
        as the estimator's own extrapolation does (docs/faults.md)."""
        steps = range(first_step, end_step)
        if any(q not in self.applied for q in steps):
            return None
        return np.array([self.applied[q] for q in steps], dtype=np.float64).reshape(-1, 3)


def state_derivative(x: FloatArray, u_mps2: FloatArray, wind_mps: FloatArray) -> FloatArray:
    """d/dt [p (3), v, chi, gamma] of one point mass (world/dynamics.state_derivative, one row)."""
    v, chi, gamma = x[3], x[4], x[5]
    vcg = v * np.cos(gamma)
    return np.array(
        [
            vcg * np.cos(chi) + wind_mps[0],
            vcg * np.sin(chi) + wind_mps[1],
            v * np.sin(gamma) + wind_mps[2],
            u_mps2[0],
            u_mps2[1] / vcg,
            u_mps2[2] / v,
        ]
    )


def propagate(
    pos_m: FloatArray,
    air_state: FloatArray,
    inputs_mps2: FloatArray,
    wind_at: Callable[[float], FloatArray],
    ts_s: float,
    *,
    substeps: int = 1,
    state_bounds: tuple[float, float, float] | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Position (3,) and air state [v, chi, gamma] after len(inputs_mps2) periods of ``ts_s``.

    From ``pos_m``, ``air_state`` at time 0; row k of ``inputs_mps2`` (K, 3) is held over
    [k Ts, (k + 1) Ts]; ``wind_at(t)`` is the wind at t s after the start. Classical RK4 with
    ``substeps`` steps per period and, with ``state_bounds`` = (v_min, v_max, gamma_max), the
    plant's clamps after each: the world's integrator (world/dynamics.step_rk4).
    """
    x = np.concatenate([np.asarray(pos_m, dtype=np.float64), np.asarray(air_state, dtype=float)])
    h = ts_s / substeps
    for k, u in enumerate(np.asarray(inputs_mps2, dtype=np.float64)):
        for j in range(substeps):
            t = k * ts_s + j * h
            w0, w_mid, w1 = wind_at(t), wind_at(t + h / 2), wind_at(t + h)
            k1 = state_derivative(x, u, w0)
            k2 = state_derivative(x + h / 2 * k1, u, w_mid)
            k3 = state_derivative(x + h / 2 * k2, u, w_mid)
            k4 = state_derivative(x + h * k3, u, w1)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if state_bounds is not None:
                v_min, v_max, gamma_max = state_bounds
                x[3] = min(max(x[3], v_min), v_max)
                x[5] = min(max(x[5], -gamma_max), gamma_max)
            x[4] = float(wrap_angle(x[4]))
    return x[:3], x[3:]
