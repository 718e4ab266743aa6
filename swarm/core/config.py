"""Scenario configuration: the typed schema, loading from TOML, and validation.

A scenario is one frozen :class:`Scenario`; every field has a unit in its name. The schema is
declared with ``msgspec`` structs so that type errors and unknown fields are caught by the
library with the path of the offending field; the checks that are not about types (a sensing
graph with a cycle, offsets that do not match N, ...) are in :func:`validate`.

UAV ids are 1-based in scenario files, as in the paper (UAV 1 is the leader); arrays in code are
0-based (index ``i - 1``).

Every error is a :class:`ScenarioError` naming the source (file, builtin or generator), the
dotted path of the field (``time.ts_s``, ``formation.offsets_m[2]``) and a readable reason.
The values the paper leaves out are chosen in the builtin files ``swarm/scenarios/*.toml``,
each with a comment saying why; the defaults below are the same choices.
"""

from __future__ import annotations

import difflib
import importlib.resources
import math
import re
import tomllib
from collections.abc import Iterator, Mapping
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Literal

import msgspec
import msgspec.inspect
import numpy as np

from swarm.core.fault_config import LINK_KINDS, FaultsConfig, LinkFaults

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]

DEFAULT_SCENARIO = "paper-straight"
"""The builtin loaded when no scenario is named."""

GRID_SPACING_M = 5.0
"""Spacing of :func:`generated_scenario` formations (the paper's diamond uses 5 m steps)."""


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
    """Limits of the fixed-wing point-mass model (docs/model.md, section 2; paper section III.B).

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
    """Desired geometry and sensing topology (docs/model.md §11; paper Tables 2 and 4, matrix L)."""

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
    """Synthetic sensors (docs/model.md, section 3). Paper defaults: no noise, unlimited view."""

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
    """Neighbour state estimation (docs/model.md, section 4)."""

    method: Literal["difference", "kalman", "polynomial"] = "difference"
    """'difference': the paper's eqs. 4-8 with a backward difference; beyond the paper,
    'kalman' (constant velocity, for noisy sensors) and 'polynomial' (delay-aware: a cubic
    through the last four measurements, the neighbour predicted to the present with its
    velocity and acceleration; for exact, late or lost measurements, docs/faults.md)."""
    kalman_accel_std_mps2: float = 2.0
    """Process noise of the constant-velocity Kalman filter (white acceleration), m/s^2 (> 0)."""
    kalman_position_std_m: float = 0.1
    """Measurement noise of the reconstructed neighbour position, m (> 0)."""
    lost_after_s: float = 3.0
    """A neighbour not measured for this long is no longer followed, s (> 0); with none left
    the agent flies on at constant speed, heading and flight-path angle (zero input)."""


class BacksteppingConfig(_Cfg, frozen=True, kw_only=True):
    """Algorithm I gains (paper Theorem 1, eq. 31); also the ACO's warm start."""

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


class ControllerConfig(_Cfg, frozen=True, kw_only=True):
    kind: Literal["dmpc", "backstepping", "qp", "none"] = "dmpc"
    """'dmpc': Algorithm II; 'backstepping': Algorithm I; 'qp': the exact-QP reference solver;
    'none': zero input without solving (the runtime's no-work floor, for benchmarks)."""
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
    """Link, process and sensor faults to inject (swarm/core/fault_config.py); none by default."""

    @property
    def n_agents(self) -> int:
        return len(self.formation.offsets_m)


# --------------------------------------------------------------------------------------------
# Errors


class ScenarioError(Exception):
    """An invalid scenario: ``str(e) == f"{source}: {field}: {reason}"``.

    ``source`` names the file, builtin or generator; ``field`` is the dotted path of the field
    (``time.ts_s``, ``formation.offsets_m[2]``) or a pseudo-field in angle brackets
    (``<toml>``, ``<json>``, ``<file>``, ``<scenario>``) for problems that are not one field's.
    """

    def __init__(self, source: str, field: str, reason: str) -> None:
        # The three parts as args keep the exception picklable (process boundaries).
        super().__init__(source, field, reason)
        self.source = source
        self.field = field
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.source}: {self.field}: {self.reason}"


_AT_PATH = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.DOTALL)
_UNKNOWN_FIELD = re.compile(r"^Object contains unknown field `(?P<name>[^`]*)`$")
_MISSING_FIELD = re.compile(r"^Object missing required field `(?P<name>[^`]*)`$")
_INVALID_VALUE = re.compile(r"^Invalid (?:enum )?value (?P<value>.*)$")
_PATH_SEGMENT = re.compile(r"\.(?P<name>[^.\[]+)|\[(?P<index>\d+)\]")


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _types_at(path: str) -> list[msgspec.inspect.Type]:
    """The schema types found at a dotted path of :class:`Scenario` (several under a union)."""
    current: list[msgspec.inspect.Type] = [msgspec.inspect.type_info(Scenario)]
    for m in _PATH_SEGMENT.finditer("." + path if path and path[0] != "[" else path):
        expanded: list[msgspec.inspect.Type] = []
        for t in current:
            expanded.extend(t.types if isinstance(t, msgspec.inspect.UnionType) else [t])
        nxt: list[msgspec.inspect.Type] = []
        for t in expanded:
            if m["name"] is not None and isinstance(t, msgspec.inspect.StructType):
                nxt.extend(f.type for f in t.fields if f.name == m["name"])
                if t.tag_field == m["name"]:
                    nxt.append(msgspec.inspect.LiteralType(values=(t.tag,)))
            elif m["index"] is not None and isinstance(t, msgspec.inspect.ListType):
                nxt.append(t.item_type)
            elif m["index"] is not None and isinstance(t, msgspec.inspect.TupleType):
                i = int(m["index"])
                nxt.extend(t.item_types[i : i + 1])
        current = nxt
    return current


def _unknown_field_reason(parent: str, name: str) -> str:
    structs = [t for t in _types_at(parent) if isinstance(t, msgspec.inspect.StructType)]
    if len(structs) != 1:
        return "unknown field"
    valid = [f.name for f in structs[0].fields]
    close = difflib.get_close_matches(name, valid, n=1)
    if close:
        return f"unknown field; did you mean `{close[0]}`?"
    return "unknown field; valid fields: " + ", ".join(valid)


def _invalid_value_reason(path: str, value: str) -> str:
    allowed: list[str] = []
    for t in _types_at(path):
        if isinstance(t, msgspec.inspect.LiteralType):
            allowed.extend(repr(v) for v in t.values)
    if not allowed:
        return f"invalid value {value}"
    return f"invalid value {value}; expected one of {', '.join(allowed)}"


def _from_validation_error(exc: msgspec.ValidationError, source: str) -> ScenarioError:
    """Turn msgspec's "<message> - at `$.a.b[2]`" into a ScenarioError for field a.b[2]."""
    m = _AT_PATH.match(str(exc))
    msg, path = (m["msg"], m["path"] or "") if m else (str(exc), "")
    path = path.removeprefix(".")
    if unknown := _UNKNOWN_FIELD.match(msg):
        field = _join(path, unknown["name"])
        return ScenarioError(source, field, _unknown_field_reason(path, unknown["name"]))
    if missing := _MISSING_FIELD.match(msg):
        return ScenarioError(source, _join(path, missing["name"]), "required field is missing")
    if invalid := _INVALID_VALUE.match(msg):
        reason = _invalid_value_reason(path, invalid["value"])
        return ScenarioError(source, path or "<scenario>", reason)
    reason = msg.replace("`", "")
    return ScenarioError(source, path or "<scenario>", reason[:1].lower() + reason[1:])


# --------------------------------------------------------------------------------------------
# Loading


def builtin_scenario_dir() -> Traversable:
    """The built-in scenarios' folder, ``swarm/scenarios``: package data, not a path, so it
    works from a source tree, a wheel or a zip."""
    return importlib.resources.files("swarm").joinpath("scenarios")


def builtin_scenarios() -> list[str]:
    """Names (file stems) of the TOML scenarios shipped in ``swarm/scenarios``, sorted."""
    return sorted(
        entry.name.removesuffix(".toml")
        for entry in builtin_scenario_dir().iterdir()
        if entry.is_file() and entry.name.endswith(".toml")
    )


def _builtins_hint() -> str:
    return "builtin scenarios: " + ", ".join(builtin_scenarios())


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """Load and validate a scenario.

    ``None`` loads :data:`DEFAULT_SCENARIO`. A ``str`` equal to a builtin name (see
    :func:`builtin_scenarios`) loads that builtin, even if a file of that name exists in the
    working directory; anything else is a path to a TOML file.
    """
    if name_or_path is None:
        name_or_path = DEFAULT_SCENARIO
    if isinstance(name_or_path, str) and name_or_path in builtin_scenarios():
        source = f"swarm/scenarios/{name_or_path}.toml"
        text = builtin_scenario_dir().joinpath(f"{name_or_path}.toml").read_text(encoding="utf-8")
        return parse_scenario(text, source=source)
    path = Path(name_or_path)
    looks_like_path = (
        isinstance(name_or_path, Path) or path.suffix == ".toml" or len(path.parts) > 1
    )
    if not path.exists():
        if looks_like_path:
            raise ScenarioError(str(path), "<file>", f"no such file; {_builtins_hint()}")
        raise ScenarioError(
            str(name_or_path),
            "<scenario>",
            f"neither a builtin scenario nor an existing file; {_builtins_hint()}",
        )
    if not path.is_file():
        raise ScenarioError(str(path), "<file>", "not a regular file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "<file>", f"cannot be read: {exc}") from None
    return parse_scenario(text, source=str(path))


def parse_scenario(text: str, *, source: str) -> Scenario:
    """Parse TOML text into a validated :class:`Scenario`; ``source`` names it in errors."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "<toml>", str(exc)) from None
    try:
        scenario = msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise _from_validation_error(exc, source) from None
    return validate(scenario, source=source)


def to_json(scenario: Scenario) -> bytes:
    """The resolved configuration as JSON (schema field order; every field, defaults included)."""
    return msgspec.json.encode(scenario)


def from_json(data: bytes, *, source: str) -> Scenario:
    """Inverse of :func:`to_json`, validated (e.g. the ``config.json`` of a recording)."""
    try:
        scenario = msgspec.json.decode(data, type=Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise _from_validation_error(exc, source) from None
    except msgspec.DecodeError as exc:
        raise ScenarioError(source, "<json>", str(exc)) from None
    return validate(scenario, source=source)


# --------------------------------------------------------------------------------------------
# Validation


def _fmt(value: object) -> str:
    return repr(value)


def _fail(source: str, field: str, reason: str) -> ScenarioError:
    return ScenarioError(source, field, reason)


def _gt(source: str, field: str, value: float, bound: float, what: str = "") -> None:
    if not value > bound:
        raise _fail(source, field, f"must be > {what or _fmt(bound)}, got {_fmt(value)}")


def _ge(source: str, field: str, value: float, bound: float) -> None:
    if not value >= bound:
        raise _fail(source, field, f"must be >= {_fmt(bound)}, got {_fmt(value)}")


def _each_gt(source: str, field: str, values: tuple[float, ...], bound: float) -> None:
    for i, v in enumerate(values):
        _gt(source, f"{field}[{i}]", v, bound)


def _each_ge(source: str, field: str, values: tuple[float, ...], bound: float) -> None:
    for i, v in enumerate(values):
        _ge(source, f"{field}[{i}]", v, bound)


def _within(source: str, field: str, value: float, lo: float, hi: float, names: str) -> None:
    if not lo <= value <= hi:
        raise _fail(
            source, field, f"must be within [{names}] = [{lo!r}, {hi!r}], got {_fmt(value)}"
        )


def _numpy_scalar(obj: Any) -> Any:
    # Overrides may come from numpy code (np.int64 steps); anything else is a real type error.
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"unsupported value of type {type(obj).__name__}: {obj!r}")


def _retype(scenario: Scenario, source: str) -> Scenario:
    """Re-check the types of a struct built in code (``msgspec.structs.replace`` checks none).

    Also normalises: ints in float fields become floats, lists in tuple fields tuples.
    """
    if not isinstance(scenario, Scenario):
        raise _fail(source, "<scenario>", f"expected a Scenario, got {type(scenario).__name__}")
    try:
        data = msgspec.to_builtins(scenario, enc_hook=_numpy_scalar)
    except TypeError as exc:
        raise _fail(source, "<scenario>", str(exc)) from None
    try:
        return msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise _from_validation_error(exc, source) from None


def _non_finite(obj: object, path: str) -> Iterator[tuple[str, float]]:
    if isinstance(obj, msgspec.Struct):
        for name in obj.__struct_fields__:
            yield from _non_finite(getattr(obj, name), _join(path, name))
    elif isinstance(obj, list | tuple):
        for i, item in enumerate(obj):
            yield from _non_finite(item, f"{path}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        yield path, obj


def _check_formation(s: Scenario, source: str) -> None:
    f = s.formation
    n = len(f.offsets_m)
    if n < 1:
        raise _fail(source, "formation.offsets_m", "must list at least one UAV (the leader)")
    if tuple(f.offsets_m[0]) != (0.0, 0.0, 0.0):
        raise _fail(
            source,
            "formation.offsets_m[0]",
            f"the leader's offset d_1 must be (0.0, 0.0, 0.0), got {_fmt(f.offsets_m[0])}",
        )
    if len(s.initial.positions_m) != n:
        raise _fail(
            source,
            "initial.positions_m",
            f"must have one position per UAV ({n}, the length of formation.offsets_m), "
            f"got {len(s.initial.positions_m)}",
        )
    _check_sensing(f.sensing, n, source)


def _check_sensing(
    edges: list[tuple[int, int]], n: int, source: str, field: str = "formation.sensing"
) -> None:
    first_seen: dict[tuple[int, int], int] = {}
    targets: list[list[int]] = [[] for _ in range(n + 1)]  # 1-based; index 0 unused
    for k, (obs, tgt) in enumerate(edges):
        edge = f"edge [{k}] {obs} -> {tgt}"
        for role, uid in (("observer", obs), ("target", tgt)):
            if not 1 <= uid <= n:
                raise _fail(source, field, f"{edge}: {role} {uid} is not a UAV id (1..{n})")
        if obs == tgt:
            raise _fail(source, field, f"{edge}: a UAV cannot observe itself (self-loop)")
        if (obs, tgt) in first_seen:
            raise _fail(source, field, f"{edge}: duplicate of edge [{first_seen[(obs, tgt)]}]")
        first_seen[(obs, tgt)] = k
        if obs == 1:
            raise _fail(
                source,
                field,
                f"{edge}: the leader (UAV 1) follows the reference and observes no UAV",
            )
        targets[obs].append(tgt)
    for t in targets:
        t.sort()

    # Cycles: iterative depth-first search (formations may hold thousands of UAVs).
    state = [0] * (n + 1)  # 0 unvisited, 1 on the current path, 2 finished
    for root in range(1, n + 1):
        if state[root]:
            continue
        state[root] = 1
        path = [root]
        stack = [iter(targets[root])]
        while stack:
            nxt = next(stack[-1], None)
            if nxt is None:
                state[path.pop()] = 2
                stack.pop()
            elif state[nxt] == 1:
                cycle = [*path[path.index(nxt) :], nxt]
                raise _fail(source, field, "cycle " + " -> ".join(map(str, cycle)))
            elif state[nxt] == 0:
                state[nxt] = 1
                path.append(nxt)
                stack.append(iter(targets[nxt]))

    # Reachability: walk the edges backwards from the leader.
    observers: list[list[int]] = [[] for _ in range(n + 1)]
    for obs in range(1, n + 1):
        for tgt in targets[obs]:
            observers[tgt].append(obs)
    reached = [False] * (n + 1)
    reached[1] = True
    frontier = [1]
    while frontier:
        node = frontier.pop()
        for obs in observers[node]:
            if not reached[obs]:
                reached[obs] = True
                frontier.append(obs)
    for uid in range(2, n + 1):
        if not reached[uid]:
            detail = "" if targets[uid] else " (it observes no UAV)"
            raise _fail(
                source,
                field,
                f"UAV {uid} cannot reach the leader (UAV 1) through the sensing graph{detail}",
            )


def _check_time(s: Scenario, source: str) -> None:
    _gt(source, "time.ts_s", s.time.ts_s, 0.0)
    _ge(source, "time.steps", s.time.steps, 1)
    _ge(source, "time.substeps", s.time.substeps, 1)


def _check_vehicle(s: Scenario, source: str) -> None:
    v = s.vehicle
    _gt(source, "vehicle.v_min_mps", v.v_min_mps, 0.0)
    _gt(source, "vehicle.v_max_mps", v.v_max_mps, v.v_min_mps, f"v_min_mps ({v.v_min_mps!r})")
    _gt(source, "vehicle.gamma_max_rad", v.gamma_max_rad, 0.0)
    if not v.gamma_max_rad < math.pi / 2:
        raise _fail(source, "vehicle.gamma_max_rad", f"must be < pi/2, got {_fmt(v.gamma_max_rad)}")
    _each_gt(source, "vehicle.a_max_mps2", v.a_max_mps2, 0.0)
    _each_gt(source, "vehicle.da_max_mps2", v.da_max_mps2, 0.0)


def _check_controller(s: Scenario, source: str) -> None:
    b = s.controller.backstepping
    _gt(source, "controller.backstepping.k1", b.k1, 0.0)
    _gt(source, "controller.backstepping.k2", b.k2, 0.0)
    d = s.controller.dmpc
    p = "controller.dmpc"
    _ge(source, f"{p}.horizon", d.horizon, 1)
    _each_ge(source, f"{p}.p_diag", d.p_diag, 0.0)
    _each_gt(source, f"{p}.p_diag", d.p_diag[:3], 0.0)
    _each_ge(source, f"{p}.g_diag", d.g_diag, 0.0)
    _each_gt(source, f"{p}.g_diag", d.g_diag[:3], 0.0)
    _each_ge(source, f"{p}.q_diag", d.q_diag, 0.0)
    _each_ge(source, f"{p}.r_diag", d.r_diag, 0.0)
    _gt(source, f"{p}.gain_min", d.gain_min, 0.0)
    _gt(source, f"{p}.gain_max", d.gain_max, d.gain_min, f"gain_min ({d.gain_min!r})")
    _ge(source, f"{p}.gain_change_weight", d.gain_change_weight, 0.0)
    _ge(source, f"{p}.ants", d.ants, 2)
    _ge(source, f"{p}.archive", d.archive, 2)
    _ge(source, f"{p}.iterations", d.iterations, 1)
    _ge(source, f"{p}.initial", d.initial, d.archive)
    _gt(source, f"{p}.q", d.q, 0.0)
    _gt(source, f"{p}.xi", d.xi, 0.0)
    if s.controller.plan_use != "horizon" and not s.controller.communication:
        raise _fail(
            source,
            "controller.plan_use",
            f"{s.controller.plan_use!r} needs plans: set controller.communication = true",
        )


def _check_sensors(s: Scenario, source: str) -> None:
    c = s.sensors
    _each_ge(source, "sensors.vision_noise_std", c.vision_noise_std, 0.0)
    if c.fov_half_angle_rad is not None and not 0.0 < c.fov_half_angle_rad <= math.pi:
        raise _fail(
            source,
            "sensors.fov_half_angle_rad",
            f"must be within (0, pi], got {_fmt(c.fov_half_angle_rad)}",
        )
    if c.max_range_m is not None:
        _gt(source, "sensors.max_range_m", c.max_range_m, 0.0)
    _ge(source, "sensors.nav_position_noise_std_m", c.nav_position_noise_std_m, 0.0)
    _ge(source, "sensors.nav_velocity_noise_std_mps", c.nav_velocity_noise_std_mps, 0.0)
    _ge(source, "sensors.nav_angle_noise_std_rad", c.nav_angle_noise_std_rad, 0.0)
    e = s.estimator
    _gt(source, "estimator.kalman_accel_std_mps2", e.kalman_accel_std_mps2, 0.0)
    _gt(source, "estimator.kalman_position_std_m", e.kalman_position_std_m, 0.0)
    _gt(source, "estimator.lost_after_s", e.lost_after_s, 0.0)


def _check_reference_and_initial(s: Scenario, source: str) -> None:
    v, r, i = s.vehicle, s.reference, s.initial
    speeds = "v_min_mps, v_max_mps"
    _within(source, "reference.speed_mps", r.speed_mps, v.v_min_mps, v.v_max_mps, speeds)
    if not abs(r.climb_rad) <= v.gamma_max_rad:
        raise _fail(
            source,
            "reference.climb_rad",
            f"|climb| must be <= gamma_max_rad ({v.gamma_max_rad!r}), got {_fmt(r.climb_rad)}",
        )
    _ge(source, "reference.turn_start_s", r.turn_start_s, 0.0)
    _gt(source, "reference.radius_start_m", r.radius_start_m, 0.0)
    _gt(source, "reference.radius_end_m", r.radius_end_m, 0.0)
    if i.speed_mps is not None:
        _within(source, "initial.speed_mps", i.speed_mps, v.v_min_mps, v.v_max_mps, speeds)
    if not abs(i.gamma_rad) <= v.gamma_max_rad:
        raise _fail(
            source,
            "initial.gamma_rad",
            f"|gamma| must be <= gamma_max_rad ({v.gamma_max_rad!r}), got {_fmt(i.gamma_rad)}",
        )


def _check_wind(s: Scenario, source: str) -> None:
    for k, w in enumerate(s.wind.components):
        p = f"wind.components[{k}]"
        if isinstance(w, DrydenWind):
            _each_ge(source, f"{p}.sigma_mps", w.sigma_mps, 0.0)
            _each_gt(source, f"{p}.length_m", w.length_m, 0.0)
            if w.airspeed_mps is not None:
                _gt(source, f"{p}.airspeed_mps", w.airspeed_mps, 0.0)
        elif isinstance(w, GustWind):
            _gt(source, f"{p}.duration_s", w.duration_s, 0.0)


def _check_link_faults(f: LinkFaults, path: str, source: str) -> None:
    for name in ("loss_p", "ge_r", "ge_h", "ge_k"):
        _within(source, f"{path}.{name}", getattr(f, name), 0.0, 1.0, "0, 1")
    if f.loss == "gilbert_elliott" and f.loss_p > 0.0 and not f.ge_r > 0.0:
        raise _fail(source, f"{path}.ge_r", "must be > 0 (with r = 0 a burst never ends)")
    _ge(source, f"{path}.latency_s", f.latency_s, 0.0)
    _ge(source, f"{path}.jitter_s", f.jitter_s, 0.0)


def _check_uav(source: str, field: str, uid: int | None, n: int) -> None:
    if uid is not None and not 1 <= uid <= n:
        raise _fail(source, field, f"{uid} is not a UAV id (1..{n})")


def _check_window(source: str, path: str, start: float, end: float, start_name: str) -> None:
    _ge(source, f"{path}.{start_name}", start, 0.0)
    if not end > start:
        raise _fail(source, f"{path}.end_s", f"must be > {start_name} ({start}), got {end}")


def _check_faults(s: Scenario, source: str) -> None:
    f = s.faults
    n = s.n_agents
    duration = s.time.steps * s.time.ts_s
    for kind in LINK_KINDS:
        _check_link_faults(getattr(f, kind), f"faults.{kind}", source)
    for k, o in enumerate(f.link):
        p = f"faults.link[{k}]"
        _check_link_faults(o, p, source)
        _check_uav(source, f"{p}.source", o.source, n)
        _check_uav(source, f"{p}.target", o.target, n)
        if o.kind == "command" and o.source != o.target:
            raise _fail(source, f"{p}.target", "a command link goes from an agent to its own UAV")
        if o.kind != "command" and o.source == o.target:
            raise _fail(source, f"{p}.target", f"a {o.kind} link joins two different UAVs")
    for k, d in enumerate(f.link_down):
        p = f"faults.link_down[{k}]"
        _check_uav(source, f"{p}.source", d.source, n)
        _check_uav(source, f"{p}.target", d.target, n)
        _check_window(source, p, d.start_s, d.end_s, "start_s")
    for k, t in enumerate(f.topology):
        p = f"faults.topology[{k}]"
        _within(source, f"{p}.at_s", t.at_s, 0.0, duration, "0, end of run")
        _check_sensing(list(t.sensing), n, source, f"{p}.sensing")
    for k, c in enumerate(f.crash):
        p = f"faults.crash[{k}]"
        _check_uav(source, f"{p}.agent", c.agent, n)
        _within(source, f"{p}.at_s", c.at_s, 0.0, duration, "0, end of run")
        if c.restart_s is not None and not c.restart_s > c.at_s:
            raise _fail(source, f"{p}.restart_s", f"must be > at_s ({c.at_s}), got {c.restart_s}")
    crashed = [c.agent for c in f.crash]
    if len(set(crashed)) != len(crashed):
        raise _fail(source, "faults.crash", "at most one crash per agent")
    for k, z in enumerate(f.freeze):
        p = f"faults.freeze[{k}]"
        _check_uav(source, f"{p}.agent", z.agent, n)
        _within(source, f"{p}.at_s", z.at_s, 0.0, duration, "0, end of run")
        _gt(source, f"{p}.duration_s", z.duration_s, 0.0)
        if z.agent in crashed:
            raise _fail(source, f"{p}.agent", f"agent {z.agent} also crashes: one process fault")
    frozen = [z.agent for z in f.freeze]
    if len(set(frozen)) != len(frozen):
        raise _fail(source, "faults.freeze", "at most one freeze per agent")
    for k, e in enumerate(f.sensor):
        p = f"faults.sensor[{k}]"
        _check_uav(source, f"{p}.agent", e.agent, n)
        _check_window(source, p, e.start_s, e.end_s, "start_s")
        if e.kind == "noise":
            _each_ge(source, f"{p}.value", e.value, 0.0)
    for k, g in enumerate(f.gust):
        p = f"faults.gust[{k}]"
        _ge(source, f"{p}.start_s", g.start_s, 0.0)
        _gt(source, f"{p}.duration_s", g.duration_s, 0.0)


def validate(scenario: Scenario, *, source: str) -> Scenario:
    """Check a scenario in full; raise :class:`ScenarioError` on the first problem.

    Types are re-checked first (so structs built with ``msgspec.structs.replace`` are safe),
    then every float must be finite, then the semantic rules (docs/model.md §2, §7, §9, §11).
    Returns the scenario with normalised types (ints in float fields as floats).
    """
    s = _retype(scenario, source)
    for field, value in _non_finite(s, ""):
        raise _fail(source, field, f"must be finite, got {_fmt(value)}")
    if not s.name.strip():
        raise _fail(source, "name", "must not be empty")
    _ge(source, "seed", s.seed, 0)
    _check_formation(s, source)
    _check_time(s, source)
    _check_vehicle(s, source)
    _check_controller(s, source)
    _check_sensors(s, source)
    _check_reference_and_initial(s, source)
    _check_wind(s, source)
    _check_faults(s, source)
    return s


# --------------------------------------------------------------------------------------------
# Derived scenarios


def _grid_formation(n_agents: int) -> tuple[list[Vec3], list[tuple[int, int]]]:
    """Leader in front; followers in rows of width ceil(sqrt(N)) behind it (-y), 5 m apart.

    Columns are centred on the leader's x. A partial last row takes the columns nearest the
    centre, so every follower has a UAV directly ahead of it in its column (or is in the first
    row). Each follower observes that UAV; the first row observes the leader: a tree.
    """
    width = math.ceil(math.sqrt(n_agents))
    centre = (width - 1) / 2
    column_x = [(c - centre) * GRID_SPACING_M for c in range(width)]
    by_centrality = sorted(range(width), key=lambda c: (abs(c - centre), c))
    offsets: list[Vec3] = [(0.0, 0.0, 0.0)]
    sensing: list[tuple[int, int]] = []
    ahead: dict[int, int] = {}  # column -> id of the last UAV placed in it
    remaining = n_agents - 1
    row = 1
    while remaining > 0:
        columns = sorted(by_centrality[: min(width, remaining)])
        for c in columns:
            uid = len(offsets) + 1
            offsets.append((column_x[c], -GRID_SPACING_M * row, 0.0))
            sensing.append((uid, ahead.get(c, 1)))
            ahead[c] = uid
        remaining -= len(columns)
        row += 1
    return offsets, sensing


def _generate(n_agents: int, base: Scenario, seed: int) -> Scenario:
    offsets, sensing = _grid_formation(n_agents) if n_agents >= 1 else ([], [])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    jitter = rng.uniform(-1.5, 1.5, size=(len(offsets), 2))
    sx, sy, sz = base.reference.start_m
    positions: list[Vec3] = [
        (sx - 3.0 + dx + float(jx), sy - 3.0 + dy + float(jy), sz + dz)
        for (dx, dy, dz), (jx, jy) in zip(offsets, jitter, strict=True)
    ]
    return msgspec.structs.replace(
        base,
        name=f"generated-{n_agents}",
        description=(
            f"{n_agents} UAVs on a {GRID_SPACING_M:g} m grid behind the leader, sensing tree "
            f"along the columns, seed {seed}; other settings from {base.name}"
        ),
        seed=seed,
        formation=msgspec.structs.replace(base.formation, offsets_m=offsets, sensing=sensing),
        initial=msgspec.structs.replace(base.initial, positions_m=positions),
    )


def generated_scenario(n_agents: int, *, base: Scenario, seed: int | None = None) -> Scenario:
    """A formation of ``n_agents`` UAVs with every other setting taken from ``base``.

    Layout: see :func:`_grid_formation`. Initial positions: reference start - (3, 3, 0) + d_i
    + a uniform perturbation of +-1.5 m in x and y (numpy Generator from SeedSequence(seed)),
    at the reference start's altitude. ``seed=None`` uses ``base.seed``; the result's seed is
    the one used. Deterministic for a given seed.
    """
    used_seed = base.seed if seed is None else seed
    source = f"generated-{n_agents} (from {base.name})"
    if n_agents < 1:
        raise _fail(source, "formation.offsets_m", f"needs at least 1 UAV, got {n_agents}")
    if used_seed < 0:
        raise _fail(source, "seed", f"must be >= 0, got {used_seed}")
    return validate(_generate(n_agents, base, used_seed), source=source)


def apply_overrides(
    scenario: Scenario,
    *,
    source: str,
    steps: int | None = None,
    seed: int | None = None,
    controller: str | None = None,
    agents: int | None = None,
    fields: Mapping[str, object] | None = None,
) -> Scenario:
    """Apply CLI-style overrides and re-validate; ``source`` names the scenario in errors.

    ``fields``: any other settings by dotted path (:func:`set_fields`), applied last.

    ``agents`` different from the scenario's N replaces the formation, its sensing graph and
    the initial positions by :func:`generated_scenario`'s (with the overridden seed); the
    other settings are kept.
    """
    s = scenario
    if seed is not None:
        s = msgspec.structs.replace(s, seed=seed)
    if agents is not None and agents != s.n_agents:
        if agents < 1:
            raise _fail(source, "agents (--agents)", f"needs at least 1 UAV, got {agents}")
        _ge(source, "seed", s.seed, 0)
        s = _generate(agents, s, s.seed)
    if steps is not None:
        s = msgspec.structs.replace(s, time=msgspec.structs.replace(s.time, steps=steps))
    if controller is not None:
        s = msgspec.structs.replace(
            s, controller=msgspec.structs.replace(s.controller, kind=controller)
        )
    if fields:
        return set_fields(s, fields, source=source)
    return validate(s, source=source)


def parse_value(text: str) -> object:
    """A command-line value: a TOML value if it parses as one (``0.3``, ``true``, ``[1, 2]``,
    ``{ agent = 3, at_s = 5.0 }``), else the text itself (``kalman``)."""
    try:
        return tomllib.loads(f"value = {text}")["value"]
    except tomllib.TOMLDecodeError:
        return text


def split_values(text: str) -> list[str]:
    """``0,0.1,[1, 2]`` -> ``["0", "0.1", "[1, 2]"]``: commas outside brackets and braces."""
    parts: list[str] = []
    depth = 0
    current = ""
    for ch in text:
        if ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        if ch == "," and depth == 0:
            parts.append(current.strip())
            current = ""
        else:
            current += ch
    parts.append(current.strip())
    return parts


def _set_path(data: Any, path: str, value: object, source: str) -> None:
    segments = [
        (m["name"], m["index"]) for m in _PATH_SEGMENT.finditer("." + path if path else path)
    ]
    if (
        not segments
        or "".join(f".{n}" if n is not None else f"[{i}]" for n, i in segments) != "." + path
    ):
        raise _fail(source, path or "<field>", "not a field path (e.g. faults.vision.loss_p)")
    node = data
    walked = ""
    for depth, (name, index) in enumerate(segments):
        last = depth == len(segments) - 1
        if name is not None:
            walked = _join(walked, name)
            if not isinstance(node, dict):
                raise _fail(source, walked, "not a table: cannot set a field inside it")
            if last:
                node[name] = value
            elif name not in node or node[name] is None:
                raise _fail(source, walked, _unknown_field_reason(walked.rpartition(".")[0], name))
            else:
                node = node[name]
        else:
            walked = f"{walked}[{index}]"
            if not isinstance(node, list) or int(index) >= len(node):
                raise _fail(source, walked, "no such list item")
            if last:
                node[int(index)] = value
            else:
                node = node[int(index)]


def set_fields(scenario: Scenario, fields: Mapping[str, object], *, source: str) -> Scenario:
    """Set fields by dotted path (``faults.vision.loss_p``, ``wind.components[0].kind``) and
    re-validate; an unknown path or a bad value raises :class:`ScenarioError` naming it."""
    data = msgspec.to_builtins(scenario, enc_hook=_numpy_scalar)
    for path, value in fields.items():
        _set_path(data, path, value, source)
    try:
        updated = msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise _from_validation_error(exc, source) from None
    return validate(updated, source=source)


def sensing_targets(scenario: Scenario) -> list[list[int]]:
    """For each UAV index (0-based), the sorted indices of the UAVs it observes."""
    targets: list[list[int]] = [[] for _ in range(scenario.n_agents)]
    for obs, tgt in scenario.formation.sensing:
        targets[obs - 1].append(tgt - 1)
    return [sorted(t) for t in targets]
