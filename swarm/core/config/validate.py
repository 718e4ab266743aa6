"""The semantic rules of a scenario, :func:`validate`: what msgspec's types cannot say.

Types are re-checked first (a struct built with ``msgspec.structs.replace`` is checked by no
one), then every float must be finite, then the rules of each table: the formation and its
sensing graph (``swarm/core/config/sensing.py``), time, the vehicle limits (docs/model.md
section 2, paper section III.B), the controllers' gains and the DMPC's weights and ACO
settings (paper Theorem 1, eqs. 11-12, Table 1; docs/model.md sections 6 and 7), sensors,
reference and initial state, wind, and faults (docs/faults.md). Every error is a
:class:`~swarm.core.config.errors.ScenarioError` naming the field (docs/architecture.md,
"Configuration").
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import msgspec
import numpy as np

from swarm.core.config.bounds import (
    check_each_ge,
    check_each_gt,
    check_ge,
    check_gt,
    check_within,
)
from swarm.core.config.controller_ref import (
    BUILTIN_CONTROLLERS,
    BUILTIN_ESTIMATORS,
    parse_controller_ref,
)
from swarm.core.config.errors import ScenarioError, from_validation_error
from swarm.core.config.faults import LINK_KINDS, LinkFaults
from swarm.core.config.paths import join_path
from swarm.core.config.schema import DrydenWind, GustWind, Scenario
from swarm.core.config.sensing import check_sensing


def _numpy_scalar(obj: Any) -> Any:
    # Overrides may come from numpy code (np.int64 steps); anything else is a real type error.
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"unsupported value of type {type(obj).__name__}: {obj!r}")


def to_builtins(scenario: Scenario) -> Any:
    """The scenario as dicts, lists and scalars (msgspec's builtins), numpy scalars as Python
    numbers; a value of any other foreign type raises ``TypeError`` naming it."""
    return msgspec.to_builtins(scenario, enc_hook=_numpy_scalar)


def _retype(scenario: Scenario, source: str) -> Scenario:
    """Re-check the types of a struct built in code (``msgspec.structs.replace`` checks none).

    Also normalises: ints in float fields become floats, lists in tuple fields tuples.
    """
    if not isinstance(scenario, Scenario):
        raise ScenarioError(
            source, "<scenario>", f"expected a Scenario, got {type(scenario).__name__}"
        )
    try:
        data = to_builtins(scenario)
    except TypeError as exc:
        raise ScenarioError(source, "<scenario>", str(exc)) from None
    try:
        return msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise from_validation_error(exc, source) from None


def _non_finite(obj: object, path: str) -> Iterator[tuple[str, float]]:
    if isinstance(obj, msgspec.Struct):
        for name in obj.__struct_fields__:
            yield from _non_finite(getattr(obj, name), join_path(path, name))
    elif isinstance(obj, dict):
        for key, item in obj.items():
            yield from _non_finite(item, join_path(path, str(key)))
    elif isinstance(obj, list | tuple):
        for i, item in enumerate(obj):
            yield from _non_finite(item, f"{path}[{i}]")
    elif isinstance(obj, float) and not math.isfinite(obj):
        yield path, obj


def _check_formation(s: Scenario, source: str) -> None:
    f = s.formation
    n = len(f.offsets_m)
    if n < 1:
        raise ScenarioError(
            source, "formation.offsets_m", "must list at least one UAV (the leader)"
        )
    if tuple(f.offsets_m[0]) != (0.0, 0.0, 0.0):
        raise ScenarioError(
            source,
            "formation.offsets_m[0]",
            f"the leader's offset d_1 must be (0.0, 0.0, 0.0), got {f.offsets_m[0]!r}",
        )
    if len(s.initial.positions_m) != n:
        raise ScenarioError(
            source,
            "initial.positions_m",
            f"must have one position per UAV ({n}, the length of formation.offsets_m), "
            f"got {len(s.initial.positions_m)}",
        )
    check_sensing(f.sensing, n, source)


def _check_time(s: Scenario, source: str) -> None:
    check_gt(source, "time.ts_s", s.time.ts_s, 0.0)
    check_ge(source, "time.steps", s.time.steps, 1)
    check_ge(source, "time.substeps", s.time.substeps, 1)


def _check_vehicle(s: Scenario, source: str) -> None:
    v = s.vehicle
    check_gt(source, "vehicle.v_min_mps", v.v_min_mps, 0.0)
    check_gt(source, "vehicle.v_max_mps", v.v_max_mps, v.v_min_mps, f"v_min_mps ({v.v_min_mps!r})")
    check_gt(source, "vehicle.gamma_max_rad", v.gamma_max_rad, 0.0)
    if not v.gamma_max_rad < math.pi / 2:
        raise ScenarioError(
            source, "vehicle.gamma_max_rad", f"must be < pi/2, got {v.gamma_max_rad!r}"
        )
    check_each_gt(source, "vehicle.a_max_mps2", v.a_max_mps2, 0.0)
    check_each_gt(source, "vehicle.da_max_mps2", v.da_max_mps2, 0.0)


def _check_controller(s: Scenario, source: str) -> None:
    try:
        parse_controller_ref(s.controller.kind)
    except ValueError as exc:
        raise ScenarioError(source, "controller.kind", str(exc)) from None
    if s.controller.params and s.controller.kind in BUILTIN_CONTROLLERS:
        raise ScenarioError(
            source,
            "controller.params",
            f"the built-in {s.controller.kind!r} takes no [controller.params]; its parameters "
            "are [controller.dmpc] and [controller.backstepping]",
        )
    b = s.controller.backstepping
    check_gt(source, "controller.backstepping.k1", b.k1, 0.0)
    check_gt(source, "controller.backstepping.k2", b.k2, 0.0)
    d = s.controller.dmpc
    p = "controller.dmpc"
    check_ge(source, f"{p}.horizon", d.horizon, 1)
    check_each_ge(source, f"{p}.p_diag", d.p_diag, 0.0)
    check_each_gt(source, f"{p}.p_diag", d.p_diag[:3], 0.0)
    check_each_ge(source, f"{p}.g_diag", d.g_diag, 0.0)
    check_each_gt(source, f"{p}.g_diag", d.g_diag[:3], 0.0)
    check_each_ge(source, f"{p}.q_diag", d.q_diag, 0.0)
    check_each_ge(source, f"{p}.r_diag", d.r_diag, 0.0)
    check_gt(source, f"{p}.gain_min", d.gain_min, 0.0)
    check_gt(source, f"{p}.gain_max", d.gain_max, d.gain_min, f"gain_min ({d.gain_min!r})")
    check_ge(source, f"{p}.gain_change_weight", d.gain_change_weight, 0.0)
    check_ge(source, f"{p}.ants", d.ants, 2)
    check_ge(source, f"{p}.archive", d.archive, 2)
    check_ge(source, f"{p}.iterations", d.iterations, 1)
    check_ge(source, f"{p}.initial", d.initial, d.archive)
    check_gt(source, f"{p}.q", d.q, 0.0)
    check_gt(source, f"{p}.xi", d.xi, 0.0)
    if s.controller.plan_use != "horizon" and not s.controller.communication:
        raise ScenarioError(
            source,
            "controller.plan_use",
            f"{s.controller.plan_use!r} needs plans: set controller.communication = true",
        )


def _check_estimator(s: Scenario, source: str) -> None:
    e = s.estimator
    try:
        parse_controller_ref(e.method, BUILTIN_ESTIMATORS)
    except ValueError as exc:
        raise ScenarioError(source, "estimator.method", str(exc)) from None
    if e.params and e.method in BUILTIN_ESTIMATORS:
        raise ScenarioError(
            source,
            "estimator.params",
            f"the built-in {e.method!r} takes no [estimator.params]; its parameters are the "
            "[estimator] table's own fields",
        )


def _check_sensors(s: Scenario, source: str) -> None:
    c = s.sensors
    check_each_ge(source, "sensors.vision_noise_std", c.vision_noise_std, 0.0)
    if c.fov_half_angle_rad is not None and not 0.0 < c.fov_half_angle_rad <= math.pi:
        raise ScenarioError(
            source,
            "sensors.fov_half_angle_rad",
            f"must be within (0, pi], got {c.fov_half_angle_rad!r}",
        )
    if c.max_range_m is not None:
        check_gt(source, "sensors.max_range_m", c.max_range_m, 0.0)
    check_ge(source, "sensors.nav_position_noise_std_m", c.nav_position_noise_std_m, 0.0)
    check_ge(source, "sensors.nav_velocity_noise_std_mps", c.nav_velocity_noise_std_mps, 0.0)
    check_ge(source, "sensors.nav_angle_noise_std_rad", c.nav_angle_noise_std_rad, 0.0)
    e = s.estimator
    check_gt(source, "estimator.kalman_accel_std_mps2", e.kalman_accel_std_mps2, 0.0)
    check_gt(source, "estimator.kalman_position_std_m", e.kalman_position_std_m, 0.0)
    check_gt(source, "estimator.lost_after_s", e.lost_after_s, 0.0)


def _check_reference_and_initial(s: Scenario, source: str) -> None:
    v, r, i = s.vehicle, s.reference, s.initial
    speeds = "v_min_mps, v_max_mps"
    check_within(source, "reference.speed_mps", r.speed_mps, v.v_min_mps, v.v_max_mps, speeds)
    if not abs(r.climb_rad) <= v.gamma_max_rad:
        raise ScenarioError(
            source,
            "reference.climb_rad",
            f"|climb| must be <= gamma_max_rad ({v.gamma_max_rad!r}), got {r.climb_rad!r}",
        )
    check_ge(source, "reference.turn_start_s", r.turn_start_s, 0.0)
    check_gt(source, "reference.radius_start_m", r.radius_start_m, 0.0)
    check_gt(source, "reference.radius_end_m", r.radius_end_m, 0.0)
    if i.speed_mps is not None:
        check_within(source, "initial.speed_mps", i.speed_mps, v.v_min_mps, v.v_max_mps, speeds)
    if not abs(i.gamma_rad) <= v.gamma_max_rad:
        raise ScenarioError(
            source,
            "initial.gamma_rad",
            f"|gamma| must be <= gamma_max_rad ({v.gamma_max_rad!r}), got {i.gamma_rad!r}",
        )


def _check_wind(s: Scenario, source: str) -> None:
    for k, w in enumerate(s.wind.components):
        p = f"wind.components[{k}]"
        if isinstance(w, DrydenWind):
            check_each_ge(source, f"{p}.sigma_mps", w.sigma_mps, 0.0)
            check_each_gt(source, f"{p}.length_m", w.length_m, 0.0)
            if w.airspeed_mps is not None:
                check_gt(source, f"{p}.airspeed_mps", w.airspeed_mps, 0.0)
        elif isinstance(w, GustWind):
            check_gt(source, f"{p}.duration_s", w.duration_s, 0.0)


def _check_link_faults(f: LinkFaults, path: str, source: str) -> None:
    for name in ("loss_p", "ge_r", "ge_h", "ge_k"):
        check_within(source, f"{path}.{name}", getattr(f, name), 0.0, 1.0, "0, 1")
    if f.loss == "gilbert_elliott" and f.loss_p > 0.0 and not f.ge_r > 0.0:
        raise ScenarioError(source, f"{path}.ge_r", "must be > 0 (with r = 0 a burst never ends)")
    check_ge(source, f"{path}.latency_s", f.latency_s, 0.0)
    check_ge(source, f"{path}.jitter_s", f.jitter_s, 0.0)


def _check_uav(source: str, field: str, uid: int | None, n: int) -> None:
    if uid is not None and not 1 <= uid <= n:
        raise ScenarioError(source, field, f"{uid} is not a UAV id (1..{n})")


def _check_window(source: str, path: str, start: float, end: float, start_name: str) -> None:
    check_ge(source, f"{path}.{start_name}", start, 0.0)
    if not end > start:
        raise ScenarioError(source, f"{path}.end_s", f"must be > {start_name} ({start}), got {end}")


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
            raise ScenarioError(
                source, f"{p}.target", "a command link goes from an agent to its own UAV"
            )
        if o.kind != "command" and o.source == o.target:
            raise ScenarioError(source, f"{p}.target", f"a {o.kind} link joins two different UAVs")
    for k, d in enumerate(f.link_down):
        p = f"faults.link_down[{k}]"
        _check_uav(source, f"{p}.source", d.source, n)
        _check_uav(source, f"{p}.target", d.target, n)
        _check_window(source, p, d.start_s, d.end_s, "start_s")
    for k, t in enumerate(f.topology):
        p = f"faults.topology[{k}]"
        check_within(source, f"{p}.at_s", t.at_s, 0.0, duration, "0, end of run")
        check_sensing(list(t.sensing), n, source, f"{p}.sensing")
    for k, c in enumerate(f.crash):
        p = f"faults.crash[{k}]"
        _check_uav(source, f"{p}.agent", c.agent, n)
        check_within(source, f"{p}.at_s", c.at_s, 0.0, duration, "0, end of run")
        if c.restart_s is not None and not c.restart_s > c.at_s:
            raise ScenarioError(
                source, f"{p}.restart_s", f"must be > at_s ({c.at_s}), got {c.restart_s}"
            )
    crashed = [c.agent for c in f.crash]
    if len(set(crashed)) != len(crashed):
        raise ScenarioError(source, "faults.crash", "at most one crash per agent")
    for k, z in enumerate(f.freeze):
        p = f"faults.freeze[{k}]"
        _check_uav(source, f"{p}.agent", z.agent, n)
        check_within(source, f"{p}.at_s", z.at_s, 0.0, duration, "0, end of run")
        check_gt(source, f"{p}.duration_s", z.duration_s, 0.0)
        if z.agent in crashed:
            raise ScenarioError(
                source, f"{p}.agent", f"agent {z.agent} also crashes: one process fault"
            )
    frozen = [z.agent for z in f.freeze]
    if len(set(frozen)) != len(frozen):
        raise ScenarioError(source, "faults.freeze", "at most one freeze per agent")
    for k, e in enumerate(f.sensor):
        p = f"faults.sensor[{k}]"
        _check_uav(source, f"{p}.agent", e.agent, n)
        _check_window(source, p, e.start_s, e.end_s, "start_s")
        if e.kind == "noise":
            check_each_ge(source, f"{p}.value", e.value, 0.0)
    for k, g in enumerate(f.gust):
        p = f"faults.gust[{k}]"
        check_ge(source, f"{p}.start_s", g.start_s, 0.0)
        check_gt(source, f"{p}.duration_s", g.duration_s, 0.0)


def validate(scenario: Scenario, *, source: str) -> Scenario:
    """Check a scenario in full; raise :class:`ScenarioError` on the first problem.

    Types are re-checked first (so structs built with ``msgspec.structs.replace`` are safe),
    then every float must be finite, then the semantic rules (docs/model.md sections 2, 7, 9).
    Returns the scenario with normalised types (ints in float fields as floats).
    """
    s = _retype(scenario, source)
    for field, value in _non_finite(s, ""):
        raise ScenarioError(source, field, f"must be finite, got {value!r}")
    if not s.name.strip():
        raise ScenarioError(source, "name", "must not be empty")
    check_ge(source, "seed", s.seed, 0)
    _check_formation(s, source)
    _check_time(s, source)
    _check_vehicle(s, source)
    _check_controller(s, source)
    _check_estimator(s, source)
    _check_sensors(s, source)
    _check_reference_and_initial(s, source)
    _check_wind(s, source)
    _check_faults(s, source)
    return s
