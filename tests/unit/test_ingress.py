"""The world's per-link rate caps (swarm/core/ingress.py, docs/admission.md "Floods"): which
keys, which caps, and the zenoh settings they become."""

from __future__ import annotations

import json

from swarm.core import keys
from swarm.core.ingress import WORLD_KEY_CAP_HZ, ingress_caps_hz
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
