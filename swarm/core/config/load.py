"""Loading a scenario: the builtins shipped in ``swarm/scenarios/`` and TOML files.

A builtin is package data found with ``importlib.resources.files("swarm")``, so it loads from a
source tree, a wheel or a zip. TOML is parsed, converted to the schema by msgspec (types,
unknown and missing fields) and validated (``swarm/core/config/validate.py``); every problem is
a :class:`~swarm.core.config.errors.ScenarioError` naming the file and the field
(docs/architecture.md, "Configuration").
"""

from __future__ import annotations

import importlib.resources
import tomllib
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import msgspec

from swarm.core.config.errors import ScenarioError, from_validation_error
from swarm.core.config.overrides import set_fields
from swarm.core.config.schema import Scenario
from swarm.core.config.validate import validate

DEFAULT_SCENARIO = "paper-straight"
"""The builtin loaded when no scenario is named."""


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


EXTENDS_KEY = "extends"
"""A scenario file's top-level key naming the scenario it is a variant of."""
SET_KEY = "set"
"""A scenario file's table of dotted-path assignments applied after the merge (``--set``'s)."""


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
        return parse_scenario(_builtin_text(name_or_path), source=source)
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
    return parse_scenario(text, source=str(path), directory=path.parent)


def _builtin_text(name: str) -> str:
    return builtin_scenario_dir().joinpath(f"{name}.toml").read_text(encoding="utf-8")


def _toml(text: str, source: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(source, "<toml>", str(exc)) from None


def _merged(base: dict[str, Any], child: dict[str, Any]) -> dict[str, Any]:
    """``child`` over ``base``: tables merge key by key, any other value (a list too) replaces."""
    out = dict(base)
    for key, value in child.items():
        old = out.get(key)
        out[key] = (
            _merged(old, value) if isinstance(old, dict) and isinstance(value, dict) else value
        )
    return out


def _resolve_extends(
    data: dict[str, Any], source: str, directory: Path | None, chain: tuple[str, ...]
) -> tuple[dict[str, Any], dict[str, object]]:
    """The tables of ``data`` merged over those of the scenario it extends (recursively), and
    the ``[set]`` assignments of the chain, the base's first."""
    data = dict(data)
    parent = data.pop(EXTENDS_KEY, None)
    sets = data.pop(SET_KEY, {})
    if not isinstance(sets, dict):
        raise ScenarioError(source, SET_KEY, 'a table of "dotted.path" = value assignments')
    if parent is None:
        if sets:
            raise ScenarioError(source, SET_KEY, f"only in a scenario with {EXTENDS_KEY} = ...")
        return data, {}
    if not isinstance(parent, str):
        raise ScenarioError(source, EXTENDS_KEY, "a builtin scenario's name or a TOML file's path")
    if parent in builtin_scenarios():
        parent_source = f"swarm/scenarios/{parent}.toml"
        text, parent_dir = _builtin_text(parent), None
    else:
        if directory is None:
            raise ScenarioError(
                source, EXTENDS_KEY, f"{parent!r} is not a builtin; {_builtins_hint()}"
            )
        path = directory / parent
        if not path.is_file():
            raise ScenarioError(source, EXTENDS_KEY, f"no such file {path}; {_builtins_hint()}")
        parent_source, parent_dir = str(path), path.parent
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(source, EXTENDS_KEY, f"{path} cannot be read: {exc}") from None
    if parent_source in chain:
        cycle = " -> ".join((*chain, parent_source))
        raise ScenarioError(source, EXTENDS_KEY, f"a cycle: {cycle}")
    base, base_sets = _resolve_extends(
        _toml(text, parent_source), parent_source, parent_dir, (*chain, parent_source)
    )
    return _merged(base, data), {**base_sets, **sets}


def parse_scenario(text: str, *, source: str, directory: Path | None = None) -> Scenario:
    """Parse TOML text into a validated :class:`Scenario`; ``source`` names it in errors.

    A file with ``extends = "NAME"`` (a builtin's name, or a TOML file's path relative to
    ``directory``, the file's folder) is a variant of that scenario: its tables are merged over
    the base's (a table key by key, any other value replacing the base's), then its ``[set]``
    table's assignments are applied by dotted path, as ``--set`` applies them
    (``"initial.positions_m[7][1]" = -9.0``: one value of a list); docs/architecture.md,
    "Configuration".
    """
    data, sets = _resolve_extends(_toml(text, source), source, directory, (source,))
    try:
        scenario = msgspec.convert(data, Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise from_validation_error(exc, source) from None
    if sets:
        return set_fields(scenario, sets, source=source)
    return validate(scenario, source=source)
