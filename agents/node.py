"""The agent process loop against a Bus: receive, estimate, solve, publish.

The subscription callback only validates and queues (it may run on a transport thread); the
work happens in :meth:`AgentNode.spin_once`, called by the in-process runner after each world
step or by the agent process's own loop. A malformed or out-of-order sensor bundle is rejected,
counted and reported as an event.
"""

from __future__ import annotations

import logging
import queue
import threading
from collections import deque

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

    def __init__(
        self, bus: Bus, *, run_id: str, scenario: Scenario, agent: int, inline: bool = False
    ) -> None:
        """``inline``: handle each message in the subscription callback itself (the zenoh
        runtime: one thread hand-off less per step); otherwise queue it for :meth:`spin_once`
        (the in-process runner, which must not react inside the world's publish)."""
        self.logic = AgentLogic(scenario, agent)
        self.agent = agent
        self.run_id = run_id
        self.name = f"agent/{agent}"
        self._communication = scenario.controller.communication
        self._pub = Publisher(bus, self.name)
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._inline = inline
        self._inline_lock = threading.Lock()
        self._last_step = -1
        self.rejected = 0
        self.processed = 0
        # The last few plans of each neighbour: a step-k solve uses the newest made before k,
        # whichever order plans and sensors arrive in.
        self._plans: dict[int, deque[Plan]] = {}
        self._subs = [bus.subscribe(keys.sensors(run_id, agent), self._on_message)]
        if self._communication:
            for target in self.logic.targets:
                self._subs.append(bus.subscribe(keys.plan(run_id, target), self._on_message))

    def _on_message(self, key: str, payload: bytes) -> None:
        if self._inline:
            with self._inline_lock:  # sensors and plans may arrive on different threads
                self._handle(key, payload)
        else:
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
        if key.endswith("/plan"):
            self._handle_plan(key, payload)
            return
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
        usable = {}
        for target, history in self._plans.items():
            earlier = [p for p in history if p.step < sensors.step]
            if earlier:
                usable[target] = earlier[-1]
        out = self.logic.step(sensors, usable)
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

    def _handle_plan(self, key: str, payload: bytes) -> None:
        try:
            plan = decode(payload, Plan)
        except MessageError as exc:
            self._reject(key, str(exc), step=self._last_step)
            return
        if plan.agent != keys.agent_of(key):
            self._reject(key, f"plan of agent {plan.agent} on another agent's key", step=plan.step)
            return
        history = self._plans.setdefault(plan.agent, deque(maxlen=3))
        if history and plan.step <= history[-1].step:
            self._reject(key, f"stale plan for step {plan.step}", step=plan.step)
            return
        history.append(plan)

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
        for sub in self._subs:
            sub.close()
