"""The access-control rule builder (swarm/security/acl.py, docs/security.md "What each role may
do"): each role's keys from the key layout, and zenoh's settings default deny."""

from __future__ import annotations

from typing import Any

import pytest

from swarm.core import keys
from swarm.security import acl

RUN = "r1"


def _matches(expr: str, key: str) -> bool:
    """zenoh's key-expression match for the forms the rules use (``*`` one chunk, ``**`` the
    rest)."""
    e, k = expr.split("/"), key.split("/")
    if e and e[-1] == "**":
        return len(k) >= len(e) - 1 and all(a in ("*", b) for a, b in zip(e[:-1], k, strict=False))
    return len(e) == len(k) and all(a in ("*", b) for a, b in zip(e, k, strict=True))


def _may(exprs: tuple[str, ...], key: str) -> bool:
    return any(_matches(e, key) for e in exprs)


def test_an_agent_publishes_only_its_own_keys() -> None:
    grant = acl.grants("agent-2", run=RUN)
    for own in (keys.command, keys.plan, keys.telemetry, keys.agent_faults):
        assert _may(grant.publish, own(RUN, 2))
        assert not _may(grant.publish, own(RUN, 1))
    for world_key in (keys.truth(RUN), keys.clock(RUN), keys.sensors(RUN, 2)):
        assert not _may(grant.publish, world_key)
    assert _may(grant.publish, keys.events(RUN))
    assert grant.tokens == (keys.alive(RUN, 2),)
    assert not _may(grant.publish, keys.command("other-run", 2))


def test_an_agent_subscribes_to_what_it_needs_only() -> None:
    grant = acl.grants("agent-2", run=RUN)
    assert _may(grant.subscribe, keys.sensors(RUN, 2))
    assert not _may(grant.subscribe, keys.sensors(RUN, 1))
    assert _may(grant.subscribe, keys.plan(RUN, 5))
    assert not _may(grant.subscribe, keys.truth(RUN))
    assert not _may(grant.subscribe, keys.command(RUN, 1))
    assert _may(grant.subscribe, keys.clock(RUN))  # the end (docs/protocol.md, "Keys")
    assert grant.watch == (keys.world_alive(RUN),)


def test_a_packed_process_speaks_for_its_agents_exactly() -> None:
    grant = acl.grants("agents-1-4", run=RUN, agents=(1, 2, 4))
    assert _may(grant.publish, keys.command(RUN, 4))
    assert not _may(grant.publish, keys.command(RUN, 3))
    assert set(grant.tokens) == {keys.alive(RUN, i) for i in (1, 2, 4)}


def test_only_the_world_publishes_truth_sensors_and_clock() -> None:
    world_keys = (keys.truth(RUN), keys.clock(RUN), keys.sensors(RUN, 3), keys.world_faults(RUN))
    for role in ("recorder", "launcher", "agent-3", "agents-1-8"):
        grant = acl.grants(role, run=RUN)
        assert not any(_may(grant.publish, k) for k in world_keys), role
    world = acl.grants("world", run=RUN)
    assert all(_may(world.publish, k) for k in world_keys)
    assert not _may(world.publish, keys.command(RUN, 1))


def test_the_recorder_publishes_nothing_and_hears_everything() -> None:
    grant = acl.grants("recorder", run=RUN)
    assert grant.publish == ()
    assert _may(grant.subscribe, keys.telemetry(RUN, 7))
    assert grant.tokens == (keys.recorder_alive(RUN),)


def _policy_rules(settings: dict[str, Any], role: str) -> list[dict[str, Any]]:
    (policy,) = [p for p in settings["policies"] if p["id"] == f"policy-{role}"]
    by_id = {r["id"]: r for r in settings["rules"]}
    return [by_id[i] for i in policy["rules"]]


def test_zenoh_settings_deny_by_default_and_name_every_role() -> None:
    settings = acl.access_control({"agents-1-3": (1, 3)}, run=RUN, n_agents=4)
    assert settings["enabled"] is True
    assert settings["default_permission"] == "deny"
    names = {n for s in settings["subjects"] for n in s["cert_common_names"]}
    # agents 2 and 4 are in no roster entry: a certificate each, across machines
    assert names == {"world", "recorder", "launcher", "router", "agents-1-3", "agent-2", "agent-4"}
    ids = [r["id"] for r in settings["rules"]]
    assert len(ids) == len(set(ids))
    assert all(r["permission"] == "allow" for r in settings["rules"])
    ingress_puts = [
        e
        for r in _policy_rules(settings, "agents-1-3")
        if "put" in r["messages"] and r["flows"] == ["ingress"]
        for e in r["key_exprs"]
    ]
    assert keys.command(RUN, 3) in ingress_puts
    assert keys.command(RUN, 2) not in ingress_puts


def test_a_publisher_is_told_of_every_subscriber_of_the_run() -> None:
    """A zenoh client sends a put only to subscribers it knows of: the world's ``agent/*/cmd``
    and the recorder's ``**`` must be declared to it, whole (a declaration passes only if its
    key expression lies within the rule's; with the agent's own keys only, a secure lockstep
    run waited out every step's timeout)."""
    rules = _policy_rules(acl.access_control({}, run=RUN, n_agents=2), "agent-2")
    told = [
        r for r in rules if r["messages"] == ["declare_subscriber"] and r["flows"] == ["egress"]
    ]
    assert [r["key_exprs"] for r in told] == [[keys.all_keys(RUN)]]
    recorder = _policy_rules(acl.access_control({}, run=RUN), "recorder")
    assert not [
        r for r in recorder if r["flows"] == ["egress"] and "declare_subscriber" in r["messages"]
    ]


def test_rules_for_any_run_use_a_wildcard_chunk() -> None:
    grant = acl.grants("agent-1")
    assert _may(grant.publish, keys.command("any-run", 1))
    assert not _may(grant.publish, keys.command("any-run", 2))


def test_an_unknown_role_gets_no_rules() -> None:
    with pytest.raises(ValueError, match="unknown role"):
        acl.grants("admin", run=RUN)


def test_pinned_sessions_are_the_subjects_of_an_open_run() -> None:
    """An open run's pins (swarm/security/pins.py): each role's subject is its session id, no
    certificate is named (so no TLS is needed), no router role, and an agent no pin names gets
    nothing - not even when ``n_agents`` counts it (a hand-started world given a pins file that
    leaves a process out admits no session for it)."""
    zids = {"world": "a" * 32, "recorder": "b" * 32, "launcher": "c" * 32, "agents-1-2": "d" * 32}
    settings = acl.access_control({"agents-1-2": (1, 2)}, run=RUN, n_agents=3, zids=zids)
    assert not acl.names_certificates(settings)
    assert settings["default_permission"] == "deny"
    assert {s["id"]: s["zids"] for s in settings["subjects"]} == {
        f"zid-{role}": [zid] for role, zid in zids.items()
    }
    assert {p["id"] for p in settings["policies"]} == {f"policy-{role}" for role in zids}
    every = {e for r in settings["rules"] for e in r["key_exprs"]}
    assert keys.command(RUN, 3) not in every  # agent 3: no pin, no grant
    pinned = _policy_rules(settings, "agents-1-2")
    puts = {
        e for r in pinned if r["flows"] == ["ingress"] and "put" in r["messages"]
        for e in r["key_exprs"]
    }  # fmt: skip
    assert puts == set(acl.grants("agents-1-2", run=RUN, agents=(1, 2)).publish)
    assert _policy_rules(settings, "recorder") == _policy_rules(
        acl.access_control({}, run=RUN), "recorder"
    )  # the same grants as a secure run's
    assert acl.names_certificates(acl.access_control({}, run=RUN))
