"""JSON Schemas that Foxglove's JSON Schema reader accepts: its rules, and the form of a
schema that keeps them (docs/foxglove.md, "Reading a recording completely"; docs/decisions.md,
"Channel schemas in the form Foxglove's reader takes").

Foxglove turns a channel's JSON Schema into the field list that its panels browse and plot.
Its reader takes a subset of JSON Schema, and rejects the whole channel when the schema leaves
it; :func:`violations` applies these rules (R1-R5):

- R1: the root is an object schema: ``"type": "object"`` at the root itself (a root that is a
  bare ``{"$ref": ...}`` is rejected: the reader resolves no references).
- R2: every property has one ``type`` (a string) among ``boolean``, ``string``, ``number``,
  ``integer``, ``object``, ``array``; or, instead of a type, ``oneOf`` alternatives that each
  carry a numeric ``const`` (an integer enum, as in ``foxglove.Log``'s ``level``). So no
  ``$ref``, ``anyOf`` (nullable fields), list of types, or untyped ``enum``.
- R3: a ``string`` property has no ``contentEncoding`` but ``base64``.
- R4: an ``array`` property has ``items``, one schema (not ``false``, not a list) whose type is
  ``boolean``, ``string``, ``number``, ``integer`` or ``object``: no arrays of arrays, and no
  fixed-length tuple written with ``prefixItems``.
- R5: an ``object`` property or item obeys the same rules for its own properties.

:func:`foxglove_form` rewrites a msgspec-generated schema into that subset, staying *sound*:
every document valid against the original is valid against the form (a relaxation, never a
lie), so the recorded messages still validate against the schema in their file:

- references are inlined (the root becomes the object schema);
- a string ``enum`` gets ``"type": "string"``;
- a fixed-length tuple of one item schema (``Vec3``) becomes an array of that item with
  ``minItems`` = ``maxItems`` = its length;
- a map (``dict[str, float]``) is an object with ``"properties": {}`` (its values stay
  described by ``additionalProperties``);
- what no rule can express (a nullable field, an array of arrays such as ``Truth.states``) is
  left out of ``properties`` and ``required``, its object loses ``additionalProperties: false``
  and names it in ``description``: the field is still in every message (the Raw Messages panel
  shows it), it is just not typed for Foxglove.
"""

from __future__ import annotations

import copy
import json
from typing import Any, Final

__all__ = ["UNTYPED_NOTE", "foxglove_form", "foxglove_schema_bytes", "violations"]

Json = dict[str, Any]

_SCALARS: Final = frozenset({"boolean", "string", "number", "integer"})
_TYPES: Final = _SCALARS | {"object", "array"}
UNTYPED_NOTE: Final = "Not typed for Foxglove's reader (present in every message):"
"""Starts the sentence of an object's ``description`` that names the fields left untyped."""


# -- the rules ---------------------------------------------------------------------------------


def violations(schema: Any) -> list[str]:
    """Every break of the rules R1-R5 (module docstring) in ``schema``, as ``path: what``;
    empty when Foxglove's reader takes it."""
    if not isinstance(schema, dict) or schema.get("type") != "object":
        return ['<root>: not an object schema with "type": "object" (R1)']
    problems: list[str] = []
    _object(schema, "<root>", problems)
    return problems


def _object(schema: Json, path: str, problems: list[str]) -> None:
    properties = schema.get("properties", {})
    if not isinstance(properties, dict):
        problems.append(f"{path}: properties is not an object (R5)")
        return
    for name, prop in properties.items():
        _property(prop, f"{path}.{name}", problems)


def _property(prop: Any, path: str, problems: list[str]) -> None:
    if not isinstance(prop, dict):
        problems.append(f"{path}: not a schema (R2)")
        return
    if "oneOf" in prop and "type" not in prop:
        alternatives = prop["oneOf"]
        if not isinstance(alternatives, list) or not all(
            isinstance(a, dict) and isinstance(a.get("const"), int | float) for a in alternatives
        ):
            problems.append(f"{path}: oneOf whose alternatives are not numeric consts (R2)")
        return
    kind = prop.get("type")
    if not isinstance(kind, str) or kind not in _TYPES:
        problems.append(f"{path}: type {kind!r} is not one of {sorted(_TYPES)} (R2)")
        return
    if kind == "string" and prop.get("contentEncoding", "base64") != "base64":
        problems.append(f"{path}: contentEncoding {prop['contentEncoding']!r} (R3)")
    elif kind == "object":
        _object(prop, path, problems)
    elif kind == "array":
        items = prop.get("items")
        item_type = items.get("type") if isinstance(items, dict) else None
        if not isinstance(item_type, str) or item_type not in _TYPES - {"array"}:
            problems.append(f"{path}: items of type {item_type!r}, not a scalar or object (R4)")
        elif item_type == "object":
            _object(items, f"{path}[]", problems)  # type: ignore[arg-type]


# -- the form ----------------------------------------------------------------------------------


def foxglove_form(schema: Json, *, title: str | None = None) -> Json:
    """``schema`` (as msgspec generates it: a root ``$ref`` into ``$defs``) rewritten to keep
    the rules (module docstring); ``title`` replaces the root's title when given."""
    defs: Json = schema.get("$defs", {})
    root = _resolve(schema, defs)
    form = _rewrite_object(root, defs)
    if title is not None:
        form["title"] = title
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **form}


def foxglove_schema_bytes(schema: Json, *, title: str) -> bytes:
    """:func:`foxglove_form` as compact JSON text (what a channel's schema record holds)."""
    return json.dumps(foxglove_form(schema, title=title), separators=(",", ":")).encode()


def _resolve(node: Json, defs: Json) -> Json:
    """``node`` with a ``$ref`` into ``defs`` replaced by its target (siblings win)."""
    ref = node.get("$ref")
    if not isinstance(ref, str):
        return node
    target = defs[ref.removeprefix("#/$defs/")]
    rest = {k: v for k, v in node.items() if k not in ("$ref", "$defs")}
    return {**_resolve(target, defs), **rest}


def _rewrite_object(node: Json, defs: Json) -> Json:
    out = {k: copy.deepcopy(v) for k, v in node.items() if k not in ("properties", "$defs")}
    properties: Json = {}
    untyped: list[str] = []
    for name, prop in node.get("properties", {}).items():
        rewritten = _rewrite(prop, defs)
        if rewritten is None:
            untyped.append(name)
        else:
            properties[name] = rewritten
    out["type"] = "object"
    out["properties"] = properties
    if untyped:
        if "required" in out:
            out["required"] = [r for r in out["required"] if r not in untyped]
        out.pop("additionalProperties", None)  # the untyped fields are still there
        note = f"{UNTYPED_NOTE} {', '.join(untyped)}."
        out["description"] = f"{out['description']} {note}" if "description" in out else note
    return out


def _rewrite(node: Any, defs: Json) -> Json | None:
    """The Foxglove form of one property schema; None when no rule can express it."""
    if not isinstance(node, dict):
        return None
    node = _resolve(node, defs)
    kind = node.get("type")
    if kind is None and isinstance(node.get("enum"), list):
        if node["enum"] and all(isinstance(v, str) for v in node["enum"]):
            return {"type": "string", **copy.deepcopy(node)}
        return None
    if not isinstance(kind, str) or kind not in _TYPES:
        return None  # anyOf (nullable), a list of types, an untyped const
    if kind == "object":
        return _rewrite_object(node, defs)
    if kind != "array":
        scalar: Json = copy.deepcopy(node)
        return scalar
    return _rewrite_array(node, defs)


def _rewrite_array(node: Json, defs: Json) -> Json | None:
    rest = {k: copy.deepcopy(v) for k, v in node.items() if k not in ("items", "prefixItems")}
    prefix = node.get("prefixItems")
    if isinstance(prefix, list):
        items = [_rewrite(p, defs) for p in prefix]
        if not items or any(i is None or i != items[0] for i in items):
            return None  # a heterogeneous tuple: no one item type
        item = items[0]
        rest["minItems"] = rest["maxItems"] = len(prefix)
    else:
        item = _rewrite(node.get("items"), defs)
    if item is None or item.get("type") == "array":
        return None  # arrays of arrays (R4)
    return {**rest, "items": item}
