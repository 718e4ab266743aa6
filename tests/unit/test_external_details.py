"""The connection details of an external agent (swarm/run/external.py, docs/protocol.md
"Connection details"), and the launcher refusing an agent it cannot leave out."""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
from conftest import scenario

from swarm.core.config.faults import Crash
from swarm.core.protocol import PROTOCOL_VERSION
from swarm.run.external import check_external_agents, connection_details, write_details
from swarm.run.launcher import RunOptions, run_distributed


def test_the_details_name_the_agents_keys_and_its_setup(tmp_path: Path) -> None:
    s = scenario("paper-straight", steps=10)
    details = connection_details(s, run_id="r1", endpoint="tcp/127.0.0.1:1", agent=4,
                                 time_mode="lockstep")  # fmt: skip
    assert details["protocol_version"] == PROTOCOL_VERSION
    assert details["keys"]["sensors"] == "swarm/r1/agent/4/sensors"
    assert details["keys"]["command"] == "swarm/r1/agent/4/cmd"
    assert details["keys"]["alive"] == "swarm/r1/agent/4/alive"
    assert details["keys"]["neighbour_plans"] == {"2": "swarm/r1/agent/2/plan",
                                                  "3": "swarm/r1/agent/3/plan"}  # fmt: skip
    assert details["setup"]["sensing_targets"] == [2, 3]  # paper-straight: 4 observes 2 and 3
    assert details["setup"]["offsets_m"][3] == [0.0, -10.0, 0.0]
    path = write_details(tmp_path, details)
    assert path.name == "external-agent-4.json" and '"run_id": "r1"' in path.read_text()


def test_an_agent_out_of_range_or_with_a_process_fault_is_refused(tmp_path: Path) -> None:
    s = scenario("paper-straight", steps=10)
    assert check_external_agents(s, (1, 4)) is None
    assert "(1..4)" in str(check_external_agents(s, (5,)))
    faults = msgspec.structs.replace(s.faults, crash=[Crash(agent=2, at_s=0.5)])
    crashed = msgspec.structs.replace(s, faults=faults)
    assert "agent 2 has a process fault" in str(check_external_agents(crashed, (2,)))
    with pytest.raises(ValueError, match=r"\(1\.\.4\)"):
        run_distributed(s, out=tmp_path / "r.mcap", options=RunOptions(external_agents=(7,)))
    assert not (tmp_path / "r.mcap").exists()  # refused before anything started
