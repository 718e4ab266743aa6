"""The agent process loop against a Bus: receive, estimate, solve, publish.

The subscription callback only validates and queues (it may run on a transport thread); the
work happens in :meth:`AgentNode.spin_once`, called by the in-process runner after each world
step or by the agent process's own loop. A malformed or out-of-order sensor bundle is rejected,
counted and reported as an event.
"""

from __future__ import annotations

import logging
import queue

from agents.agent import AgentLogic
from swarm import keys
from swarm.bus import Bus, Publisher
from swarm.config import Scenario
from swarm.frames import FloatArray
from swarm.messages import Command, Event, MessageError, Plan, Sensors, Telemetry, decode

_log = logging.getLogger(__name__)


def _vec3(a: FloatArray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


class AgentNode:
    """Agent ``agent`` (1-based) of run ``run_id``."""

    def __init__(self, bus: Bus, *, run_id: str, scenario: Scenario, agent: int) -> None:
        self.logic = AgentLogic(scenario, agent)
        self.agent = agent
        self.run_id = run_id
        self.name = f"agent/{agent}"
        self._communication = scenario.controller.communication
        self._pub = Publisher(bus, self.name)
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._last_step = -1
        self.rejected = 0
        self.processed = 0
        self._sub = bus.subscribe(keys.sensors(run_id, agent), self._on_sensors)

    def _on_sensors(self, key: str, payload: bytes) -> None:
        self._inbox.put((key, payload))

    def spin_once(self, timeout_s: float | None = None) -> int:
        """Handle every queued bundle (waiting up to ``timeout_s`` for the first); returns count."""
        handled = 0
        block = timeout_s is not None
        while True:
            try:
                key, payload = self._inbox.get(block=block, timeout=timeout_s)
            except queue.Empty:
                return handled
            block = False
            self._handle(key, payload)
            handled += 1

    def _handle(self, key: str, payload: bytes) -> None:
        try:
            sensors = decode(payload, Sensors)
        except MessageError as exc:
            self._reject(key, str(exc), step=self._last_step)
            return
        if sensors.agent != self.agent:
            self._reject(key, f"bundle for agent {sensors.agent}", step=sensors.step)
            return
        if sensors.step <= self._last_step:
            self._reject(key, f"stale bundle for step {sensors.step}", step=sensors.step)
            return
        self._last_step = sensors.step
        out = self.logic.step(sensors)
        self.processed += 1
        step = sensors.step
        self._pub.send(
            keys.command(self.run_id, self.agent),
            Command(
                publisher=self.name,
                step=step,
                seq=self._pub.next_seq(),
                agent=self.agent,
                u_mps2=_vec3(out.u_mps2),
            ),
        )
        result = out.result
        if self._communication and result is not None:
            self._pub.send(
                keys.plan(self.run_id, self.agent),
                Plan(
                    publisher=self.name,
                    step=step,
                    seq=self._pub.next_seq(),
                    agent=self.agent,
                    inputs_mps2=[_vec3(u) for u in result.plan_mps2],
                ),
            )
        self._pub.send(
            keys.telemetry(self.run_id, self.agent),
            Telemetry(
                publisher=self.name,
                step=step,
                seq=self._pub.next_seq(),
                agent=self.agent,
                controller=self.logic.controller.name,
                solve_ms=out.solve_ms,
                cost=result.cost if result is not None else 0.0,
                gains=[float(g) for g in result.gains.ravel()] if result is not None else [],
                error=tuple(float(e) for e in out.error),  # type: ignore[arg-type]
                u_mps2=_vec3(out.u_mps2),
                neighbours_seen=out.neighbours_seen,
            ),
        )

    def _reject(self, key: str, reason: str, *, step: int) -> None:
        self.rejected += 1
        _log.warning("%s rejected message on %s: %s", self.name, key, reason)
        self._pub.send(
            keys.events(self.run_id),
            Event(
                publisher=self.name,
                step=max(step, 0),
                seq=self._pub.next_seq(),
                t_s=0.0,
                kind="rejected_message",
                detail=reason,
                source=key,
            ),
        )

    def close(self) -> None:
        self._sub.close()
