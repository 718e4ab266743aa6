"""Key expressions, all under ``swarm/<run-id>/`` (docs/architecture.md, "Key expressions").

Keys are built here and nowhere else; :func:`message_type_for` maps a concrete key back to the
message type that travels on it (the recorder and the validating subscribers use it).
"""

from __future__ import annotations

import re
from typing import Final

from swarm.core.messages import (
    Clock,
    Command,
    Event,
    Faults,
    Message,
    Plan,
    Sensors,
    Telemetry,
    Truth,
)

ROOT = "swarm"
_RUN_ID = re.compile(r"[A-Za-z0-9_-]{1,64}")


def check_run_id(run_id: str) -> str:
    """Return ``run_id`` if it is a valid key chunk (letters, digits, '-', '_'), else raise."""
    if not _RUN_ID.fullmatch(run_id):
        raise ValueError(f"invalid run id {run_id!r}: use 1-64 letters, digits, '-' or '_'")
    return run_id


def run_prefix(run_id: str) -> str:
    return f"{ROOT}/{check_run_id(run_id)}"


def all_keys(run_id: str) -> str:
    """Key expression matching every message of a run: ``swarm/<run>/**``."""
    return f"{run_prefix(run_id)}/**"


def clock(run_id: str) -> str:
    return f"{run_prefix(run_id)}/world/clock"


def truth(run_id: str) -> str:
    return f"{run_prefix(run_id)}/world/truth"


def sensors(run_id: str, agent: int) -> str:
    return f"{run_prefix(run_id)}/agent/{agent}/sensors"


def command(run_id: str, agent: int) -> str:
    return f"{run_prefix(run_id)}/agent/{agent}/cmd"


def plan(run_id: str, agent: int) -> str:
    return f"{run_prefix(run_id)}/agent/{agent}/plan"


def telemetry(run_id: str, agent: int) -> str:
    return f"{run_prefix(run_id)}/agent/{agent}/telemetry"


def agent_faults(run_id: str, agent: int) -> str:
    """Impairments applied by agent ``agent``'s fault layer (its inbound links)."""
    return f"{run_prefix(run_id)}/agent/{agent}/faults"


def world_faults(run_id: str) -> str:
    """Impairments applied by the world (command links, sensor faults)."""
    return f"{run_prefix(run_id)}/world/faults"


def alive(run_id: str, agent: int) -> str:
    return f"{run_prefix(run_id)}/agent/{agent}/alive"


def agents_alive(run_id: str) -> str:
    """Key expression matching every agent's liveliness token."""
    return f"{run_prefix(run_id)}/agent/*/alive"


def recorder_alive(run_id: str) -> str:
    return f"{run_prefix(run_id)}/recorder/alive"


def world_alive(run_id: str) -> str:
    return f"{run_prefix(run_id)}/world/alive"


def commands(run_id: str) -> str:
    """Key expression matching every agent's command."""
    return f"{run_prefix(run_id)}/agent/*/cmd"


def events(run_id: str) -> str:
    return f"{run_prefix(run_id)}/events"


_SUFFIX_TYPES: dict[str, type[Message]] = {
    "world/clock": Clock,
    "world/truth": Truth,
    "sensors": Sensors,
    "cmd": Command,
    "plan": Plan,
    "telemetry": Telemetry,
    "events": Event,
    "world/faults": Faults,
    "faults": Faults,
}
KEY_CACHE_SIZE: Final = 16_384
"""The most keys whose parse is kept. The first met stay: a run's own keys come first (about
4,000 at N = 1,000), and keys met once the table is full - a flood of made-up ones - are parsed
each time without evicting them."""
_KEY_CACHE_MAX_CHARS: Final = 128
"""Longer keys are never kept (a real one is at most about 100 characters)."""
_KEY = re.compile(
    r"swarm/[A-Za-z0-9_-]{1,64}/"
    r"(world/clock|world/truth|world/faults|events"
    r"|agent/([0-9]{1,9})/(sensors|cmd|plan|telemetry|faults))"
)
_parsed: dict[str, tuple[type[Message], int | None] | None] = {}


def _parse(key: str) -> tuple[type[Message], int | None] | None:
    """(message type, agent id or None) of a concrete key of ours, or None: cached, since every
    received message asks (docs/admission.md, "Floods")."""
    if key in _parsed:
        return _parsed[key]
    m = _KEY.fullmatch(key)
    parsed = None
    if m is not None:
        agent = m.group(2)
        parsed = (_SUFFIX_TYPES[m.group(3) or m.group(1)], None if agent is None else int(agent))
    if len(_parsed) < KEY_CACHE_SIZE and len(key) <= _KEY_CACHE_MAX_CHARS:
        _parsed[key] = parsed
    return parsed


def message_type_for(key: str) -> type[Message] | None:
    """The message type carried on a concrete key, or None for a key that is not ours."""
    parsed = _parse(key)
    return None if parsed is None else parsed[0]


def agent_of(key: str) -> int | None:
    """The agent id in an ``agent/<i>/...`` key (at most 9 digits), else None."""
    parsed = _parse(key)
    return None if parsed is None else parsed[1]
