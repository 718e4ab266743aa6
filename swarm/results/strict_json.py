"""Strict JSON of the typed results (run summary, analysis report, comparison).

msgspec encodes the structures directly, in field order, and writes a value that is not finite
(an infinity, a NaN) as ``null``: what the ``--json`` output of ``swarm sim``, ``swarm run``,
``swarm analyze`` and ``swarm compare`` is made of is always JSON that a strict parser accepts
(docs/decisions.md, "Typed results").
"""

from __future__ import annotations

from typing import Any

import msgspec

__all__ = ["dumps", "to_builtins"]


def dumps(value: object) -> str:
    """``value`` (structures, lists, dicts, numbers, strings) as one line of strict JSON."""
    return msgspec.json.encode(value).decode()


def to_builtins(value: object) -> Any:
    """``value`` as dicts, lists and numbers, exactly what :func:`dumps` writes (non-finite
    floats as None)."""
    return msgspec.json.decode(msgspec.json.encode(value))
