"""Plans as a record: a late neighbour predicted to the present through the inputs it applied.

Beyond the paper (``controller.plan_use = "record"``, communication mode). Vision tells where
neighbour j was when the measurement was taken, at t_m; under link latency and loss that is
0.2-0.5 s ago. Its plans tell what it did since: the first input of the plan j made at step q is
the input it applied over [t_q, t_q + Ts] (the world holds a command over one period, docs/model.md,
section 2). Integrating j's point-mass model (docs/model.md, section 2, the z-up form of the paper's
eq. 3, as world/dynamics.state_derivative) from its estimated state at t_m through those inputs,
in the wind the agent measures on itself (uniform: j flies in the same wind at the same time),
replaces the estimator's extrapolation with j's own record, and the last input j applied is the
estimate of its input u_j (docs/faults.md, "Plans as a record").

The rest of a plan - j's prediction of its inputs to come - is not used here: with the paper's
gain-sequence DMPC the leader's plan misses the input it applies one step later by 0.10-0.29
m/s^2 per axis, more than that input changes per step (0.07-0.12; bench_faults, part 3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from swarm.core.dynamics import PlantLimits, step_rk4_numpy
from swarm.core.frames import FloatArray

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


@dataclass(frozen=True)
class _SampledWind:
    """A uniform wind known as a function of time (a WindField for the world's integrator)."""

    wind_at: Callable[[float], FloatArray]

    def velocity(self, t_s: float, positions_m: FloatArray) -> FloatArray:
        return np.broadcast_to(self.wind_at(t_s), (positions_m.shape[0], 3))


def propagate(
    pos_m: FloatArray,
    air_state: FloatArray,
    inputs_mps2: FloatArray,
    wind_at: Callable[[float], FloatArray],
    ts_s: float,
    *,
    limits: PlantLimits,
    substeps: int = 1,
) -> tuple[FloatArray, FloatArray]:
    """Position (3,) and air state [v, chi, gamma] after len(inputs_mps2) periods of ``ts_s``.

    From ``pos_m``, ``air_state`` at time 0; row k of ``inputs_mps2`` (K, 3) is held over
    [k Ts, (k + 1) Ts]; ``wind_at(t)`` is the wind at t s after the start. The world's own
    integrator (world/dynamics.step_rk4_numpy: RK4, ``substeps`` per period, the clamps of
    ``limits``), one UAV.
    """
    x = np.concatenate([np.asarray(pos_m, dtype=np.float64), np.asarray(air_state, dtype=float)])
    x = x[None, :]
    wind = _SampledWind(wind_at)
    for k, u in enumerate(np.asarray(inputs_mps2, dtype=np.float64)):
        x = step_rk4_numpy(
            x, u[None, :], t_s=k * ts_s, dt_s=ts_s, substeps=substeps, wind=wind, limits=limits
        )
    return x[0, :3].copy(), x[0, 3:].copy()
