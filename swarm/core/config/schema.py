"""The scenario schema: one frozen :class:`Scenario` of msgspec structs, a unit in every name.

msgspec checks the types and refuses unknown or missing fields with the path of the offending
field (turned into a :class:`~swarm.core.config.errors.ScenarioError` by
``swarm/core/config/errors.py``); the rules that are not about types are in
``swarm/core/config/validate.py`` (docs/architecture.md, "Configuration").

UAV ids are 1-based in scenario files, as in the paper (UAV 1 is the leader); arrays in code are
0-based (index ``i - 1``), docs/model.md section 1. The values the paper leaves out are chosen in
the builtin files ``swarm/scenarios/*.toml``, each with a comment saying why (docs/model.md
section 9); the defaults below are the same choices.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import msgspec

from swarm.core.config.faults import FaultsConfig

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]


class _Cfg(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of every configuration struct: immutable, unknown fields refused.

    Subclasses repeat ``frozen=True, kw_only=True``: msgspec applies ``kw_only`` only to the
    fields of the class that declares it, and mypy does not inherit ``frozen``.
    """


class TimeConfig(_Cfg, frozen=True, kw_only=True):
    ts_s: float = 0.1
    """Control period Ts (paper Table 1), s."""
    steps: int = 150
    """Number of control periods simulated (the paper's 150)."""
    substeps: int = 4
    """RK4 sub-steps per control period in the world integrator (not in the paper: 25 ms steps
    keep the heading rate a_y / v_min integrated accurately)."""


class VehicleConfig(_Cfg, frozen=True, kw_only=True):
    """Limits of the fixed-wing point-mass model (docs/model.md section 2; paper section III.B).

    The paper names these sets (X_i, U_i) but gives no values; the defaults are the choices
    documented in ``swarm/scenarios/paper-straight.toml``.
    """

    v_min_mps: float = 1.0
    """Minimum airspeed, m/s (> 0: the model is singular at v = 0)."""
    v_max_mps: float = 20.0
    """Maximum airspeed, m/s."""
    gamma_max_rad: float = 0.6
    """Maximum |flight-path angle|, rad (< pi/2)."""
    a_max_mps2: Vec3 = (5.0, 5.0, 5.0)
    """|a_x|, |a_y|, |a_z| bounds in the velocity frame, m/s^2."""
    da_max_mps2: Vec3 = (5.0, 5.0, 5.0)
    """Bound on the change of each input component between two control periods, m/s^2
    (5 per 0.1 s: zero to full input in one period; 2.5 made Algorithm I limit-cycle)."""


class FormationConfig(_Cfg, frozen=True, kw_only=True):
    """Desired geometry and sensing topology (paper Tables 2 and 4, matrix L; the values chosen
    where the paper has none: docs/model.md section 9)."""

    offsets_m: list[Vec3]
    """d_i: desired position of UAV i relative to UAV 1, inertial ENU, m; d_1 = (0, 0, 0).
    Its length is the number of UAVs N."""
    sensing: list[tuple[int, int]]
    """Sensing edges (observer, target), 1-based ids: the observer sees the target by vision.
    Must form a directed acyclic graph in which every follower reaches UAV 1; the leader
    observes no one (it follows the reference, Assumption 1)."""
    frame: Literal["inertial", "heading"] = "inertial"
    """'inertial': offsets fixed in I (the paper's tables); 'heading': rotated by the
    neighbour's heading relative to the reference's initial heading."""


class InitialConfig(_Cfg, frozen=True, kw_only=True):
    """Initial state of every UAV (paper Tables 2 and 4)."""

    positions_m: list[Vec3]
    """Initial position of each UAV, inertial ENU, m; one entry per UAV, in id order."""
    speed_mps: float | None = None
    """Initial airspeed, m/s; None = v_min (the paper starts at v = 0, see docs/model.md)."""
    heading_rad: float | None = None
    """Initial heading chi, rad; None = the reference's initial heading."""
    gamma_rad: float = 0.0
    """Initial flight-path angle, rad (|gamma| <= gamma_max)."""


class ReferenceConfig(_Cfg, frozen=True, kw_only=True):
    """The virtual navigator x_r(t) that only the leader knows (Assumption 1)."""

    kind: Literal["straight", "turn"] = "straight"
    start_m: Vec3 = (5.0, 5.0, 0.0)
    """Position of the navigator at t = 0, inertial ENU, m (Table 4's 'reference line')."""
    speed_mps: float = 6.0
    """Navigator airspeed, m/s (within [v_min, v_max])."""
    heading_rad: float = math.pi / 2
    """Initial heading of the navigator, rad (+y: the formation offsets trail in -y)."""
    climb_rad: float = 0.0
    """Flight-path angle of the navigator, rad (|climb| <= gamma_max)."""
    turn_start_s: float = 2.0
    """kind='turn': straight flight until this time, s."""
    radius_start_m: float = 40.0
    """kind='turn': turning radius at turn_start_s, m."""
    radius_end_m: float = 20.0
    """kind='turn': turning radius at the end of the run (linear in time in between), m."""
    turn_direction: Literal["left", "right"] = "left"
    """kind='turn': 'left' = counter-clockwise seen from above (heading increases)."""


class PaperWind(_Cfg, frozen=True, kw_only=True, tag="paper", tag_field="kind"):
    """w = [0.7 sin(0.5 t), 0.6 sin(0.7 t), 0.9 sin(0.6 t)] m/s (paper section IV)."""

    amplitude_mps: Vec3 = (0.7, 0.6, 0.9)
    omega_radps: Vec3 = (0.5, 0.7, 0.6)


class ConstantWind(_Cfg, frozen=True, kw_only=True, tag="constant", tag_field="kind"):
    velocity_mps: Vec3 = (0.0, 0.0, 0.0)
    """Wind velocity (where the air moves to), inertial ENU, m/s."""


class GustWind(_Cfg, frozen=True, kw_only=True, tag="gust", tag_field="kind"):
    """Discrete 1-cosine gust: w = A/2 (1 - cos(2 pi (t - t0) / T)) for t0 <= t <= t0 + T."""

    start_s: float = 5.0
    """t0, s."""
    duration_s: float = 2.0
    """T, s (> 0)."""
    amplitude_mps: Vec3 = (0.0, 3.0, 0.0)
    """A, inertial ENU, m/s."""


class DrydenWind(_Cfg, frozen=True, kw_only=True, tag="dryden", tag_field="kind"):
    """Dryden turbulence (MIL-F-8785C form filters) driven by seeded white noise."""

    sigma_mps: Vec3 = (1.0, 1.0, 0.5)
    """Turbulence intensities sigma_u, sigma_v, sigma_w, m/s."""
    length_m: Vec3 = (200.0, 200.0, 50.0)
    """Scale lengths L_u, L_v, L_w, m."""
    airspeed_mps: float | None = None
    """Speed that maps spatial to temporal frequency; None = the reference speed."""


WindComponent = PaperWind | ConstantWind | GustWind | DrydenWind


class WindConfig(_Cfg, frozen=True, kw_only=True):
    components: list[WindComponent] = msgspec.field(default_factory=lambda: [PaperWind()])
    """The wind is the sum of its components (uniform in space, Assumption 2); [] = calm air."""


class SensorConfig(_Cfg, frozen=True, kw_only=True):
    """Synthetic sensors (docs/model.md section 3). Paper defaults: no noise, unlimited view."""

    vision_noise_std: Vec3 = (0.0, 0.0, 0.0)
    """Gaussian noise std on (range m, azimuth rad, elevation rad)."""
    fov_half_angle_rad: float | None = None
    """Half-angle of the camera cone about the velocity-frame x axis, rad, in (0, pi];
    None = unlimited."""
    max_range_m: float | None = None
    """Maximum vision range, m; None = unlimited."""
    nav_position_noise_std_m: float = 0.0
    nav_velocity_noise_std_mps: float = 0.0
    nav_angle_noise_std_rad: float = 0.0


class EstimatorConfig(_Cfg, frozen=True, kw_only=True):
    """Neighbour state estimation (docs/model.md section 4)."""

    method: str = "difference"
    """'difference': the paper's eqs. 4-8 with a backward difference; beyond the paper,
    'kalman' (constant velocity, for noisy sensors) and 'polynomial' (delay-aware: a cubic
    through the last four measurements, the neighbour predicted to the present with its
    velocity and acceleration; for exact, late or lost measurements, docs/faults.md); or a
    plugin, in the forms of ``controller.kind`` (docs/controllers.md "The neighbour
    estimator")."""
    params: dict[str, Any] = msgspec.field(default_factory=dict)
    """A plugin estimator's parameter table (as ``controller.params``); empty for the
    built-ins, whose parameters are the fields below."""
    kalman_accel_std_mps2: float = 2.0
    """Process noise of the constant-velocity Kalman filter (white acceleration), m/s^2 (> 0)."""
    kalman_position_std_m: float = 0.1
    """Measurement noise of the reconstructed neighbour position, m (> 0)."""
    lost_after_s: float = 3.0
    """A neighbour not measured for this long is no longer followed, s (> 0); with none left
    the agent flies on at constant speed, heading and flight-path angle (zero input)."""


class BacksteppingConfig(_Cfg, frozen=True, kw_only=True):
    """Algorithm I: its law and gains (paper Theorem 1, eqs. 25 and 31); the gains are also
    the ACO's warm start."""

    law: Literal["eq25", "eq31"] = "eq25"
    """'eq25': the full law of eq. 25 with the virtual control's terms (the stronger baseline,
    and the law the DMPC's prediction uses); 'eq31': the printed eq. 31, the paper's literal
    Algorithm I ("only equation (31) is used as an input"), which drops the k1 k2 J^-1 e1 and
    (k1 + k2) J^-1 dw terms (docs/model.md sections 6 and 12.18). ``swarm reproduce paper``
    flies 'eq31' as Algorithm I."""

    k1: float = 0.5
    """Position-error gain, 1/s (> 0). Table 3's four cases are not in the text."""
    k2: float = 8.0
    """Velocity/angle-error gain, 1/s (> 0). Eq. 28's modes solve
    lambda^2 + (k1 + k2) lambda + k1 k2 + sigma^2 = 0 with sigma = v for the lateral and
    vertical channels, so the damping (k1 + k2) / (2 sqrt(k1 k2 + v^2)) needs k2 >> k1 at
    speed: 0.5 and 8 give 0.67 at the reference speed 6 m/s (docs/model.md)."""


class DmpcConfig(_Cfg, frozen=True, kw_only=True):
    """Algorithm II (paper eqs. 11-12, Table 1) and its ant colony optimiser (ACO_R)."""

    horizon: int = 5
    """Prediction (= control) horizon N, steps (Table 1: 5 and 5)."""
    p_diag: Vec6 = (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
    """Diagonal of the stage error weight P (Table 1: diag(I3, 0.1 I3)), on [e1; e2]."""
    g_diag: Vec6 = (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
    """Diagonal of the terminal error weight G (Table 1: diag(10 I3, I3))."""
    q_diag: Vec3 = (0.1, 0.1, 0.1)
    """Diagonal of the input-variation weight Q (Table 1: 0.1 I)."""
    r_diag: Vec3 = (0.1, 0.1, 0.1)
    """Diagonal of the input-difference weight R (Table 1: 0.1 I)."""
    gains_per_step: bool = False
    """False: one (k1, k2) pair for the whole horizon; True: one pair per prediction step."""
    gain_change_weight: float = 0.0
    """Move suppression on the decision variables, beyond the paper (>= 0): the search
    minimises eq. 12 + w |k - k_prev|^2, k_prev the gains chosen at the last step. 0 is the
    paper's Algorithm II; 1.0 steadies the gains (docs/faults.md, docs/decisions.md)."""
    gain_min: float = 0.1
    """Lower bound of the ACO search box for each gain (> 0, Theorem 1 needs k > 0)."""
    gain_max: float = 12.0
    """Upper bound of the ACO search box for each gain."""
    ants: int = 16
    """Ants (candidate gain sets) per iteration, >= 2."""
    archive: int = 8
    """ACO_R archive size K, >= 2."""
    iterations: int = 5
    """ACO_R iterations per control step, >= 1."""
    initial: int = 24
    """Size of the first batch (warm-start seeds plus uniform draws), >= archive."""
    q: float = 0.3
    """ACO_R locality of the search (rank-weight spread)."""
    xi: float = 0.85
    """ACO_R speed of convergence (pheromone evaporation analogue)."""
    search: Literal["gains", "inputs"] = "gains"
    """What ACO_R searches. 'gains': the backstepping gains (k1, k2), the input following from
    the law (section III.C's reading, the default); 'inputs': the input sequence u(0..N-1)
    itself, 3 N values in the rate-reachable box, as eq. 12 states the problem
    (agents/input_search.py, docs/model.md section 7, docs/decisions.md). Both use the
    settings above (ants, archive, iterations, initial, q, xi); the gain fields do not apply
    to 'inputs'."""


class ControllerConfig(_Cfg, frozen=True, kw_only=True):
    kind: str = "dmpc"
    """A built-in - 'dmpc': Algorithm II; 'backstepping': Algorithm I; 'qp': the exact-QP
    reference solver; 'none': zero input without solving (the runtime's no-work floor, for
    benchmarks) - or a plugin: an entry-point name, ``module:attr`` or ``file.py:attr``
    (swarm/core/config/controller_ref.py, docs/controllers.md "Loading")."""
    params: dict[str, Any] = msgspec.field(default_factory=dict)
    """A plugin's parameter table, checked against the structure it declares before anything
    runs (agents/loading.py); after that check it holds every parameter, defaults included.
    Empty for the built-ins, whose parameters are the tables below."""
    backstepping: BacksteppingConfig = msgspec.field(default_factory=BacksteppingConfig)
    dmpc: DmpcConfig = msgspec.field(default_factory=DmpcConfig)
    communication: bool = False
    """True: every agent publishes its plan (its predicted inputs, the first the one it
    applies) and hears the plans of the UAVs it observes; ``plan_use`` says what for."""
    plan_use: Literal["horizon", "record", "both"] = "horizon"
    """What a follower does with its neighbours' plans (communication mode): 'horizon', their
    predicted inputs as u_j over the prediction horizon; 'record' (beyond the paper), the inputs
    they applied, to predict a late vision measurement to the present through them and to
    estimate their input (agents/input_record.py, docs/faults.md "Plans as a record");
    'both'."""


class Scenario(_Cfg, frozen=True, kw_only=True):
    """One complete, resolved experiment description."""

    name: str
    formation: FormationConfig
    initial: InitialConfig
    description: str = ""
    seed: int = 0
    """Run seed (>= 0); every random stream derives from it through numpy's SeedSequence."""
    time: TimeConfig = msgspec.field(default_factory=TimeConfig)
    vehicle: VehicleConfig = msgspec.field(default_factory=VehicleConfig)
    reference: ReferenceConfig = msgspec.field(default_factory=ReferenceConfig)
    wind: WindConfig = msgspec.field(default_factory=WindConfig)
    sensors: SensorConfig = msgspec.field(default_factory=SensorConfig)
    estimator: EstimatorConfig = msgspec.field(default_factory=EstimatorConfig)
    controller: ControllerConfig = msgspec.field(default_factory=ControllerConfig)
    faults: FaultsConfig = msgspec.field(default_factory=FaultsConfig)
    """Link, process and sensor faults to inject (swarm/core/config/faults.py); none by default."""

    @property
    def n_agents(self) -> int:
        return len(self.formation.offsets_m)
