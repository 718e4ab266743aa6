"""Controller plugins the tests load by module path (``tests.helpers.plugins:NAME``): one
that raises, one that returns a non-finite input, one with required typed parameters, and
objects that are not plugins (docs/controllers.md "Failures")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.api import ControllerPlugin, Decision, Observation, Setup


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
class Required:
    gain: float


REQUIRED = ControllerPlugin(
    name="required", params=Required, build=lambda p, s: _Failing(FailParams(), s, nan=False)
)

NOT_A_PLUGIN = object()
