"""Overrides: CLI-style changes to a scenario, each followed by a full re-validation.

:func:`apply_overrides` takes the named flags (``--steps``, ``--seed``, ``-c``, ``--agents``)
and any field by dotted path (``--set faults.vision.loss_p=0.3``, :func:`set_fields`); values
on the command line are TOML values (:func:`parse_value`), lists of them split on the commas
outside brackets (:func:`split_values`, the sweeps' grids). An unknown path or a bad value is a
:class:`~swarm.core.config.errors.ScenarioError` naming it (docs/architecture.md,
"Configuration").
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from typing import Any

import msgspec

from swarm.core.config.bounds import check_ge
from swarm.core.config.errors import ScenarioError, from_validation_error, unknown_field_reason
from swarm.core.config.generate import grid_scenario
from swarm.core.config.paths import PATH_SEGMENT, join_path
from swarm.core.config.schema import Scenario
from swarm.core.config.validate import to_builtins, validate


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
            raise ScenarioError(source, "agents (--agents)", f"needs at least 1 UAV, got {agents}")
        check_ge(source, "seed", s.seed, 0)
        s = grid_scenario(agents, s, s.seed)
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
        (m["name"], m["index"]) for m in PATH_SEGMENT.finditer("." + path if path else path)
    ]
    if (
        not segments
        or "".join(f".{n}" if n is not None else f"[{i}]" for n, i in segments) != "." + path
    ):
        raise ScenarioError(
            source, path or "<field>", "not a field path (e.g. faults.vision.loss_p)"
        )
    node = data
    walked = ""
    for depth, (name, index) in enumerate(segments):
        last = depth == len(segments) - 1
        if name is not None:
            walked = join_path(walked, name)
            if not isinstance(node, dict):
                raise ScenarioError(source, walked, "not a table: cannot set a field inside it")
            if last:
                node[name] = value
            elif name not in node or node[name] is None:
                raise ScenarioError(
                    source, walked, unknown_field_reason(walked.rpartition(".")[0], name)
                )
            else:
                node = node[name]
        else:
            walked = f"{walked}[{index}]"
            if not isinstance(node, list) or int(index) >= len(node):
                raise ScenarioError(source, walked, "no such list item")
            if last:
                node[int(index)] = value
            else:
                node = node[int(index)]


def _as_lists(data: Any) -> Any:
    """``data`` with every tuple a list (msgspec keeps a Vec3 a tuple), so that one item of
    any list can be set (``initial.positions_m[7][1]``)."""
    if isinstance(data, dict):
        return {k: _as_lists(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [_as_lists(v) for v in data]
    return data


def set_fields(scenario: Scenario, fields: Mapping[str, object], *, source: str) -> Scenario:
    """Set fields by dotted path (``faults.vision.loss_p``, ``wind.components[0].kind``) and
    re-validate; an unknown path or a bad value raises :class:`ScenarioError` naming it."""
    data = _as_lists(to_builtins(scenario))
    for path, value in fields.items():
        _set_path(data, path, value, source)
    try:
        updated = msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise from_validation_error(exc, source) from None
    return validate(updated, source=source)
