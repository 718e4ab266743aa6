"""The three controllers behind one small interface.

- ``backstepping``: Algorithm I, the backstepping law with fixed gains: eq. 25 (default) or the
  printed eq. 31 (``law = "eq31"``; paper section IV: "only equation (31) is used as an
  input"), docs/model.md section 6.
- ``dmpc``: Algorithm II, eq. 12 minimised by ACO_R over the backstepping gains along the horizon
  (paper section III.C: "the continuous optimization of the coefficients in the Backstepping
  Control by the MPC"); receding horizon, the first input is applied.
- ``dmpc`` with ``search = "inputs"``: eq. 12 minimised by ACO_R over the input sequence
  itself (agents/input_search.py); the first input is applied, the plan shifted is the next
  warm start.
- ``qp``: the same cost on the linearised condensed model, solved exactly (agents/qp.py).
"""

from __future__ import annotations

import numpy as np

from agents import gain_search, input_search
from agents.aco import AcoSettings, draw
from agents.backstepping import BacksteppingLaw
from agents.gain_search import search_gains
from agents.input_search import search_inputs, shifted
from agents.interface import Controller, ControlResult
from agents.prediction import (
    CostWeights,
    InputLimits,
    TrackingProblem,
    predict,
    rollout,
    warm_up,
)
from agents.qp import QpController
from swarm.core.config import ControllerConfig, DmpcConfig, VehicleConfig
from swarm.core.frames import FloatArray


def input_limits(vehicle: VehicleConfig) -> InputLimits:
    return InputLimits(
        a_max_mps2=np.asarray(vehicle.a_max_mps2, dtype=np.float64),
        da_max_mps2=np.asarray(vehicle.da_max_mps2, dtype=np.float64),
        v_min_mps=vehicle.v_min_mps,
        v_max_mps=vehicle.v_max_mps,
        gamma_max_rad=vehicle.gamma_max_rad,
    )


def cost_weights(dmpc: DmpcConfig) -> CostWeights:
    return CostWeights(
        p_diag=np.asarray(dmpc.p_diag, dtype=np.float64),
        g_diag=np.asarray(dmpc.g_diag, dtype=np.float64),
        q_diag=np.asarray(dmpc.q_diag, dtype=np.float64),
        r_diag=np.asarray(dmpc.r_diag, dtype=np.float64),
    )


class BacksteppingController:
    """Algorithm I: fixed (k1, k2); its cost is evaluated along the same prediction (reporting)."""

    name = "backstepping"

    def __init__(
        self,
        *,
        k1: float,
        k2: float,
        horizon: int,
        weights: CostWeights,
        law: BacksteppingLaw = "eq25",
    ) -> None:
        self._k = np.array([k1, k2])
        self._law = law
        self._horizon = horizon
        self._weights = weights
        warm_up()

    def solve(self, problem: TrackingProblem) -> ControlResult:
        refs = predict(problem, self._horizon)
        k1 = np.full((1, self._horizon), self._k[0])
        k2 = np.full((1, self._horizon), self._k[1])
        result = rollout(problem, refs, self._weights, k1, k2, law=self._law)
        plan = result.inputs_mps2[0]
        return ControlResult(
            u_mps2=plan[0].copy(),
            cost=float(result.cost[0]),
            gains=np.tile(self._k, (self._horizon, 1)),
            plan_mps2=plan,
        )


class DmpcController:
    """Algorithm II: ACO_R over the backstepping gains along the horizon (warm-started)."""

    name = "dmpc"

    def __init__(
        self,
        *,
        config: DmpcConfig,
        fixed_gains: tuple[float, float],
        weights: CostWeights,
        rng: np.random.Generator,
    ) -> None:
        self._config = config
        self._weights = weights
        self._rng = rng
        gain_search.warm_up()
        self._pairs = config.horizon if config.gains_per_step else 1
        self._fixed = np.tile(np.asarray(fixed_gains, dtype=np.float64), self._pairs)
        self._previous = self._fixed.copy()
        """The gains chosen at the last step (the search's warm start and move suppression)."""
        self._lower = np.full(2 * self._pairs, config.gain_min)
        self._upper = np.full(2 * self._pairs, config.gain_max)
        self._settings = AcoSettings(
            ants=config.ants,
            archive=config.archive,
            iterations=config.iterations,
            q=config.q,
            xi=config.xi,
            initial=config.initial,
        )

    def reset(self) -> None:
        """Forget the gains of earlier steps: the warm start is the fixed pair again."""
        self._previous = self._fixed.copy()

    def solve(self, problem: TrackingProblem) -> ControlResult:
        seeds = (
            self._fixed[None, :]
            if np.array_equal(self._previous, self._fixed)
            else np.stack([self._previous, self._fixed])
        )
        found = search_gains(
            problem,
            predict(problem, self._config.horizon),
            self._weights,
            horizon=self._config.horizon,
            seeds=seeds,
            lower=self._lower,
            upper=self._upper,
            settings=self._settings,
            draws=draw(
                self._settings,
                lower=self._lower,
                upper=self._upper,
                seeds=seeds.shape[0],
                rng=self._rng,
            ),
            previous=self._previous,
            change_weight=self._config.gain_change_weight,
        )
        self._previous = found.best
        pairs = found.best.reshape(-1, 2)  # one (k1, k2) pair, or one per prediction step
        if pairs.shape[0] == 1:  # gain_sequences' rows: the pair held over the horizon
            gains = np.repeat(pairs, self._config.horizon, axis=0)
        else:
            gains = pairs.copy()
        return ControlResult(
            u_mps2=found.plan_mps2[0].copy(),
            cost=found.best_cost,
            gains=gains,
            plan_mps2=found.plan_mps2,
        )


class InputDmpcController:
    """Algorithm II over the input sequence (``search = "inputs"``, agents/input_search.py):
    ACO_R over u(0..N-1), warm-started from the previous plan shifted by one step, the fixed
    gains' backstepping plan and u = 0."""

    name = "dmpc"

    def __init__(
        self,
        *,
        config: DmpcConfig,
        fixed_gains: tuple[float, float],
        weights: CostWeights,
        rng: np.random.Generator,
    ) -> None:
        self._config = config
        self._weights = weights
        self._rng = rng
        warm_up()
        input_search.warm_up()
        self._fixed = fixed_gains
        self._previous: FloatArray | None = None
        """The plan chosen at the last step (None: no warm start yet)."""
        self._settings = AcoSettings(
            ants=config.ants,
            archive=config.archive,
            iterations=config.iterations,
            q=config.q,
            xi=config.xi,
            initial=config.initial,
        )

    def reset(self) -> None:
        """Forget the previous plan: the next search starts without it."""
        self._previous = None

    def solve(self, problem: TrackingProblem) -> ControlResult:
        horizon = self._config.horizon
        prediction = predict(problem, horizon)
        k1 = np.full((1, horizon), self._fixed[0])
        k2 = np.full((1, horizon), self._fixed[1])
        law_plan = rollout(problem, prediction, self._weights, k1, k2).inputs_mps2[0]
        seeds = [law_plan, np.zeros((horizon, 3))]
        if self._previous is not None:
            seeds.insert(0, shifted(self._previous))
        found = search_inputs(
            problem,
            prediction,
            self._weights,
            horizon=horizon,
            seeds=np.stack(seeds),
            settings=self._settings,
            rng=self._rng,
        )
        self._previous = found.plan_mps2
        return ControlResult(
            u_mps2=found.plan_mps2[0].copy(),
            cost=found.best_cost,
            gains=np.zeros((0, 2)),
            plan_mps2=found.plan_mps2,
        )


class NullController:
    """Zero input, no solve: the same messages as a real controller with the work removed.

    Used to measure the runtime's own cost (the no-work floor of the throughput benchmark).
    """

    name = "none"

    def __init__(self, *, horizon: int) -> None:
        self._horizon = horizon

    def solve(self, problem: TrackingProblem) -> ControlResult:
        plan = np.zeros((self._horizon, 3))
        return ControlResult(
            u_mps2=plan[0].copy(), cost=0.0, gains=np.zeros((0, 2)), plan_mps2=plan
        )


def make_controller(config: ControllerConfig, *, rng: np.random.Generator) -> Controller:
    """The controller named by ``config.kind``, configured from the scenario."""
    weights = cost_weights(config.dmpc)
    gains = (config.backstepping.k1, config.backstepping.k2)
    if config.kind == "backstepping":
        return BacksteppingController(
            k1=gains[0],
            k2=gains[1],
            horizon=config.dmpc.horizon,
            weights=weights,
            law=config.backstepping.law,
        )
    if config.kind == "dmpc" and config.dmpc.search == "inputs":
        return InputDmpcController(config=config.dmpc, fixed_gains=gains, weights=weights, rng=rng)
    if config.kind == "dmpc":
        return DmpcController(config=config.dmpc, fixed_gains=gains, weights=weights, rng=rng)
    if config.kind == "none":
        return NullController(horizon=config.dmpc.horizon)
    return QpController(horizon=config.dmpc.horizon, weights=weights)
