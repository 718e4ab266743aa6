"""Per-link rate caps on what enters the world's session: a flood is dropped inside zenoh,
before any Python runs (docs/admission.md, "Floods").

The world's session is the run's router: every message between processes enters it over one
link (zenoh calls it a face) per process. zenoh's ingress downsampling keeps, per link and per
key, at most one message every 1/cap seconds and drops the rest before routing, so a process
flooding one key is cut down to the cap while every other link keeps its own budget: a real
agent's command still arrives while a rogue floods the same key from its own connection.

Only the keys that the world alone publishes are capped (:func:`ingress_caps_hz`): nothing
legitimate ever enters the world's session on them, so a cap there cannot cost a real message.
"""

from __future__ import annotations

from typing import Final

from swarm.core import keys

WORLD_KEY_CAP_HZ: Final = 1000.0
"""The same for the world's own keys (clock, truth, faults, each agent's sensors): whatever
arrives on them over a link is a forgery, rejected by the receivers anyway; 1 ms apart, each
one still reaches them and is counted."""


def ingress_caps_hz(run_id: str, n_agents: int) -> dict[str, float]:
    """The cap of each key of the run (concrete keys: zenoh matches a rule by its key): the
    world's own keys, on which nothing legitimate enters the world's session.

    The agents' keys are not capped. The cap counts time at the receiver, and real messages
    may arrive in a burst: a link that stalls delivers several at once, and an agent that was
    frozen (a process fault, docs/faults.md) answers its backlog of bundles within
    microseconds with a cheap controller. A cap would take such a burst for a flood and drop
    the command the world is waiting for.
    """
    caps = {key: WORLD_KEY_CAP_HZ for key in (keys.clock(run_id), keys.truth(run_id))}
    caps[keys.world_faults(run_id)] = WORLD_KEY_CAP_HZ
    for agent in range(1, n_agents + 1):
        caps[keys.sensors(run_id, agent)] = WORLD_KEY_CAP_HZ
    return caps
