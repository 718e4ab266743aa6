"""The scenario a command runs: loaded (a built-in, a TOML file or a resolved .json), with the
command line's overrides, fault shorthands and ``--set`` applied, validated; and the file its
run records into (docs/architecture.md, "Configuration")."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

from swarm.cli.console import fail
from swarm.core import config as cfg

if TYPE_CHECKING:
    from swarm.faults.options import FaultOptions


def load_scenario(scenario: str | None) -> cfg.Scenario:
    """A built-in, a TOML file, or a resolved .json from `swarm validate`, as written."""
    if scenario is not None and scenario.endswith(".json") and Path(scenario).is_file():
        return cfg.from_json(Path(scenario).read_bytes(), source=scenario)
    return cfg.load_scenario(scenario)


def recording_path(
    scenario: str | None,
    resolved: cfg.Scenario,
    *,
    out: Path | None,
    force: bool,
    mode: Literal["sim", "run"],
) -> Path:
    """Where this run records: ``--out``, or a default name that says what differs from the
    scenario file (swarm/run/outputs.py); never an existing file unless ``--force``."""
    from swarm.run.outputs import OutputExistsError, claim_output, default_recording

    path = out or default_recording(load_scenario(scenario), resolved, mode=mode)
    try:
        return claim_output(path, explicit=out is not None, force=force)
    except OutputExistsError as exc:
        raise fail(str(exc)) from None


def resolve_scenario(
    scenario: str | None,
    *,
    controller: str | None,
    seed: int | None,
    steps: int | None,
    agents: int | None,
    faults: FaultOptions | None = None,
    presets: list[str] | None = None,
    sets: list[str] | None = None,
) -> cfg.Scenario:
    """Load (a built-in, a TOML file, or a resolved .json from `swarm validate`), override and
    validate a scenario; exit 2 naming the field on any problem. ``faults``: a
    :class:`swarm.faults.options.FaultOptions` from the fault shorthands; ``presets``: the
    ``--preset NAME`` names (swarm/core/config/presets.py), applied before ``sets``, the
    ``--set KEY=VALUE`` assignments, so that a ``--set`` of the same field wins."""
    source = scenario or cfg.DEFAULT_SCENARIO
    try:
        loaded = load_scenario(scenario)
        resolved = cfg.apply_overrides(
            loaded, source=source, steps=steps, seed=seed, controller=controller, agents=agents
        )
        if faults is not None:
            from swarm.faults.options import fault_fields

            fields = fault_fields(faults, resolved, source=source)
            if fields:
                resolved = cfg.set_fields(resolved, fields, source=source)
        if presets:
            resolved = cfg.set_fields(
                resolved, cfg.preset_fields(presets, source=source), source=source
            )
        if sets:
            from swarm.faults.options import parse_assignment

            assignments = dict(parse_assignment(a, option="--set", source=source) for a in sets)
            resolved = cfg.set_fields(resolved, assignments, source=source)
        from agents.loading import check_controller

        return check_controller(resolved, source=source)
    except cfg.ScenarioError as exc:
        raise fail(str(exc)) from None
