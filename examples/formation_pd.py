"""A minimal formation controller on the public API (docs/controllers.md, "A complete example").

Fly it: ``swarm sim paper-straight --controller examples/formation_pd.py:PLUGIN``.

The law: an inertial acceleration a = kp (p_des - p) + kd (v_des - v_ground) towards the mean
of the references (each neighbour's position plus this agent's offset from it, paper eq. 9;
the navigator for the leader), expressed in the velocity frame [along v, horizontal left, up
perpendicular to v] - the input u = [v_dot, chi_dot v cos(gamma), gamma_dot v] of
docs/model.md section 2 - and clipped to the vehicle's |a| bounds.
"""

from __future__ import annotations

import msgspec
import numpy as np

from agents.api import ControllerPlugin, Decision, Observation, Setup


class PdParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    kp_per_s2: float = 1.0
    """Position gain, 1/s^2."""
    kd_per_s: float = 2.0
    """Velocity gain, 1/s."""


def _velocity(state: np.ndarray) -> np.ndarray:
    v, chi, gamma = state
    return v * np.array([np.cos(chi) * np.cos(gamma), np.sin(chi) * np.cos(gamma), np.sin(gamma)])


class PdController:
    def __init__(self, params: PdParams, setup: Setup) -> None:
        self._params = params
        self._a_max = setup.limits.a_max_mps2

    def reset(self) -> None:
        """Nothing is kept between periods."""

    def step(self, observation: Observation) -> Decision:
        own = observation.own
        if observation.reference is not None:
            p_des = observation.reference.pos_m
            v_des = _velocity(observation.reference.state)
        else:
            p_des = np.mean([n.pos_m + n.offset_m for n in observation.neighbours], axis=0)
            v_des = np.mean([n.ground_velocity_mps for n in observation.neighbours], axis=0)
        error_m = p_des - own.pos_m
        a = self._params.kp_per_s2 * error_m + self._params.kd_per_s * (
            v_des - own.ground_velocity_mps
        )
        _, chi, gamma = own.state
        along = np.array([np.cos(chi) * np.cos(gamma), np.sin(chi) * np.cos(gamma), np.sin(gamma)])
        left = np.array([-np.sin(chi), np.cos(chi), 0.0])
        up = np.cross(along, left)
        u = np.clip([a @ along, a @ left, a @ up], -self._a_max, self._a_max)
        return Decision(u_mps2=u, telemetry={"position_error_m": float(np.linalg.norm(error_m))})


PLUGIN = ControllerPlugin(
    name="formation-pd",
    params=PdParams,
    build=PdController,
    description="PD on the mean reference, velocity-frame input",
)
