"""The world's per-link rate caps (swarm/core/ingress.py, docs/admission.md "Floods"): which
keys, which caps, on which links, and the zenoh settings they become."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from swarm.core import keys
from swarm.core.ingress import (
    LOCAL_AGENT_KEY_CAP_HZ,
    WORLD_KEY_CAP_HZ,
    ingress_caps_hz,
    tcp_caps_hz,
)
from swarm.security.certs import RoleFiles
from swarm.transport.zenoh_bus import ZenohOptions


def test_the_worlds_own_keys_are_capped_and_no_agent_key_is() -> None:
    caps = ingress_caps_hz("r1", 3)
    for key in (keys.clock("r1"), keys.truth("r1"), keys.world_faults("r1")):
        assert caps[key] == WORLD_KEY_CAP_HZ
    for agent in (1, 2, 3):
        assert caps[keys.sensors("r1", agent)] == WORLD_KEY_CAP_HZ
        # real messages of an agent may come in a burst (a stalled link, a thawed process)
        for key in (keys.command, keys.plan, keys.telemetry, keys.agent_faults):
            assert key("r1", agent) not in caps
    assert keys.events("r1") not in caps  # several agents of a process may report at once
    assert len(caps) == 3 + 3
    assert all("*" not in key for key in caps)  # zenoh matches a rule by its key
    # a forgery a step apart still reaches the receivers, which count it
    assert WORLD_KEY_CAP_HZ >= 1000.0


def test_the_caps_become_zenoh_ingress_downsampling() -> None:
    caps = {"swarm/r/agent/1/cmd": 4000.0, "swarm/r/world/clock": 1000.0}
    config = ZenohOptions(mode="router", listen=("tcp/127.0.0.1:0",), ingress_caps_hz=caps)
    (rule_set,) = json.loads(config.to_config().get_json("downsampling"))
    assert rule_set["flows"] == ["ingress"] and rule_set["messages"] == ["put"]
    assert {r["key_expr"]: r["freq"] for r in rule_set["rules"]} == caps
    plain = ZenohOptions(mode="router", listen=("tcp/127.0.0.1:0",))
    assert json.loads(plain.to_config().get_json("downsampling")) == []


def test_the_started_agents_keys_are_capped_over_tcp_only() -> None:
    caps = tcp_caps_hz("r1", [1, 3])
    for agent in (1, 3):
        for key in (keys.command, keys.plan, keys.telemetry, keys.agent_faults):
            assert caps[key("r1", agent)] == LOCAL_AGENT_KEY_CAP_HZ
    assert not any("/agent/2/" in key for key in caps)  # an external agent comes over TCP
    assert keys.events("r1") not in caps and len(caps) == 2 * 4
    config = ZenohOptions(
        mode="router",
        listen=("tcp/127.0.0.1:0", "unixsock-stream//tmp/w.sock"),
        ingress_caps_hz={"swarm/r1/world/clock": 1000.0},
        tcp_caps_hz=caps,
    )
    every_link, tcp_links = json.loads(config.to_config().get_json("downsampling"))
    assert every_link["link_protocols"] is None  # every link
    assert tcp_links["link_protocols"] == ["tcp"] and tcp_links["flows"] == ["ingress"]
    assert {r["key_expr"]: r["freq"] for r in tcp_links["rules"]} == caps


def test_a_unix_socket_is_an_endpoint_of_plain_sessions_only() -> None:
    ZenohOptions(mode="client", connect=("unixsock-stream//tmp/w.sock",))
    with pytest.raises(ValueError, match="tls/HOST:PORT"):
        ZenohOptions(
            mode="client",
            connect=("unixsock-stream//tmp/w.sock",),
            tls=RoleFiles(ca=Path("ca"), cert=Path("c"), key=Path("k")),
        )
