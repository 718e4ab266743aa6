"""The virtual navigator x_r(t) that only the leader knows (docs/model.md §11; Assumption 1).

Two kinds, both at constant airspeed v and constant flight-path angle gamma (the climb):

* ``straight``: p(t) = p0 + v t [cg cc, cg sc, sg].
* ``turn``: straight until t1 = turn_start_s, then a turn whose horizontal radius R varies
  linearly in time from radius_start_m at t1 to radius_end_m at t2 = duration_s, and stays at
  radius_end_m after t2. R is the radius of the horizontal projection of the path, so the
  heading rate is chi_dot = +-v cos(gamma) / R(t) ('left' = counter-clockwise = chi increasing);
  with a climb the path is a helix-like spiral.

Heading and position are exact closed forms: with R(t) = R1 + k (t - t1) and eps = k / (s v cg),
chi(t) = chi1 + (s v cg / k) ln(R / R1) and
  x - x1 = s / (1 + eps^2) [ (R sin chi - R1 sin chi1) + eps (R cos chi - R1 cos chi1) ],
  y - y1 = s / (1 + eps^2) [ eps (R sin chi - R1 sin chi1) - (R cos chi - R1 cos chi1) ],
which reduce to the circle for k = 0 (derivation: substitute R = R1 e^u in the integral of
v cg [cos chi, sin chi] dt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.core.config import ReferenceConfig
from swarm.core.frames import wrap_angle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ReferenceSampleArrays:
    """The navigator at one time."""

    pos_m: FloatArray
    """(3,) m, inertial ENU."""
    state: FloatArray
    """(3,) [v m/s, chi rad (wrapped), gamma rad]."""
    state_rate: FloatArray
    """(3,) d/dt [v, chi, gamma], [m/s^2, rad/s, rad/s]."""
    input_mps2: FloatArray
    """(3,) u_ref in the navigator's velocity frame: [v_dot, v cg chi_dot, v gamma_dot] =
    [0, s v^2 cg^2 / R, 0], m/s^2 (the input that makes the plant of docs/model.md, section 2 fly
    this path)."""


@dataclass(frozen=True)
class _Arc:
    """Start of a turn segment: position (3,) m, heading rad, radius m, radius rate m/s."""

    pos_m: FloatArray
    chi_rad: float
    radius_m: float
    radius_rate_mps: float


@dataclass(frozen=True)
class ReferenceTrajectory:
    """Straight line, or straight line then variable-radius turn (see the module docstring)."""

    start_m: FloatArray
    """(3,) position at t = 0, m, inertial."""
    speed_mps: float
    heading_rad: float
    climb_rad: float
    turn_start_s: float | None
    """None: straight line for ever."""
    turn_end_s: float
    """End of the radius ramp (the run duration), s."""
    radius_start_m: float
    radius_end_m: float
    turn_sign: float
    """+1 left (counter-clockwise), -1 right."""

    @classmethod
    def from_config(cls, cfg: ReferenceConfig, *, duration_s: float) -> ReferenceTrajectory:
        if cfg.speed_mps <= 0.0:
            raise ValueError("reference speed_mps must be > 0")
        if not abs(cfg.climb_rad) < math.pi / 2:
            raise ValueError("reference |climb_rad| must be < pi/2")
        if cfg.kind == "turn" and min(cfg.radius_start_m, cfg.radius_end_m) <= 0.0:
            raise ValueError("reference turn radii must be > 0")
        return cls(
            start_m=np.array(cfg.start_m, dtype=np.float64),
            speed_mps=cfg.speed_mps,
            heading_rad=cfg.heading_rad,
            climb_rad=cfg.climb_rad,
            turn_start_s=cfg.turn_start_s if cfg.kind == "turn" else None,
            turn_end_s=max(duration_s, cfg.turn_start_s),
            radius_start_m=cfg.radius_start_m,
            radius_end_m=cfg.radius_end_m,
            turn_sign=1.0 if cfg.turn_direction == "left" else -1.0,
        )

    def sample(self, t_s: float) -> ReferenceSampleArrays:
        """Position, state, state rate and input of the navigator at t_s (any real t_s)."""
        v, gamma = self.speed_mps, self.climb_rad
        cg = math.cos(gamma)
        if self.turn_start_s is None or t_s <= self.turn_start_s:
            pos = self._straight(t_s)
            chi, chi_rate = self.heading_rad, 0.0
        else:
            arc, tau = self._arc_at(t_s, self.turn_start_s)
            pos, chi, radius = self._along_arc(arc, tau)
            chi_rate = self.turn_sign * v * cg / radius
        return ReferenceSampleArrays(
            pos_m=pos,
            state=np.array([v, float(wrap_angle(chi)), gamma]),
            state_rate=np.array([0.0, chi_rate, 0.0]),
            input_mps2=np.array([0.0, v * cg * chi_rate, 0.0]),
        )

    def _straight(self, t_s: float) -> FloatArray:
        cg = math.cos(self.climb_rad)
        d = np.array(
            [
                cg * math.cos(self.heading_rad),
                cg * math.sin(self.heading_rad),
                math.sin(self.climb_rad),
            ]
        )
        return np.asarray(self.start_m + self.speed_mps * t_s * d, dtype=np.float64)

    def _arc_at(self, t_s: float, t1: float) -> tuple[_Arc, float]:
        """The turn segment containing t_s > t1 = turn_start_s and the time since its start."""
        t2 = self.turn_end_s
        ramp = (self.radius_end_m - self.radius_start_m) / (t2 - t1) if t2 > t1 else 0.0
        first = _Arc(self._straight(t1), self.heading_rad, self.radius_start_m, ramp)
        if t_s <= t2 or ramp == 0.0:
            return first, t_s - t1
        pos, chi, radius = self._along_arc(first, t2 - t1)
        return _Arc(pos, chi, radius, 0.0), t_s - t2

    def _along_arc(self, arc: _Arc, tau_s: float) -> tuple[FloatArray, float, float]:
        """(position, unwrapped heading, radius) tau_s after the start of ``arc``."""
        s, k, r1, chi1 = self.turn_sign, arc.radius_rate_mps, arc.radius_m, arc.chi_rad
        vh = self.speed_mps * math.cos(self.climb_rad)
        radius = r1 + k * tau_s
        if k == 0.0:
            chi = chi1 + s * vh * tau_s / r1
        else:
            chi = chi1 + s * vh * math.log1p(k * tau_s / r1) / k
        eps = k / (s * vh)
        dsin = radius * math.sin(chi) - r1 * math.sin(chi1)
        dcos = radius * math.cos(chi) - r1 * math.cos(chi1)
        g = s / (1.0 + eps * eps)
        delta = np.array(
            [
                g * (dsin + eps * dcos),
                g * (eps * dsin - dcos),
                self.speed_mps * math.sin(self.climb_rad) * tau_s,
            ]
        )
        return np.asarray(arc.pos_m + delta, dtype=np.float64), chi, radius
