"""The public controller API: what a formation controller receives each period and returns.

Import it from here (``from agents.api import ...``): this module is the stable path of
docs/controllers.md, and the built-in controllers (agents/builtin_controllers.py) are written
against it, as any plugin is. Units are in the names; positions and velocities are inertial
ENU, the state is [v m/s, chi rad, gamma rad] and the input is [a_x, a_y, a_z] m/s^2 in the
velocity frame (docs/model.md sections 1-2, paper eq. 1).

Lifecycle (docs/controllers.md "Lifecycle"): an agent builds its controller once, with
``plugin.build(params, setup)``, then calls ``reset()`` before its first period; each period
in which it has someone to follow it calls ``step(observation)`` and applies the returned
:class:`Decision`. A restarted agent (a process fault, docs/faults.md) is a new process: it
builds and resets a new controller. The neighbour estimator is replaceable the same way,
separately (:class:`EstimatorPlugin`, docs/controllers.md "The neighbour estimator").
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agents.estimation import NeighbourEstimate
from agents.prediction import InputLimits
from swarm.core.frames import FloatArray

__all__ = [
    "Controller",
    "ControllerPlugin",
    "Decision",
    "Estimator",
    "EstimatorPlugin",
    "EstimatorSetup",
    "InputLimits",
    "Neighbour",
    "NeighbourEstimate",
    "Observation",
    "OwnState",
    "Reference",
    "Setup",
]


@dataclass(frozen=True, slots=True)
class OwnState:
    """The agent's own estimated state at the period's start (its navigation reading)."""

    pos_m: FloatArray
    """(3,) position, inertial ENU, m."""
    state: FloatArray
    """(3,) [airspeed v m/s, heading chi rad, flight-path angle gamma rad] (paper eq. 1)."""
    ground_velocity_mps: FloatArray
    """(3,) ground velocity, inertial ENU, m/s."""
    wind_mps: FloatArray
    """(3,) wind estimate w = v_ground - v * direction(chi, gamma), inertial ENU, m/s."""
    wind_rate_mps2: FloatArray
    """(3,) its backward difference over the last period, m/s^2 (zeros at the first)."""


@dataclass(frozen=True, slots=True)
class Neighbour:
    """One sensing neighbour j as the agent's estimator sees it (docs/model.md section 4)."""

    agent: int
    """j, 1-based (UAV 1 is the leader)."""
    pos_m: FloatArray
    """(3,) estimated position, predicted to the present, inertial ENU, m."""
    ground_velocity_mps: FloatArray
    """(3,) estimated ground velocity, inertial ENU, m/s."""
    state: FloatArray
    """(3,) estimated [v m/s, chi rad, gamma rad] (paper eqs. 6-7)."""
    state_rate: FloatArray
    """(3,) d/dt of ``state`` [m/s^2, rad/s, rad/s]."""
    input_mps2: FloatArray
    """(3,) estimate of u_j, velocity frame of j, m/s^2."""
    age_s: float
    """Time since the newest measurement of j used, s (>= 0)."""
    fresh: bool
    """True when j was measured in this period (age below one period)."""
    offset_m: FloatArray
    """(3,) d_i - d_j: where this agent should be relative to j, m (inertial, or rotated by
    j's heading in the 'heading' formation frame)."""
    plan_mps2: FloatArray | None
    """(H, 3) u_j over the horizon H = ``controller.dmpc.horizon`` from j's latest shared plan
    (communication mode, plan_use 'horizon' or 'both'; shifted to now, last input held), else
    None."""


@dataclass(frozen=True, slots=True)
class Reference:
    """The virtual navigator x_r(t) (Assumption 1: only the leader, UAV 1, receives it)."""

    pos_m: FloatArray
    """(3,) position, inertial ENU, m."""
    state: FloatArray
    """(3,) [v m/s, chi rad, gamma rad]."""
    state_rate: FloatArray
    """(3,) d/dt of ``state``."""
    input_mps2: FloatArray
    """(3,) the navigator's input u_r, m/s^2."""


@dataclass(frozen=True, slots=True)
class Observation:
    """What ``Controller.step`` receives each period (the agent's view at step ``step``)."""

    step: int
    """Control period k (0-based)."""
    t_s: float
    """Simulated time k Ts, s."""
    own: OwnState
    u_prev_mps2: FloatArray
    """(3,) the input this agent commanded over the last period, m/s^2."""
    neighbours: tuple[Neighbour, ...]
    """The sensing neighbours with a usable estimate (not lost: age <= estimator.lost_after_s);
    empty for the leader."""
    reference: Reference | None
    """The navigator (leader only), else None."""


@dataclass(frozen=True, slots=True)
class Setup:
    """What a controller is built with, once per agent."""

    agent: int
    """This agent's id i, 1-based."""
    n_agents: int
    ts_s: float
    """Control period Ts, s."""
    offsets_m: FloatArray
    """(N, 3) formation offsets d_1..d_N relative to UAV 1, inertial ENU, m."""
    limits: InputLimits
    """U_i and X_i: |a| and per-period |delta a| bounds (m/s^2), airspeed range (m/s),
    |gamma| bound (rad). The plant clamps the input to them whatever is returned."""
    rng: np.random.Generator
    """This agent's generator, derived from the run seed (docs/architecture.md
    "Randomness"): the only randomness a controller may use, so runs replay exactly."""


@dataclass(frozen=True, slots=True)
class Decision:
    """What ``Controller.step`` returns."""

    u_mps2: FloatArray
    """(3,) the input to apply over the coming period, velocity frame, m/s^2; must be finite."""
    plan_mps2: FloatArray | None = None
    """(H, 3) predicted inputs, the first equal to ``u_mps2``, shared with neighbours in
    communication mode; None: the input alone is shared."""
    telemetry: Mapping[str, float] = field(default_factory=dict)
    """Named values recorded each period (``Telemetry.values``); finite numbers."""
    cost: float = 0.0
    """The predicted cost of the plan (the built-ins' eq. 12), recorded as ``Telemetry.cost``."""
    gains: FloatArray | None = None
    """(H, 2) (k1, k2) per horizon step (the built-ins), recorded as ``Telemetry.gains``."""


class Controller(Protocol):
    """A formation controller of one agent (docs/controllers.md)."""

    def reset(self) -> None:
        """Forget everything learned from earlier periods (called before the first period)."""

    def step(self, observation: Observation) -> Decision:
        """The input for this period. An exception is recorded as a ``controller_error``
        event and the agent holds its last command (docs/controllers.md "Failures")."""


@dataclass(frozen=True, slots=True)
class ControllerPlugin:
    """What ``kind`` names: a controller with its typed parameters.

    ``params`` is a ``msgspec.Struct`` or dataclass type; ``[controller.params]`` is checked
    against it before anything runs and ``build`` receives an instance of it.
    """

    name: str
    """Recorded as ``Telemetry.controller``."""
    params: type[Any]
    build: Callable[[Any, Setup], Controller]
    description: str = ""


@dataclass(frozen=True, slots=True)
class EstimatorSetup:
    """What a neighbour estimator is built with, once per agent."""

    agent: int
    """This agent's id i, 1-based."""
    ts_s: float
    """Control period Ts, s."""
    rng: np.random.Generator
    """A generator of its own, derived from the run seed (not the controller's)."""


class Estimator(Protocol):
    """Tracks of the sensing neighbours of one agent, from vision (docs/model.md section 4).

    Each period the agent calls ``update`` for every measurement that reached it (positions
    already reconstructed from the vision reading, inertial ENU, m), then ``estimate`` for
    each neighbour it follows; the result becomes the observation's :class:`Neighbour`.
    """

    def reset(self) -> None:
        """Forget every track (called once after the build)."""

    def update(self, target: int, pos_m: FloatArray, t_s: float, own_wind_mps: FloatArray) -> None:
        """One position of neighbour ``target`` measured at ``t_s`` (s); the agent's wind
        estimate (m/s, ENU) of that time turns ground into air velocity."""

    def seen(self, target: int) -> bool:
        """True once ``target`` has been measured."""

    def estimate(
        self,
        target: int,
        t_s: float,
        *,
        fallback_velocity_mps: FloatArray,
        own_wind_mps: FloatArray,
        own_wind_rate_mps2: FloatArray | None = None,
    ) -> NeighbourEstimate | None:
        """``target`` at ``t_s``, predicted forward by the age of its newest measurement;
        None if never seen. ``fallback_velocity_mps``: the agent's own ground velocity, for a
        neighbour measured once."""


@dataclass(frozen=True, slots=True)
class EstimatorPlugin:
    """What ``[estimator] method`` names: an estimator with its typed parameters."""

    name: str
    params: type[Any]
    build: Callable[[Any, EstimatorSetup], Estimator]
    description: str = ""
