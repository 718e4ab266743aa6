"""JSON serialisation of the resolved configuration (the ``config.json`` of a recording).

:func:`to_json` writes every field, defaults included, in schema order, so the document says
everything a run used and its hash identifies the configuration; :func:`from_json` reads it
back validated (docs/architecture.md, "Configuration").
"""

from __future__ import annotations

import msgspec

from swarm.core.config.errors import ScenarioError, from_validation_error
from swarm.core.config.schema import Scenario
from swarm.core.config.validate import validate


def to_json(scenario: Scenario) -> bytes:
    """The resolved configuration as JSON (schema field order; every field, defaults included)."""
    return msgspec.json.encode(scenario)


def from_json(data: bytes, *, source: str) -> Scenario:
    """Inverse of :func:`to_json`, validated (e.g. the ``config.json`` of a recording)."""
    try:
        scenario = msgspec.json.decode(data, type=Scenario, strict=True)
    except msgspec.ValidationError as exc:
        raise from_validation_error(exc, source) from None
    except msgspec.DecodeError as exc:
        raise ScenarioError(source, "<json>", str(exc)) from None
    return validate(scenario, source=source)
