"""Scenario configuration: the typed schema, loading, validation, overrides, generation, JSON.

A scenario is one frozen :class:`Scenario`; every field has a unit in its name. One concept per
module (docs/architecture.md, "Configuration"):

- ``schema``: the msgspec structs, :class:`Scenario` and its tables;
- ``faults``: the ``[faults]`` table's structs (docs/faults.md);
- ``controller_ref``: the four forms ``[controller] kind`` may take (built-in, plugin);
- ``paths``: dotted field paths (``formation.offsets_m[2]``) and the schema types at one;
- ``errors``: :class:`ScenarioError` and msgspec's validation errors turned into it;
- ``bounds``: the bound checks of one field; ``sensing``: the sensing graph's rules;
- ``validate``: :func:`validate`, the rules that are not about types;
- ``load``: builtin scenarios (``swarm/scenarios/*.toml``) and TOML files;
- ``serialise``: :func:`to_json` / :func:`from_json`;
- ``generate``: :func:`generated_scenario`, a formation of any size;
- ``overrides``: :func:`apply_overrides`, :func:`set_fields`, command-line values;
- ``presets``: named sets of assignments (``--preset delay-aware``), :func:`preset_fields`.

Every error is a :class:`ScenarioError` naming the source (file, builtin or generator), the
dotted path of the field (``time.ts_s``, ``formation.offsets_m[2]``) and a readable reason.
This package re-exports the public names, so ``from swarm.core import config as cfg`` and
``cfg.X`` reach all of them.
"""

from __future__ import annotations

from swarm.core.config.controller_ref import (
    BUILTIN_CONTROLLERS,
    BUILTIN_ESTIMATORS,
    ControllerRef,
    absolute_kind,
    parse_controller_ref,
)
from swarm.core.config.errors import ScenarioError
from swarm.core.config.faults import LINK_KINDS, FaultsConfig, LinkFaults, LinkKind
from swarm.core.config.generate import GRID_SPACING_M, generated_scenario
from swarm.core.config.load import (
    DEFAULT_SCENARIO,
    builtin_scenario_dir,
    builtin_scenarios,
    load_scenario,
    parse_scenario,
)
from swarm.core.config.overrides import apply_overrides, parse_value, set_fields, split_values
from swarm.core.config.presets import PRESETS, Preset, preset_fields
from swarm.core.config.schema import (
    BacksteppingConfig,
    ConstantWind,
    ControllerConfig,
    DmpcConfig,
    DrydenWind,
    EstimatorConfig,
    FormationConfig,
    GustWind,
    InitialConfig,
    PaperWind,
    ReferenceConfig,
    Scenario,
    SensorConfig,
    TimeConfig,
    Vec3,
    Vec6,
    VehicleConfig,
    WindComponent,
    WindConfig,
)
from swarm.core.config.sensing import sensing_targets
from swarm.core.config.serialise import from_json, to_json
from swarm.core.config.validate import validate

__all__ = [
    "BUILTIN_CONTROLLERS",
    "BUILTIN_ESTIMATORS",
    "DEFAULT_SCENARIO",
    "GRID_SPACING_M",
    "LINK_KINDS",
    "PRESETS",
    "BacksteppingConfig",
    "ConstantWind",
    "ControllerConfig",
    "ControllerRef",
    "DmpcConfig",
    "DrydenWind",
    "EstimatorConfig",
    "FaultsConfig",
    "FormationConfig",
    "GustWind",
    "InitialConfig",
    "LinkFaults",
    "LinkKind",
    "PaperWind",
    "Preset",
    "ReferenceConfig",
    "Scenario",
    "ScenarioError",
    "SensorConfig",
    "TimeConfig",
    "Vec3",
    "Vec6",
    "VehicleConfig",
    "WindComponent",
    "WindConfig",
    "absolute_kind",
    "apply_overrides",
    "builtin_scenario_dir",
    "builtin_scenarios",
    "from_json",
    "generated_scenario",
    "load_scenario",
    "parse_controller_ref",
    "parse_scenario",
    "parse_value",
    "preset_fields",
    "sensing_targets",
    "set_fields",
    "split_values",
    "to_json",
    "validate",
]
