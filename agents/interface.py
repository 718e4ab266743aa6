"""The built-in solvers' interface: a ``solve`` of a tracking problem into a result.

The built-in controllers (agents/controllers.py, agents/qp.py) implement :class:`Controller`;
agents/builtin_controllers.py puts each on the public controller API (agents/api.py,
docs/controllers.md), the interface an agent actually calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from agents.prediction import TrackingProblem
from swarm.core.frames import FloatArray


@dataclass(frozen=True)
class ControlResult:
    u_mps2: FloatArray  # (3,) input to apply now
    cost: float  # predicted eq. 12 cost of the plan
    gains: FloatArray  # (N, 2) (k1, k2) per horizon step; the fixed pair for backstepping
    plan_mps2: FloatArray  # (N, 3) predicted inputs, plan[0] == u


class Controller(Protocol):
    name: str

    def solve(self, problem: TrackingProblem) -> ControlResult: ...
