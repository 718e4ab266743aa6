"""Loading a controller by its ``kind``, and checking its parameters, before anything runs.

The four forms of ``[controller] kind`` (swarm/core/config/controller_ref.py,
docs/controllers.md "Loading"): a built-in (agents/builtin_controllers.py), an entry point of
the group :data:`ENTRY_POINT_GROUP` (``importlib.metadata``), ``module:attr`` (imported) and
``path/to/file.py:attr`` (executed as a module of its own). Each must name a
:class:`~agents.api.ControllerPlugin`. :func:`check_controller` loads it, checks
``[controller.params]`` against its declared structure and returns the scenario with the
parameters complete (defaults filled in) and a file path absolute; every problem is a
:class:`~swarm.core.config.ScenarioError` naming ``controller.kind`` or
``controller.params.NAME``. The agent processes load the same plugin again from the resolved
scenario (:func:`build_controller`).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import importlib
import importlib.metadata
import importlib.util
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import msgspec
import numpy as np

from agents.api import (
    Controller,
    ControllerPlugin,
    Estimator,
    EstimatorPlugin,
    EstimatorSetup,
    Setup,
)
from agents.builtin_controllers import BUILTINS
from agents.builtin_estimators import ESTIMATOR_BUILTINS
from agents.controllers import input_limits
from swarm.core import config as cfg
from swarm.core.frames import FloatArray

ENTRY_POINT_GROUP: Final = "uav_swarm_sil.controllers"
"""The entry-point group a pip-installed controller registers under."""
ESTIMATOR_ENTRY_POINT_GROUP: Final = "uav_swarm_sil.estimators"
"""The entry-point group a pip-installed neighbour estimator registers under."""


class PluginError(Exception):
    """A controller that cannot be loaded: ``str(e)`` says which and why."""


@dataclass(frozen=True)
class LoadedPlugin:
    plugin: ControllerPlugin
    origin: str
    """Where it came from: ``built-in``, ``entry point <dist>``, ``module m``, ``file p``."""


def _entry_points(group: str = "uav_swarm_sil.controllers") -> list[importlib.metadata.EntryPoint]:
    return list(importlib.metadata.entry_points(group=group))


def _attribute(module: Any, attr: str, where: str) -> Any:
    value = module
    for part in attr.split("."):
        try:
            value = getattr(value, part)
        except AttributeError:
            raise PluginError(f"{where} has no attribute {attr!r}") from None
    return value


_FILE_MODULES: dict[Path, Any] = {}


def _load_file(path: Path) -> Any:
    """Execute ``path`` as a module (once per process; its own name, so two files never
    collide and dataclasses and msgspec find it in ``sys.modules``)."""
    if path in _FILE_MODULES:
        return _FILE_MODULES[path]
    if not path.is_file():
        raise PluginError(f"no such file {str(path)!r}")
    digest = hashlib.sha256(str(path).encode()).hexdigest()[:12]
    name = f"_swarm_plugin_{re.sub(r'[^0-9A-Za-z_]', '_', path.stem)}_{digest}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise PluginError(f"cannot load {str(path)!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:
        del sys.modules[name]
        raise PluginError(f"{path} failed to import: {type(exc).__name__}: {exc}") from exc
    _FILE_MODULES[path] = module
    return module


def _import(module: str) -> Any:
    try:
        return importlib.import_module(module)
    except Exception as exc:
        raise PluginError(
            f"module {module!r} failed to import: {type(exc).__name__}: {exc}"
        ) from exc


def load_plugin(kind: str) -> LoadedPlugin:
    """The controller ``kind`` names; :class:`PluginError` saying why when it cannot be had."""
    plugin, origin = _load(
        kind, group=ENTRY_POINT_GROUP, builtins=BUILTINS, plugin_type=ControllerPlugin
    )
    return LoadedPlugin(plugin, origin)


def load_estimator(method: str) -> tuple[EstimatorPlugin, str]:
    """The estimator ``method`` names, and its origin; :class:`PluginError` otherwise."""
    plugin, origin = _load(
        method,
        group=ESTIMATOR_ENTRY_POINT_GROUP,
        builtins=ESTIMATOR_BUILTINS,
        plugin_type=EstimatorPlugin,
    )
    return plugin, origin


def _load(
    kind: str, *, group: str, builtins: Mapping[str, Any], plugin_type: type[Any]
) -> tuple[Any, str]:
    names = tuple(builtins)
    try:
        ref = cfg.parse_controller_ref(kind, names)
    except ValueError as exc:
        raise PluginError(str(exc)) from None
    if ref.form == "builtin":
        return builtins[ref.target], "built-in"
    if ref.form == "entry_point":
        points = _entry_points(group)
        found = [ep for ep in points if ep.name == ref.target]
        if not found:
            close = difflib.get_close_matches(
                ref.target, sorted({*names, *(ep.name for ep in points)}), n=1
            )
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise PluginError(
                f"no {plugin_type.__name__.removesuffix('Plugin').lower()} {ref.target!r}: not "
                f"a built-in ({', '.join(names)}) nor an installed entry point of {group!r}{hint}"
            )
        ep = found[0]
        try:
            obj = ep.load()
        except Exception as exc:
            raise PluginError(
                f"entry point {ref.target!r} ({ep.value}) failed to load: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        dist = ep.dist.name if ep.dist is not None else "?"
        origin = f"entry point {ep.value} ({dist})"
    elif ref.form == "module":
        obj = _attribute(_import(ref.target), ref.attr, f"module {ref.target!r}")
        origin = f"module {ref.target}"
    else:
        path = Path(ref.target)
        if not path.is_absolute():
            raise PluginError(f"file path {ref.target!r} is not absolute (validate resolves it)")
        obj = _attribute(_load_file(path), ref.attr, str(path))
        origin = f"file {path}"
    if not isinstance(obj, plugin_type):
        raise PluginError(
            f"{kind} is a {type(obj).__name__}, not an agents.api.{plugin_type.__name__} "
            "(docs/controllers.md)"
        )
    return obj, origin


def _param_names(params_type: type[Any]) -> list[str] | None:
    if isinstance(params_type, type) and issubclass(params_type, msgspec.Struct):
        return list(params_type.__struct_fields__)
    if dataclasses.is_dataclass(params_type):
        return [f.name for f in dataclasses.fields(params_type)]
    return None


_KIND: Final = {"controller": "kind", "estimator": "method"}
"""The field that names the plugin, per table."""

_AT_PATH = re.compile(r"^(?P<msg>.*?)(?: - at `\$(?P<path>[^`]*)`)?$", re.DOTALL)


def parse_params(
    plugin: ControllerPlugin | EstimatorPlugin,
    raw: Mapping[str, Any],
    *,
    source: str,
    table: str = "controller",
) -> Any:
    """``raw`` (``[<table>.params]``) as an instance of the plugin's structure;
    :class:`~swarm.core.config.ScenarioError` naming ``<table>.params.NAME`` otherwise."""
    names = _param_names(plugin.params)
    if names is None:
        raise cfg.ScenarioError(
            source,
            f"{table}.{_KIND[table]}",
            f"plugin {plugin.name!r}: params is {plugin.params!r}, not a msgspec.Struct or "
            "dataclass type",
        )
    for name in raw:
        if name not in names:
            close = difflib.get_close_matches(name, names, n=1)
            reason = (
                f"unknown parameter of {plugin.name!r}; did you mean `{close[0]}`?"
                if close
                else f"unknown parameter of {plugin.name!r}; parameters: "
                + (", ".join(names) or "none")
            )
            raise cfg.ScenarioError(source, f"{table}.params.{name}", reason)
    try:
        return msgspec.convert(dict(raw), plugin.params, strict=True)
    except msgspec.ValidationError as exc:
        m = _AT_PATH.match(str(exc))
        msg, path = (m["msg"], m["path"] or "") if m else (str(exc), "")
        field = f"{table}.params" + path if path else f"{table}.params"
        missing = re.match(r"^Object missing required field `(?P<name>[^`]*)`$", msg)
        if missing:
            field, msg = f"{table}.params.{missing['name']}", "required parameter is missing"
        reason = msg.replace("`", "")
        raise cfg.ScenarioError(source, field, reason[:1].lower() + reason[1:]) from None
    except Exception as exc:  # the structure's own __post_init__ checks
        raise cfg.ScenarioError(source, f"{table}.params", f"{type(exc).__name__}: {exc}") from None


def _complete(plugin: ControllerPlugin | EstimatorPlugin, params: Any) -> dict[str, Any]:
    """Every parameter of ``params``, defaults included, as builtins (field by field:
    msgspec.to_builtins of a dataclass that msgspec.convert made leaves out the defaults)."""
    names = _param_names(plugin.params) or []
    complete: dict[str, Any] = msgspec.to_builtins({n: getattr(params, n) for n in names})
    return complete


def check_controller(
    scenario: cfg.Scenario, *, source: str, base: Path | None = None
) -> cfg.Scenario:
    """Load the scenario's controller and neighbour estimator and check their parameters
    (before anything starts).

    Returns the scenario with a relative file path made absolute against ``base`` (default:
    the working directory) and, for a plugin, ``[controller.params]`` (``[estimator.params]``)
    complete: every parameter with its default filled in, so the recording's configuration
    says them all.
    """
    here = base or Path.cwd()
    c, e = scenario.controller, scenario.estimator
    try:
        kind = cfg.absolute_kind(c.kind, base=here)
        controller = load_plugin(kind).plugin
    except (ValueError, PluginError) as exc:
        raise cfg.ScenarioError(source, "controller.kind", str(exc)) from None
    try:
        method = cfg.absolute_kind(e.method, base=here, builtins=cfg.BUILTIN_ESTIMATORS)
        estimator, _origin = load_estimator(method)
    except (ValueError, PluginError) as exc:
        raise cfg.ScenarioError(source, "estimator.method", str(exc)) from None
    if controller.params is not cfg.ControllerConfig:
        params = parse_params(controller, c.params, source=source)
        c = msgspec.structs.replace(c, kind=kind, params=_complete(controller, params))
    elif kind != c.kind:
        c = msgspec.structs.replace(c, kind=kind)
    if estimator.params is not cfg.EstimatorConfig:
        params = parse_params(estimator, e.params, source=source, table="estimator")
        e = msgspec.structs.replace(e, method=method, params=_complete(estimator, params))
    elif method != e.method:
        e = msgspec.structs.replace(e, method=method)
    if c is scenario.controller and e is scenario.estimator:
        return scenario
    resolved = msgspec.structs.replace(scenario, controller=c, estimator=e)
    return cfg.validate(resolved, source=source)


def agent_rng(seed: int, agent: int) -> np.random.Generator:
    """The generator of agent ``agent`` (1-based), derived from the run seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1, agent)))


_OFFSETS: dict[int, tuple[object, FloatArray]] = {}
"""The formation's offsets as an array, by the identity of the scenario's list (kept with it, so
that the identity cannot be reused): every agent of a process reads the same (N, 3) array
instead of converting N tuples itself (O(N^2) for a process of N agents, issue 16)."""


def formation_offsets(scenario: cfg.Scenario) -> FloatArray:
    """``formation.offsets_m`` as a read-only (N, 3) array, converted once per process."""
    source = scenario.formation.offsets_m
    cached = _OFFSETS.get(id(source))
    if cached is not None and cached[0] is source:
        return cached[1]
    offsets = np.asarray(source, dtype=np.float64)
    offsets.setflags(write=False)
    if len(_OFFSETS) >= 8:  # a few scenarios per process at most (tests, sweeps): keep it small
        _OFFSETS.clear()
    _OFFSETS[id(source)] = (source, offsets)
    return offsets


def build_controller(scenario: cfg.Scenario, agent: int) -> tuple[Controller, str]:
    """Agent ``agent``'s controller, built and reset, and its name (docs/controllers.md
    "Lifecycle"); the scenario is one :func:`check_controller` accepted."""
    loaded = load_plugin(scenario.controller.kind)
    plugin = loaded.plugin
    if plugin.params is cfg.ControllerConfig:
        params: Any = scenario.controller
    else:
        params = parse_params(plugin, scenario.controller.params, source=scenario.name)
    setup = Setup(
        agent=agent,
        n_agents=scenario.n_agents,
        ts_s=scenario.time.ts_s,
        offsets_m=formation_offsets(scenario).copy(),  # the plugin's own, writable
        limits=input_limits(scenario.vehicle),
        rng=agent_rng(scenario.seed, agent),
    )
    controller = plugin.build(params, setup)
    controller.reset()
    return controller, plugin.name


def build_estimator(scenario: cfg.Scenario, agent: int) -> Estimator:
    """Agent ``agent``'s neighbour estimator, built and reset (the scenario is one
    :func:`check_controller` accepted)."""
    plugin, _origin = load_estimator(scenario.estimator.method)
    if plugin.params is cfg.EstimatorConfig:
        params: Any = scenario.estimator
    else:
        params = parse_params(
            plugin, scenario.estimator.params, source=scenario.name, table="estimator"
        )
    rng = np.random.default_rng(np.random.SeedSequence(scenario.seed, spawn_key=(4, agent)))
    estimator = plugin.build(params, EstimatorSetup(agent=agent, ts_s=scenario.time.ts_s, rng=rng))
    estimator.reset()
    return estimator


def available_controllers() -> list[tuple[str, str, ControllerPlugin | str]]:
    """(name, origin, plugin or the reason it does not load) of every built-in and every
    installed entry point, for ``swarm controllers``."""
    rows: list[tuple[str, str, ControllerPlugin | str]] = [
        (name, "built-in", plugin) for name, plugin in BUILTINS.items()
    ]
    for ep in sorted(_entry_points(), key=lambda e: e.name):
        try:
            loaded = load_plugin(ep.name)
        except PluginError as exc:
            rows.append((ep.name, f"entry point {ep.value}", str(exc)))
        else:
            rows.append((ep.name, loaded.origin, loaded.plugin))
    return rows


def available_estimators() -> list[tuple[str, str, EstimatorPlugin | str]]:
    """(name, origin, plugin or the reason it does not load) of every built-in estimator and
    every installed one (``uav_swarm_sil.estimators``), for ``swarm controllers``."""
    rows: list[tuple[str, str, EstimatorPlugin | str]] = [
        (name, "built-in", plugin) for name, plugin in ESTIMATOR_BUILTINS.items()
    ]
    for ep in sorted(_entry_points(ESTIMATOR_ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            plugin, origin = load_estimator(ep.name)
        except PluginError as exc:
            rows.append((ep.name, f"entry point {ep.value}", str(exc)))
        else:
            rows.append((ep.name, origin, plugin))
    return rows


def parameter_defaults(plugin: ControllerPlugin | EstimatorPlugin) -> list[tuple[str, str, str]]:
    """(name, type, default or 'required') of each parameter of a plugin."""
    if plugin.params is cfg.ControllerConfig:
        return [
            ("controller.dmpc", "table", "the scenario's"),
            ("controller.backstepping", "table", "the scenario's"),
        ]
    if plugin.params is cfg.EstimatorConfig:
        return [("estimator", "table", "the scenario's")]
    info = msgspec.inspect.type_info(plugin.params)
    fields = getattr(info, "fields", ())
    rows = []
    for f in fields:
        default = (
            "required"
            if f.required
            else repr(f.default if f.default is not msgspec.NODEFAULT else f.default_factory())
        )
        rows.append((f.name, _type_name(f.type), default))
    return rows


def _type_name(t: Any) -> str:
    return type(t).__name__.removesuffix("Type").lower()
