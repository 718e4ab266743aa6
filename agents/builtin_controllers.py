"""The built-in controllers as plugins of the public API (agents/api.py, docs/controllers.md).

Each of ``dmpc`` (Algorithm II), ``backstepping`` (Algorithm I), ``qp`` and ``none``
(agents/controllers.py, agents/qp.py) is a :class:`~agents.api.ControllerPlugin` whose
parameter structure is the scenario's ``[controller]`` table itself (its ``[controller.dmpc]``
and ``[controller.backstepping]`` sub-tables, docs/model.md sections 6-7): each period the
observation becomes the tracking problem (agents/problem.py) that the solver minimises
(paper eq. 12) and its result becomes the :class:`~agents.api.Decision`.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Final, Protocol

from agents.api import ControllerPlugin, Decision, Observation, Setup
from agents.controllers import make_controller
from agents.interface import ControlResult
from agents.prediction import TrackingProblem
from agents.problem import tracking_problem
from swarm.core.config import ControllerConfig


class _Solver(Protocol):
    def solve(self, problem: TrackingProblem) -> ControlResult: ...


class ProblemController:
    """A built-in on the API: the observation's tracking problem, solved by ``kind``'s solver."""

    def __init__(self, config: ControllerConfig, setup: Setup) -> None:
        self._config = config
        self._setup = setup
        self.solver: _Solver = make_controller(config, rng=setup.rng)
        """The solver of ``config.kind`` (agents/controllers.py; tests and benchmarks spy on it)."""

    def reset(self) -> None:
        """The DMPC's warm start (its previous gains) back to the fixed pair; the others keep
        nothing between periods."""
        reset = getattr(self.solver, "reset", None)
        if reset is not None:
            reset()

    def step(self, observation: Observation) -> Decision:
        result = self.solver.solve(tracking_problem(observation, self._setup))
        return Decision(
            u_mps2=result.u_mps2,
            plan_mps2=result.plan_mps2,
            cost=result.cost,
            gains=result.gains,
        )


def _build(config: ControllerConfig, setup: Setup) -> ProblemController:
    return ProblemController(config, setup)


_DESCRIPTIONS: Final = {
    "dmpc": "Algorithm II: ACO_R over the backstepping gains along the horizon (eq. 12)",
    "backstepping": "Algorithm I: backstepping, fixed gains (eq. 25, or eq. 31 as printed)",
    "qp": "eq. 12 on the linearised condensed model, solved exactly (DAQP)",
    "none": "zero input without solving (the runtime's no-work floor)",
}

BUILTINS: Final = MappingProxyType(
    {
        name: ControllerPlugin(
            name=name, params=ControllerConfig, build=_build, description=description
        )
        for name, description in _DESCRIPTIONS.items()
    }
)
"""The built-in plugins by name; their ``params`` is the ``[controller]`` table."""
