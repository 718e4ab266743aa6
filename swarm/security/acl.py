"""Who may publish and subscribe to what in a secure run: zenoh's access control by certificate
common name (docs/security.md, "What each role may do"), written from the key layout of
swarm/core/keys.py (docs/architecture.md, "Key expressions").

:func:`grants` maps a role to its :class:`Grant` (pure); :func:`access_control` turns the grants
of a whole run into zenoh's ``access_control`` settings, default deny. zenoh checks them on the
node that receives - the world's session, the router every message of ``swarm run`` passes
through, or ``swarm router`` across machines - in both directions: what a role may send
(ingress) and what it may be sent (egress).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from swarm.core import keys
from swarm.security.roles import SINGLE_ROLES, agents_named, check_role

ANY_RUN = "*"
"""The run chunk of the rules when they hold for every run (``swarm router``, ``swarm world``
without a fixed run id)."""


@dataclass(frozen=True)
class Grant:
    """What one role may do, as key expressions."""

    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    tokens: tuple[str, ...] = ()
    """Liveliness tokens it may declare (its presence)."""
    watch: tuple[str, ...] = ()
    """Liveliness tokens it may watch (others' presence)."""


def _prefix(run: str) -> str:
    return f"{keys.ROOT}/{run}" if run == ANY_RUN else keys.run_prefix(run)


def _agent_grant(run: str, agents: Sequence[int]) -> Grant:
    """An agent process: its own keys only; its sensors, every agent's plan (its neighbours
    change with topology faults, swarm/faults/topology.py) and the world's presence."""
    p = _prefix(run)
    own = [
        f"{p}/agent/{i}/{what}" for i in agents for what in ("cmd", "plan", "telemetry", "faults")
    ]
    return Grant(
        publish=(*own, f"{p}/events"),
        subscribe=(
            *(f"{p}/agent/{i}/sensors" for i in agents),
            f"{p}/agent/*/plan",
            f"{p}/world/clock",  # the end of the run (docs/protocol.md, "Keys"); not secret
        ),
        tokens=tuple(f"{p}/agent/{i}/alive" for i in agents),
        watch=(f"{p}/world/alive",),
    )


def grants(role: str, *, run: str = ANY_RUN, agents: Sequence[int] | None = None) -> Grant:
    """What ``role`` may do in run ``run`` (ANY_RUN: in every run). ``agents``: those an agent
    role speaks for (default: those its name covers)."""
    check_role(role)
    p = _prefix(run)
    if role == "world":
        return Grant(
            publish=(
                f"{p}/world/clock",
                f"{p}/world/truth",
                f"{p}/world/faults",
                f"{p}/agent/*/sensors",
                f"{p}/events",
            ),
            subscribe=(f"{p}/agent/*/cmd", f"{p}/events"),
            tokens=(f"{p}/world/alive",),
            watch=(f"{p}/agent/*/alive", f"{p}/recorder/alive"),
        )
    if role == "recorder":
        return Grant(
            subscribe=(f"{p}/**",),
            tokens=(f"{p}/recorder/alive",),
            watch=(f"{p}/world/alive",),
        )
    if role == "launcher":
        return Grant(
            publish=(f"{p}/events",),
            subscribe=(f"{p}/world/clock", f"{p}/events"),
            watch=(f"{p}/world/alive", f"{p}/recorder/alive", f"{p}/agent/*/alive"),
        )
    if role == "router":  # a router relays everything of the swarm between machines
        every = (f"{p}/**",)
        return Grant(publish=every, subscribe=every, tokens=every, watch=every)
    return _agent_grant(run, tuple(agents) if agents is not None else agents_named(role))


def _rule(
    rule_id: str, messages: Sequence[str], flow: str, key_exprs: Sequence[str]
) -> dict[str, Any]:
    return {
        "id": rule_id,
        "messages": list(messages),
        "flows": [flow],
        "permission": "allow",
        "key_exprs": list(key_exprs),
    }


def _rules(role: str, grant: Grant, run_prefix: str) -> list[dict[str, Any]]:
    """zenoh's rules for one role. A publisher must also be told of the subscribers of its keys
    (egress declare_subscriber), a watcher be sent the tokens it watches (egress
    liveliness_token) and the replies to its history query.

    The subscribers a publisher is told of are all those of the run: a declaration passes only
    if its whole key expression lies within a rule's, and the world's ``agent/*/cmd`` or the
    recorder's ``**`` lie within no agent's own keys - without them a client sends nothing
    (zenoh drops a put that no subscriber it knows of wants). Knowing that someone subscribes
    is all it learns; what it may send is still ``put-in``."""
    kinds: list[tuple[str, Sequence[str], str, Sequence[str]]] = [
        ("put-in", ("put", "delete"), "ingress", grant.publish),
        (
            "subs-out",
            ("declare_subscriber",),
            "egress",
            (f"{run_prefix}/**",) if grant.publish else (),
        ),
        ("sub-in", ("declare_subscriber",), "ingress", grant.subscribe),
        ("put-out", ("put", "delete"), "egress", grant.subscribe),
        ("token-in", ("liveliness_token",), "ingress", grant.tokens),
        (
            "watch-in",
            ("declare_liveliness_subscriber", "liveliness_query"),
            "ingress",
            grant.watch,
        ),
        ("watch-out", ("liveliness_token", "reply"), "egress", grant.watch),
    ]
    return [
        _rule(f"{role}-{name}", messages, flow, key_exprs)
        for name, messages, flow, key_exprs in kinds
        if key_exprs
    ]


def access_control(
    roster: Mapping[str, Sequence[int]],
    *,
    run: str = ANY_RUN,
    n_agents: int | None = None,
    zids: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """zenoh's ``access_control`` settings for a run: the single roles, every agent role of
    ``roster`` (role -> its agents), and when ``n_agents`` is given, ``agent-N`` for every
    agent the roster does not name (a certificate issued per agent, across machines). Anything
    not granted is denied; a certificate of another CN gets nothing.

    ``zids`` (role -> zenoh session id): an open run's pinned sessions (swarm/security/pins.py).
    Each role's subject is then its session id instead of its certificate's name, and the roles
    are exactly those of ``zids`` (an agent role with its roster's agents): an agent no pin
    names gets nothing (``n_agents`` is not used), a session of any other id nothing at all."""
    if zids is not None:
        pinned = {role: grants(role, run=run, agents=roster.get(role)) for role in zids}
        return _settings(pinned, run, zids)
    roles: dict[str, Grant] = {role: grants(role, run=run) for role in SINGLE_ROLES}
    covered = {i for ids in roster.values() for i in ids}
    for role, ids in roster.items():
        roles[role] = grants(role, run=run, agents=ids)
    for i in range(1, (n_agents or 0) + 1):
        if i not in covered and f"agent-{i}" not in roles:
            roles[f"agent-{i}"] = grants(f"agent-{i}", run=run)
    return _settings(roles, run, None)


def _settings(
    roles: Mapping[str, Grant], run: str, zids: Mapping[str, str] | None
) -> dict[str, Any]:
    """zenoh's settings for ``roles``, each one's subject its certificate's name or its id."""
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, grant in roles.items():
        role_rules = _rules(role, grant, _prefix(run))
        rules.extend(role_rules)
        subject = _subject(role, zids)
        subjects.append(subject)
        policies.append(
            {
                "id": f"policy-{role}",
                "rules": [r["id"] for r in role_rules],
                "subjects": [subject["id"]],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _subject(role: str, zids: Mapping[str, str] | None) -> dict[str, Any]:
    """Who holds ``role``: its certificate's name, or its pinned session id."""
    if zids is None:
        return {"id": f"cn-{role}", "cert_common_names": [role]}
    return {"id": f"zid-{role}", "zids": [zids[role]]}


def names_certificates(settings: Mapping[str, Any]) -> bool:
    """Whether access control ``settings`` name certificates (they then need TLS)."""
    return any("cert_common_names" in s for s in settings.get("subjects", ()))
