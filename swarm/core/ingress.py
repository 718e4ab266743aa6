"""Per-link rate caps on what enters the world's session: a flood is dropped inside zenoh,
before any Python runs (docs/admission.md, "Floods").

The world's session is the run's router: every message between processes enters it over one
link (zenoh calls it a face) per process. zenoh's ingress downsampling keeps, per link and per
key, at most one message every 1/cap seconds and drops the rest before routing, so a process
flooding one key is cut down to the cap while every other link keeps its own budget: a real
agent's command still arrives while a rogue floods the same key from its own connection.

Only keys on which nothing legitimate enters over the capped links are capped, so a cap cannot
cost a real message: the keys that the world alone publishes, from every link
(:func:`ingress_caps_hz`); and in an open run, the keys of the agents whose processes the
launcher started, from every TCP link (:func:`tcp_caps_hz`): those processes reach the world
over the run's unix socket, and only a process of someone else's (an external agent of its own
keys, a rogue) comes over TCP.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Final

from swarm.core import keys

WORLD_KEY_CAP_HZ: Final = 1000.0
"""The same for the world's own keys (clock, truth, faults, each agent's sensors): whatever
arrives on them over a link is a forgery, rejected by the receivers anyway; 1 ms apart, each
one still reaches them and is counted."""


LOCAL_AGENT_KEY_CAP_HZ: Final = 1000.0
"""What each TCP link may send on the keys of an agent that connects over the unix socket
(its command, plan, telemetry and faults): nothing legitimate; as for the world's own keys,
1 ms apart each one still reaches the receivers and is counted."""


def ingress_caps_hz(run_id: str, n_agents: int) -> dict[str, float]:
    """The cap of each key of the run (concrete keys: zenoh matches a rule by its key): the
    world's own keys, on which nothing legitimate enters the world's session.

    The agents' keys are not capped on every link. The cap counts time at the receiver, and
    real messages may arrive in a burst: a link that stalls delivers several at once, and an
    agent that was frozen (a process fault, docs/faults.md "Process faults") answers its
    backlog of bundles within microseconds with a cheap controller. A cap would take such a
    burst for a flood and drop the command the world is waiting for; :func:`tcp_caps_hz` caps
    them on the links where they cannot come from.
    """
    caps = {key: WORLD_KEY_CAP_HZ for key in (keys.clock(run_id), keys.truth(run_id))}
    caps[keys.world_faults(run_id)] = WORLD_KEY_CAP_HZ
    for agent in range(1, n_agents + 1):
        caps[keys.sensors(run_id, agent)] = WORLD_KEY_CAP_HZ
    return caps


def tcp_caps_hz(run_id: str, local_agents: Iterable[int]) -> dict[str, float]:
    """The cap of each key that the agents ``local_agents`` publish, for the TCP links only.

    These agents' processes connect over the run's unix socket (swarm/run/launcher.py), which
    zenoh's downsampling tells apart by its link protocol: their bursts (a thawed agent
    answering its backlog, docs/faults.md "Process faults") never meet the cap, while a flood
    of their keys over TCP is cut to :data:`LOCAL_AGENT_KEY_CAP_HZ` before any Python runs.
    An external agent's keys are not among them: its process connects over TCP
    (docs/protocol.md).
    """
    caps: dict[str, float] = {}
    for agent in local_agents:
        for key in (
            keys.command(run_id, agent),
            keys.plan(run_id, agent),
            keys.telemetry(run_id, agent),
            keys.agent_faults(run_id, agent),
        ):
            caps[key] = LOCAL_AGENT_KEY_CAP_HZ
    return caps
