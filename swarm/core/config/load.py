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

import msgspec

from swarm.core.config.errors import ScenarioError, from_validation_error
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
        raise from_validation_error(exc, source) from None
    return validate(scenario, source=source)
