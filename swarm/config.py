"""Scenario configuration: the typed schema, loading from TOML, and validation.

A scenario is one frozen :class:`Scenario`; every field has a unit in its name. The schema is
declared with ``msgspec`` structs so that type errors and unknown fields are caught by the
library with the path of the offending field; the checks that are not about types (a sensing
graph with a cycle, offsets that do not match N, ...) are in :func:`validate`.

UAV ids are 1-based in scenario files, as in the paper (UAV 1 is the leader); arrays in code are
0-based (index ``i - 1``).
"""

from __future__ import annotations

import math
from typing import Literal

import msgspec

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class _Cfg(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every configuration struct: immutable, unknown fields refused."""


class TimeConfig(_Cfg):
    ts_s: float = 0.1
    """Control period Ts (paper Table 1), s."""
    steps: int = 150
    """Number of control periods simulated (the paper's 150)."""
    substeps: int = 4
    """RK4 sub-steps per control period in the world integrator."""


class VehicleConfig(_Cfg):
    """Limits of the fixed-wing point-mass model (MODEL.md section 2; paper section III.B)."""

    v_min_mps: float = 1.0
    """Minimum airspeed, m/s (> 0: the model is singular at v = 0)."""
    v_max_mps: float = 20.0
    gamma_max_rad: float = 0.6
    """Maximum |flight-path angle|, rad (< pi/2)."""
    a_max_mps2: Vec3 = (5.0, 5.0, 5.0)
    """|a_x|, |a_y|, |a_z| bounds in the velocity frame, m/s^2."""
    da_max_mps2: Vec3 = (2.5, 2.5, 2.5)
    """Bound on the change of each input component between two control periods, m/s^2."""


class FormationConfig(_Cfg):
    """Desired geometry and sensing topology (MODEL.md section 7; paper Tables 2 and 4, matrix L)."""

    offsets_m: list[Vec3]
    """d_i: desired position of UAV i relative to UAV 1, inertial ENU, m; d_1 = (0, 0, 0)."""
    sensing: list[tuple[int, int]]
    """Sensing edges (observer, target), 1-based ids: the observer sees the target by vision."""
    frame: Literal["inertial", "heading"] = "inertial"
    """'inertial': offsets fixed in I (the paper's tables); 'heading': rotated by the
    neighbour's heading relative to the reference's initial heading."""


class InitialConfig(_Cfg):
    positions_m: list[Vec3]
    """Initial position of each UAV, inertial ENU, m."""
    speed_mps: float | None = None
    """Initial airspeed, m/s; None = v_min (the paper starts at v = 0, see docs/model.md)."""
    heading_rad: float | None = None
    """Initial heading chi, rad; None = the reference's initial heading."""
    gamma_rad: float = 0.0


class ReferenceConfig(_Cfg):
    """The virtual navigator x_r(t) that only the leader knows (Assumption 1)."""

    kind: Literal["straight", "turn"] = "straight"
    start_m: Vec3 = (5.0, 5.0, 0.0)
    speed_mps: float = 6.0
    heading_rad: float = math.pi / 2
    climb_rad: float = 0.0
    turn_start_s: float = 2.0
    """kind='turn': straight flight until this time, s."""
    radius_start_m: float = 40.0
    """kind='turn': turning radius at turn_start_s, m."""
    radius_end_m: float = 20.0
    """kind='turn': turning radius at the end of the run (linear in time in between), m."""
    turn_direction: Literal["left", "right"] = "left"


class PaperWind(_Cfg, tag="paper", tag_field="kind"):
    """w = [0.7 sin(0.5 t), 0.6 sin(0.7 t), 0.9 sin(0.6 t)] m/s (paper section IV)."""

    amplitude_mps: Vec3 = (0.7, 0.6, 0.9)
    omega_radps: Vec3 = (0.5, 0.7, 0.6)


class ConstantWind(_Cfg, tag="constant", tag_field="kind"):
    velocity_mps: Vec3 = (0.0, 0.0, 0.0)
    """Wind velocity (where the air moves to), inertial ENU, m/s."""


class GustWind(_Cfg, tag="gust", tag_field="kind"):
    """Discrete 1-cosine gust: w = A/2 (1 - cos(2 pi (t - t0) / T)) for t0 <= t <= t0 + T."""

    start_s: float = 5.0
    duration_s: float = 2.0
    amplitude_mps: Vec3 = (0.0, 3.0, 0.0)


class DrydenWind(_Cfg, tag="dryden", tag_field="kind"):
    """Dryden turbulence (MIL-F-8785C form filters) driven by seeded white noise."""

    sigma_mps: Vec3 = (1.0, 1.0, 0.5)
    """Turbulence intensities sigma_u, sigma_v, sigma_w, m/s."""
    length_m: Vec3 = (200.0, 200.0, 50.0)
    """Scale lengths L_u, L_v, L_w, m."""
    airspeed_mps: float | None = None
    """Speed that maps spatial to temporal frequency; None = the reference speed."""


WindComponent = PaperWind | ConstantWind | GustWind | DrydenWind


class WindConfig(_Cfg):
    components: list[WindComponent] = msgspec.field(default_factory=lambda: [PaperWind()])
    """The wind is the sum of its components (uniform in space, Assumption 2)."""


class SensorConfig(_Cfg):
    """Synthetic sensors (MODEL.md section 4). Paper defaults: no noise, unlimited view."""

    vision_noise_std: Vec3 = (0.0, 0.0, 0.0)
    """Gaussian noise std on (range m, azimuth rad, elevation rad)."""
    fov_half_angle_rad: float | None = None
    """Half-angle of the camera cone about the velocity-frame x axis; None = unlimited."""
    max_range_m: float | None = None
    """Maximum vision range, m; None = unlimited."""
    nav_position_noise_std_m: float = 0.0
    nav_velocity_noise_std_mps: float = 0.0
    nav_angle_noise_std_rad: float = 0.0


class EstimatorConfig(_Cfg):
    """Neighbour state estimation (MODEL.md section 5)."""

    method: Literal["difference", "kalman"] = "difference"
    kalman_accel_std_mps2: float = 2.0
    """Process noise of the constant-velocity Kalman filter (white acceleration), m/s^2."""
    kalman_position_std_m: float = 0.1
    """Measurement noise of the reconstructed neighbour position, m."""


class BacksteppingConfig(_Cfg):
    """Algorithm I gains (paper Theorem 1, eq. 31)."""

    k1: float = 1.0
    k2: float = 1.5


class DmpcConfig(_Cfg):
    """Algorithm II (paper eqs. 11-12, Table 1) and its ant colony optimiser (ACO_R)."""

    horizon: int = 5
    p_diag: Vec6 = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
    g_diag: Vec6 = (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
    q_diag: Vec3 = (0.1, 0.1, 0.1)
    r_diag: Vec3 = (0.1, 0.1, 0.1)
    gains_per_step: bool = False
    """False: one (k1, k2) pair for the whole horizon; True: one pair per prediction step."""
    gain_min: float = 0.2
    gain_max: float = 6.0
    ants: int = 16
    archive: int = 8
    iterations: int = 5
    q: float = 0.3
    """ACO_R locality of the search (rank-weight spread)."""
    xi: float = 0.85
    """ACO_R speed of convergence (pheromone evaporation analogue)."""


class ControllerConfig(_Cfg):
    kind: Literal["dmpc", "backstepping", "qp"] = "dmpc"
    backstepping: BacksteppingConfig = msgspec.field(default_factory=BacksteppingConfig)
    dmpc: DmpcConfig = msgspec.field(default_factory=DmpcConfig)
    communication: bool = False
    """True: followers also use their neighbours' published plans (u_j over the horizon)."""


class Scenario(_Cfg):
    """One complete, resolved experiment description."""

    name: str
    formation: FormationConfig
    initial: InitialConfig
    description: str = ""
    seed: int = 0
    time: TimeConfig = msgspec.field(default_factory=TimeConfig)
    vehicle: VehicleConfig = msgspec.field(default_factory=VehicleConfig)
    reference: ReferenceConfig = msgspec.field(default_factory=ReferenceConfig)
    wind: WindConfig = msgspec.field(default_factory=WindConfig)
    sensors: SensorConfig = msgspec.field(default_factory=SensorConfig)
    estimator: EstimatorConfig = msgspec.field(default_factory=EstimatorConfig)
    controller: ControllerConfig = msgspec.field(default_factory=ControllerConfig)

    @property
    def n_agents(self) -> int:
        return len(self.formation.offsets_m)
