"""What an agent written elsewhere needs to take UAV i's place (docs/protocol.md).

``swarm run --external-agent I`` starts every process but agent I's; the launcher then writes
these connection details as JSON (``external-agent-<i>.json`` in the run's directory) and the
command prints them: the protocol version, the world's endpoint, the run id, the agent's keys,
and the little of the scenario a controller needs (period, offsets, sensing neighbours,
bounds). The JSON is the contract; examples/external_agent.py reads it and nothing else of the
project.
"""

from __future__ import annotations

import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.protocol import PROTOCOL_VERSION
from swarm.faults.process import faulted_agents

EXTERNAL_STARTUP_TIMEOUT_S = 120.0
"""The default startup timeout of a run that waits for an external agent: a person reads the
printed details and starts it by hand (30 s, the default otherwise, is a machine's start)."""

EXAMPLE = "examples/external_agent.py"
"""The reference external agent, relative to the repository root (its hint's command line)."""


def external_role(agent: int) -> str:
    """How the supervisor and the startup report name an external agent."""
    return f"external-agent-{agent}"


def is_external_role(role: str) -> bool:
    """True for a role named by :func:`external_role`."""
    return role.startswith("external-agent-")


def check_external_agents(scenario: cfg.Scenario, agents: tuple[int, ...]) -> str | None:
    """Why ``agents`` cannot be external in ``scenario``, or None: an id outside 1..N, or an
    agent with a process fault (the launcher cannot kill, restart or freeze a process it did
    not start, docs/faults.md)."""
    n = scenario.n_agents
    for agent in agents:
        if not 1 <= agent <= n:
            return f"--external-agent: {agent} is not an agent of this run (1..{n})"
    faulted = sorted(faulted_agents(scenario) & set(agents))
    if faulted:
        return (
            f"--external-agent: agent {faulted[0]} has a process fault (kill, restart or freeze),"
            " which the launcher cannot carry out on a process it did not start"
        )
    return None


def connection_details(
    scenario: cfg.Scenario,
    *,
    run_id: str,
    endpoint: str,
    agent: int,
    time_mode: str,
    tls: dict[str, str] | None = None,
    zid: str | None = None,
) -> dict[str, Any]:
    """The JSON an external agent ``agent`` is given (docs/protocol.md, "Connection details");
    ``tls`` (a secure run): the paths of the run's CA and of the agent's certificate and key;
    ``zid`` (an open run's pinned sessions): the zenoh session id it must connect with."""
    targets = [t + 1 for t in cfg.sensing_targets(scenario)[agent - 1]]
    heard = set(targets)
    for change in scenario.faults.topology:
        heard |= {t for o, t in change.sensing if o == agent}
    vehicle = scenario.vehicle
    secure = {"tls": dict(tls)} if tls is not None else {}
    pinned = {"zid": zid} if zid is not None else {}
    return {
        **secure,
        **pinned,
        "protocol_version": PROTOCOL_VERSION,
        "endpoint": endpoint,
        "run_id": run_id,
        "agent": agent,
        "time_mode": time_mode,
        "keys": {
            "sensors": keys.sensors(run_id, agent),
            "command": keys.command(run_id, agent),
            "plan": keys.plan(run_id, agent),
            "telemetry": keys.telemetry(run_id, agent),
            "alive": keys.alive(run_id, agent),
            "events": keys.events(run_id),
            "clock": keys.clock(run_id),
            "world_alive": keys.world_alive(run_id),
            "neighbour_plans": {str(j): keys.plan(run_id, j) for j in sorted(heard)},
        },
        "setup": {
            "n_agents": scenario.n_agents,
            "steps": scenario.time.steps,
            "ts_s": scenario.time.ts_s,
            "offsets_m": [list(d) for d in scenario.formation.offsets_m],
            "formation_frame": scenario.formation.frame,
            "sensing_targets": targets,
            "a_max_mps2": list(vehicle.a_max_mps2),
            "da_max_mps2": list(vehicle.da_max_mps2),
            "lost_after_s": scenario.estimator.lost_after_s,
            "estimator": scenario.estimator.method,
            "communication": scenario.controller.communication,
            "controller": scenario.controller.kind,
            "controller_params": dict(scenario.controller.params),
        },
    }


def write_details(directory: Path, details: dict[str, Any]) -> Path:
    """Write ``details`` to ``<directory>/external-agent-<i>.json``, readable by its owner only
    (a pinned run's details hold the agent's session id, a secret of the run); returns its
    path."""
    path = directory / f"{external_role(int(details['agent']))}.json"
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(json.dumps(details, indent=2) + "\n")
    return path


def hint(details_path: Path) -> str:
    """The command line that starts the reference external agent on these details."""
    return shlex.join([Path(sys.executable).name, EXAMPLE, "--details", str(details_path)])
