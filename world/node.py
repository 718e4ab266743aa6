"""The world process loop against a Bus (ARCHITECTURE.md: world, Time).

Per step k: publish the clock, the truth and every agent's sensors; collect the agents' step-k
commands; integrate to k+1. The node is written against :class:`swarm.bus.Bus` only, so the
in-process runner (``swarm sim``) and the zenoh world process drive the same code.

Commands arrive on any thread (zenoh callbacks). Each one is validated: a payload that does not
decode, a command whose agent does not match its key, an unknown agent, a step other than the
current one, or a repeat for a step already answered, is rejected, counted and reported as an
event; the run goes on. Missing commands are handled by the policy: hold the last applied input.
"""

from __future__ import annotations

import logging
import threading

import msgspec
import numpy as np

from swarm import keys
from swarm.bus import Bus, Publisher
from swarm.config import Scenario
from swarm.messages import Clock, Command, Event, MessageError, Truth, decode
from world.simulation import WORLD, WorldModel

_log = logging.getLogger(__name__)


class WorldNode:
    """Owns a :class:`WorldModel` and speaks for it on the bus."""

    def __init__(self, bus: Bus, *, run_id: str, scenario: Scenario) -> None:
        self.model = WorldModel(scenario)
        self.run_id = run_id
        self.n_agents = scenario.n_agents
        self._pub = Publisher(bus, WORLD)
        self._cond = threading.Condition()
        self._commands: dict[int, np.ndarray] = {}
        self.rejected = 0
        self.missing_commands = 0
        self._sub = bus.subscribe(keys.commands(run_id), self._on_command)

    # -- inbound --------------------------------------------------------------------------
    def _on_command(self, key: str, payload: bytes) -> None:
        try:
            cmd = decode(payload, Command)
        except MessageError as exc:
            self._reject(key, str(exc))
            return
        agent = keys.agent_of(key)
        with self._cond:
            step = self.model.step
            if agent != cmd.agent or not 1 <= cmd.agent <= self.n_agents:
                reason = f"command for agent {cmd.agent} on key of agent {agent}"
            elif cmd.step != step:
                reason = f"command for step {cmd.step} while the world is at step {step}"
            elif cmd.agent in self._commands:
                reason = f"second command from agent {cmd.agent} for step {step}"
            else:
                self._commands[cmd.agent] = np.asarray(cmd.u_mps2, dtype=np.float64)
                self._cond.notify_all()
                return
        self._reject(key, reason)

    def _reject(self, key: str, reason: str) -> None:
        self.rejected += 1
        _log.warning("rejected message on %s: %s", key, reason)
        self.event("rejected_message", reason, source=key)

    # -- outbound -------------------------------------------------------------------------
    def event(self, kind: str, detail: str, *, source: str = "") -> None:
        self._pub.send(
            keys.events(self.run_id),
            Event(
                publisher=WORLD,
                step=self.model.step,
                seq=self._pub.next_seq(),
                t_s=self.model.t_s,
                kind=kind,
                detail=detail,
                source=source,
            ),
        )

    def _publish_clock(self, state: str) -> None:
        self._pub.send(
            keys.clock(self.run_id),
            Clock(
                publisher=WORLD,
                step=self.model.step,
                seq=self._pub.next_seq(),
                t_s=self.model.t_s,
                state=state,  # type: ignore[arg-type]
            ),
        )

    def _publish_truth(self) -> None:
        m = self.model
        ref = m.reference.sample(m.t_s)
        self._pub.send(
            keys.truth(self.run_id),
            Truth(
                publisher=WORLD,
                step=m.step,
                seq=self._pub.next_seq(),
                t_s=m.t_s,
                states=[tuple(map(float, row)) for row in m.x],  # type: ignore[misc]
                inputs_mps2=[tuple(map(float, row)) for row in m.u_applied],  # type: ignore[misc]
                wind_mps=[tuple(map(float, row)) for row in m.wind_now()],  # type: ignore[misc]
                reference_pos_m=(float(ref.pos_m[0]), float(ref.pos_m[1]), float(ref.pos_m[2])),
                reference_state=(float(ref.state[0]), float(ref.state[1]), float(ref.state[2])),
            ),
        )

    def publish_step(self) -> None:
        """Announce the current step: clock, truth, then each agent's sensors."""
        with self._cond:
            self._commands.clear()
        self._publish_clock("running")
        self._publish_truth()
        for bundle in self.model.sensor_bundles():
            stamped = msgspec.structs.replace(bundle, seq=self._pub.next_seq())
            self._pub.send(keys.sensors(self.run_id, bundle.agent), stamped)

    def commands_complete(self, agents: set[int] | None = None) -> bool:
        """True when every agent in ``agents`` (default all) has answered the current step."""
        wanted = agents if agents is not None else set(range(1, self.n_agents + 1))
        with self._cond:
            return wanted.issubset(self._commands)

    def wait_for_commands(self, timeout_s: float, agents: set[int] | None = None) -> bool:
        """Block until :meth:`commands_complete` or the timeout; True if complete."""
        wanted = agents if agents is not None else set(range(1, self.n_agents + 1))
        with self._cond:
            return self._cond.wait_for(lambda: wanted.issubset(self._commands), timeout_s)

    def advance(self) -> None:
        """Integrate to the next step with the commands received (missing ones: hold last)."""
        with self._cond:
            u = self.model.u_applied.copy()
            for agent in range(1, self.n_agents + 1):
                cmd = self._commands.get(agent)
                if cmd is None:
                    self.missing_commands += 1
                else:
                    u[agent - 1] = cmd
            self.model.advance(u)
            self._commands.clear()

    def finish(self, state: str = "done") -> None:
        """Publish the final truth (step K) and the end of the run."""
        self._publish_truth()
        self._publish_clock(state)

    def close(self) -> None:
        self._sub.close()
