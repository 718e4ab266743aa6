"""The names of a secure run's roles: the common name (CN) of each certificate
(docs/security.md, "Roles").

``world``, ``recorder``, ``launcher`` and ``router`` are single processes; an agent process is
``agent-N`` (agent N alone) or ``agents-A-B`` (agents A to B, as swarm/run/launcher.py names a
process that packs several). Which agents a certificate speaks for is the roster's
(swarm/security/certs.py): the name only suggests it.
"""

from __future__ import annotations

import re

SINGLE_ROLES = ("world", "recorder", "launcher", "router")
_AGENT = re.compile(r"agent-([0-9]{1,5})")
_AGENTS = re.compile(r"agents-([0-9]{1,5})-([0-9]{1,5})")


def check_role(role: str) -> str:
    """Return ``role`` if it names a role, else raise ValueError saying which names exist."""
    if role in SINGLE_ROLES or agents_named(role):
        return role
    raise ValueError(
        f"unknown role {role!r}: one of {', '.join(SINGLE_ROLES)}, agent-N or agents-A-B "
        "(N, A <= B from 1)"
    )


def agents_named(role: str) -> tuple[int, ...]:
    """The agents an agent role's name covers (``agent-3``: 3; ``agents-1-4``: 1..4); () for
    any other name."""
    m = _AGENT.fullmatch(role)
    if m is not None:
        n = int(m.group(1))
        return (n,) if n >= 1 else ()
    m = _AGENTS.fullmatch(role)
    if m is not None:
        first, last = int(m.group(1)), int(m.group(2))
        return tuple(range(first, last + 1)) if 1 <= first <= last else ()
    return ()


def agent_role(agents: tuple[int, ...] | list[int]) -> str:
    """The role name of a process holding ``agents`` (the launcher's process names)."""
    if not agents:
        raise ValueError("an agent process holds at least one agent")
    return f"agent-{agents[0]}" if len(agents) == 1 else f"agents-{agents[0]}-{agents[-1]}"
