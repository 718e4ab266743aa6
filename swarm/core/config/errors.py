"""The one error of the configuration, :class:`ScenarioError`, and msgspec's errors turned into it.

Every error names the source (file, builtin or generator), the dotted path of the field
(``time.ts_s``, ``formation.offsets_m[2]``; spelled as in ``swarm/core/config/paths.py``) and
a readable reason; an unknown field gets the closest valid name or the list of valid ones, an
invalid literal the values allowed (docs/architecture.md, "Configuration").
"""

from __future__ import annotations

import difflib
import re

import msgspec
import msgspec.inspect

from swarm.core.config.paths import join_path, types_at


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


def unknown_field_reason(parent: str, name: str) -> str:
    """Why ``parent.name`` is refused: the closest valid field, or the list of valid ones."""
    structs = [t for t in types_at(parent) if isinstance(t, msgspec.inspect.StructType)]
    if len(structs) != 1:
        return "unknown field"
    valid = [f.name for f in structs[0].fields]
    close = difflib.get_close_matches(name, valid, n=1)
    if close:
        return f"unknown field; did you mean `{close[0]}`?"
    return "unknown field; valid fields: " + ", ".join(valid)


def _invalid_value_reason(path: str, value: str) -> str:
    allowed: list[str] = []
    for t in types_at(path):
        if isinstance(t, msgspec.inspect.LiteralType):
            allowed.extend(repr(v) for v in t.values)
    if not allowed:
        return f"invalid value {value}"
    return f"invalid value {value}; expected one of {', '.join(allowed)}"


def from_validation_error(exc: msgspec.ValidationError, source: str) -> ScenarioError:
    """Turn msgspec's "<message> - at `$.a.b[2]`" into a ScenarioError for field a.b[2]."""
    m = _AT_PATH.match(str(exc))
    msg, path = (m["msg"], m["path"] or "") if m else (str(exc), "")
    path = path.removeprefix(".")
    if unknown := _UNKNOWN_FIELD.match(msg):
        field = join_path(path, unknown["name"])
        return ScenarioError(source, field, unknown_field_reason(path, unknown["name"]))
    if missing := _MISSING_FIELD.match(msg):
        return ScenarioError(source, join_path(path, missing["name"]), "required field is missing")
    if invalid := _INVALID_VALUE.match(msg):
        reason = _invalid_value_reason(path, invalid["value"])
        return ScenarioError(source, path or "<scenario>", reason)
    reason = msg.replace("`", "")
    return ScenarioError(source, path or "<scenario>", reason[:1].lower() + reason[1:])
