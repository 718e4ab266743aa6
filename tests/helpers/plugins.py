"""Controller plugins the tests load by module path (``tests.helpers.plugins:NAME``): one
that raises, one that returns a non-finite input, one slower than the period, one with required
typed parameters, and objects that are not plugins (docs/controllers.md "Failures")."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from agents.api import (
    ControllerPlugin,
    Decision,
    EstimatorPlugin,
    EstimatorSetup,
    NeighbourEstimate,
    Observation,
    Setup,
)
from agents.estimation import NeighbourEstimator
from swarm.core.frames import FloatArray


@dataclass(frozen=True)
class FailParams:
    at_step: int = 5
    """The first period that fails."""
    agent: int = 2
    """The agent whose controller fails (the others hold a zero input)."""


class _Failing:
    def __init__(self, params: FailParams, setup: Setup, *, nan: bool) -> None:
        self._params = params
        self._agent = setup.agent
        self._nan = nan

    def reset(self) -> None:
        pass

    def step(self, observation: Observation) -> Decision:
        if self._agent == self._params.agent and observation.step >= self._params.at_step:
            if self._nan:
                return Decision(u_mps2=np.array([np.nan, 0.0, 0.0]))
            raise ZeroDivisionError("the plugin divided by zero")
        return Decision(u_mps2=np.zeros(3), telemetry={"calls": 1.0})


RAISES = ControllerPlugin(
    name="raises", params=FailParams, build=lambda p, s: _Failing(p, s, nan=False)
)
NAN = ControllerPlugin(name="nan", params=FailParams, build=lambda p, s: _Failing(p, s, nan=True))


@dataclass(frozen=True)
class SlowParams:
    agent: int = 2
    """The agent whose controller is slow (the others answer at once with a zero input)."""
    sleep_s: float = 0.15
    """Wall time each of its periods takes."""


class _Slow:
    def __init__(self, params: SlowParams, setup: Setup) -> None:
        self._params = params
        self._agent = setup.agent

    def reset(self) -> None:
        pass

    def step(self, observation: Observation) -> Decision:
        if self._agent == self._params.agent:
            time.sleep(self._params.sleep_s)
        return Decision(u_mps2=np.zeros(3), telemetry={"calls": 1.0})


SLOW = ControllerPlugin(name="slow", params=SlowParams, build=_Slow)


@dataclass(frozen=True)
class Required:
    gain: float


REQUIRED = ControllerPlugin(
    name="required", params=Required, build=lambda p, s: _Failing(FailParams(), s, nan=False)
)

NOT_A_PLUGIN = object()


@dataclass(frozen=True)
class DelegateParams:
    method: str = "difference"
    """The built-in estimator method this plugin hands every call to."""
    fail_at_s: float = -1.0
    """From this time on, ``estimate`` raises (< 0: never)."""


class _Delegating:
    def __init__(self, params: DelegateParams, setup: EstimatorSetup) -> None:
        self._inner = NeighbourEstimator(method=params.method)
        self._fail_at_s = params.fail_at_s
        self.agent = setup.agent

    def reset(self) -> None:
        self._inner.reset()

    def update(self, target: int, pos_m: FloatArray, t_s: float, own_wind_mps: FloatArray) -> None:
        self._inner.update(target, pos_m, t_s, own_wind_mps)

    def seen(self, target: int) -> bool:
        return self._inner.seen(target)

    def estimate(
        self,
        target: int,
        t_s: float,
        *,
        fallback_velocity_mps: FloatArray,
        own_wind_mps: FloatArray,
        own_wind_rate_mps2: FloatArray | None = None,
    ) -> NeighbourEstimate | None:
        if 0.0 <= self._fail_at_s <= t_s:
            raise RuntimeError("the estimator plugin gave up")
        return self._inner.estimate(
            target,
            t_s,
            fallback_velocity_mps=fallback_velocity_mps,
            own_wind_mps=own_wind_mps,
            own_wind_rate_mps2=own_wind_rate_mps2,
        )


DELEGATING_ESTIMATOR = EstimatorPlugin(name="delegating", params=DelegateParams, build=_Delegating)
"""A plugin estimator that is a built-in one behind the API: the same trajectory, bit for bit."""
