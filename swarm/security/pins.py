"""Pinned sessions: an open run's access control by zenoh session id (docs/security.md, "Open
runs: pinned sessions").

An open ``swarm run`` (``--no-secure``) has no certificates, but its launcher knows every
process it starts. It gives each one a zenoh session id (ZID) made for the run, written with
the agents each process speaks for to ``pins.json`` in the run's private directory (mode 0600,
the path on the command line, never the ids). The world's session - the router every message
of the run passes through - enforces the same grants as a secure run (swarm/security/acl.py),
its subjects these ids instead of certificate names: a session of any other id is sent nothing
and its publications on the run's keys are dropped inside zenoh, before any Python runs. zenoh
refuses a second session of an id already connected, so while a process is up nobody can take
its id. What this does not guarantee - the ids are secrets of the run's own machine, the links
unencrypted - is said in docs/security.md.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from swarm.security.roles import SINGLE_ROLES, agents_named, check_role

PINS = "pins.json"
ZID_HEX_DIGITS = 32
"""A zenoh session id: 16 bytes, written as 32 hex digits (the first one not 0, so that zenoh's
own printing of the id, without leading zeros, is the same string)."""
PINNED_SINGLE_ROLES = tuple(role for role in SINGLE_ROLES if role != "router")
"""The single roles of a launcher's run (no router: its processes connect to the world)."""


class PinError(ValueError):
    """A pins file that cannot be read, naming the file and the field."""


@dataclass(frozen=True)
class Pin:
    """One process of an open run: its session id and the agents it speaks for."""

    zid: str
    agents: tuple[int, ...] = ()


def new_zid() -> str:
    """A fresh session id (:data:`ZID_HEX_DIGITS` hex digits, the first not 0)."""
    digits = secrets.token_hex(ZID_HEX_DIGITS // 2)
    return secrets.choice("123456789abcdef") + digits[1:]


def _check_zid(zid: object) -> bool:
    return (
        isinstance(zid, str)
        and len(zid) == ZID_HEX_DIGITS
        and zid[0] != "0"
        and all(c in "0123456789abcdef" for c in zid)
    )


def make_pins(agent_groups: Mapping[str, Sequence[int]]) -> dict[str, Pin]:
    """A fresh id for the world, the recorder, the launcher and each agent process of
    ``agent_groups`` (role -> the agents it holds)."""
    pins = {role: Pin(new_zid()) for role in PINNED_SINGLE_ROLES}
    for role, agents in agent_groups.items():
        check_role(role)
        if not agents_named(role):
            raise PinError(f"{role!r} is not an agent role")
        pins[role] = Pin(new_zid(), tuple(agents))
    return pins


def write_pins(directory: Path, pins: Mapping[str, Pin]) -> Path:
    """``directory/pins.json``, readable by its owner only; its path."""
    path = directory / PINS
    text = json.dumps(
        {role: {"zid": pin.zid, "agents": list(pin.agents)} for role, pin in pins.items()},
        indent=1,
    )
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    return path


def read_pins(path: Path) -> dict[str, Pin]:
    """The pins of ``path``; :class:`PinError` naming the field that is wrong."""
    try:
        raw = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise PinError(f"{path}: not a pins file ({exc})") from None
    if not isinstance(raw, dict):
        raise PinError(f"{path}: not a pins file (a JSON object of role -> zid and agents)")
    pins: dict[str, Pin] = {}
    for role, entry in raw.items():
        where = f"{path}: {role!r}"
        try:
            check_role(str(role))
        except ValueError as exc:
            raise PinError(f"{where}: {exc}") from None
        if not isinstance(entry, dict) or set(entry) != {"zid", "agents"}:
            raise PinError(f"{where}: an object with exactly 'zid' and 'agents'")
        if not _check_zid(entry["zid"]):
            raise PinError(f"{where}.zid: {ZID_HEX_DIGITS} lower-case hex digits, not 0 first")
        agents = entry["agents"]
        if not isinstance(agents, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) and i >= 1 for i in agents
        ):
            raise PinError(f"{where}.agents: a list of agent ids (integers from 1)")
        if bool(agents) != bool(agents_named(str(role))):
            raise PinError(f"{where}.agents: agent roles speak for agents, others for none")
        pins[str(role)] = Pin(entry["zid"], tuple(agents))
    zids = [pin.zid for pin in pins.values()]
    if len(set(zids)) != len(zids):
        raise PinError(f"{path}: two roles share one zid")
    return pins


def zid_of(pins: Mapping[str, Pin], role: str) -> str:
    """``role``'s session id; :class:`PinError` if the pins have none for it."""
    pin = pins.get(role)
    if pin is None:
        raise PinError(f"no pin for role {role!r} (pins for: {', '.join(sorted(pins))})")
    return pin.zid


def roster_of(pins: Mapping[str, Pin]) -> dict[str, tuple[int, ...]]:
    """The agent roles of ``pins`` and the agents each speaks for (as a certificate roster)."""
    return {role: pin.agents for role, pin in pins.items() if pin.agents}
