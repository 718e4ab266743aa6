"""Dotted field paths of a scenario (``time.ts_s``, ``wind.components[0].kind``).

The one spelling every :class:`~swarm.core.config.errors.ScenarioError` uses for its field
(docs/architecture.md, "Configuration"), and the walk from a path to the schema types found
there, which the error messages use to name the valid fields or values.
"""

from __future__ import annotations

import re

import msgspec
import msgspec.inspect

from swarm.core.config.schema import Scenario

PATH_SEGMENT = re.compile(r"\.(?P<name>[^.\[]+)|\[(?P<index>\d+)\]")
"""One segment of a dotted path: ``.name`` (group ``name``) or ``[index]`` (group ``index``)."""


def join_path(path: str, name: str) -> str:
    """``path.name``, or ``name`` alone at the root (``path == ""``)."""
    return f"{path}.{name}" if path else name


def types_at(path: str) -> list[msgspec.inspect.Type]:
    """The schema types found at a dotted path of :class:`Scenario` (several under a union)."""
    current: list[msgspec.inspect.Type] = [msgspec.inspect.type_info(Scenario)]
    for m in PATH_SEGMENT.finditer("." + path if path and path[0] != "[" else path):
        expanded: list[msgspec.inspect.Type] = []
        for t in current:
            expanded.extend(t.types if isinstance(t, msgspec.inspect.UnionType) else [t])
        nxt: list[msgspec.inspect.Type] = []
        for t in expanded:
            if m["name"] is not None and isinstance(t, msgspec.inspect.StructType):
                nxt.extend(f.type for f in t.fields if f.name == m["name"])
                if t.tag_field == m["name"]:
                    nxt.append(msgspec.inspect.LiteralType(values=(t.tag,)))
            elif m["index"] is not None and isinstance(t, msgspec.inspect.ListType):
                nxt.append(t.item_type)
            elif m["index"] is not None and isinstance(t, msgspec.inspect.TupleType):
                i = int(m["index"])
                nxt.extend(t.item_types[i : i + 1])
        current = nxt
    return current
