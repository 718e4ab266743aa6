"""The agent process loop against a Bus: receive, estimate, solve, publish.

The subscription callback only validates and queues (it may run on a transport thread); the
work happens in :meth:`AgentNode.spin_once`, called by the in-process runner after each world
step or by the agent process's own loop. Sensor bundles and plans are admitted by the rules of
docs/admission.md (swarm/core/admission.py); what fails them is rejected, counted per key and
reason and reported as events.
"""

from __future__ import annotations

import functools
import logging
import queue
import threading
from collections import deque

import msgspec
import numpy as np

from agents.agent import AgentLogic
from swarm.core import keys
from swarm.core.admission import (
    CONFLICT_KIND,
    PLAN_AHEAD_LOCKSTEP,
    PLAN_AHEAD_REALTIME,
    REANCHOR_BUNDLES,
    REJECTED_KIND,
    WORLD_PUBLISHER,
    Detail,
    RejectionBook,
    command_bound_mps2,
    detail_text,
    publisher_may_send,
)
from swarm.core.config import Scenario
from swarm.core.frames import FloatArray
from swarm.core.messages import (
    MAX_COUNT,
    Command,
    Event,
    Faults,
    Plan,
    Sensors,
    Telemetry,
    decode_or_none,
    encode,
    undecodable_reason,
)
from swarm.faults.inbound import InboundLinks
from swarm.faults.links import LinkTable
from swarm.faults.topology import sensing_at, targets_of
from swarm.transport.bus import Bus, Publisher

_log = logging.getLogger(__name__)

_HISTORY = 16
"""Steps of bundles acted on kept, to tell a late duplicate from a conflict."""

PLAN_WAIT_S = 0.2
"""How long a bundle waits for a neighbour's plan of the previous step (communication mode,
zenoh runtime): only a neighbour that crashed or froze makes it wait this long."""


def _vec3(a: FloatArray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


class AgentNode:
    """Agent ``agent`` (1-based) of run ``run_id``."""

    def __init__(
        self,
        bus: Bus,
        *,
        run_id: str,
        scenario: Scenario,
        agent: int,
        inline: bool = False,
        incarnation: int = 0,
        wait_for_plans: bool = True,
    ) -> None:
        """``inline``: handle each message in the subscription callback itself (the zenoh
        runtime: one thread hand-off less per step); otherwise queue it for :meth:`spin_once`
        (the in-process runner, which must not react inside the world's publish).
        ``incarnation``: 0, then 1, 2, ... for an agent restarted after a crash; its publisher
        name says it (``agent/3~1``), since its sequence numbers start again from 0.
        ``wait_for_plans`` (inline, communication mode): a bundle waits for the plans of the
        previous step it overtook (:meth:`_await_plans`); off in realtime, where a late plan is
        the network's latency and no bundle should wait for it."""
        self.logic = AgentLogic(scenario, agent)
        self.agent = agent
        self.run_id = run_id
        self.name = f"agent/{agent}" if incarnation == 0 else f"agent/{agent}~{incarnation}"
        self._communication = scenario.controller.communication
        self._pub = Publisher(bus, self.name)
        # The keys this agent publishes on, built once (they are the same every step).
        self._command_key = keys.command(run_id, agent)
        self._plan_key = keys.plan(run_id, agent)
        self._faults_key = keys.agent_faults(run_id, agent)
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._inline = inline
        self._inline_lock = threading.Condition()  # a lock; plans notify a bundle waiting
        self._wait_for_plans = inline and wait_for_plans and scenario.controller.communication
        self._handling = False  # a bundle is being handled (it may be waiting for plans)
        self._closing = False
        self._last_step = -1
        self._any_first_step = incarnation > 0
        """A restarted agent joins mid-run: its first bundle may be of any step of the run."""
        self._acted: dict[int, tuple[object, ...]] = {}
        """What the bundles of the last few steps acted on said (a second one: duplicate or
        conflict)."""
        self._chain = 0
        self._chain_next = -1
        """Bundles in a row outside the window with consecutive steps, and the next one's."""
        self._book = RejectionBook()
        self._bound_mps2 = command_bound_mps2(scenario.vehicle.a_max_mps2)
        self._plan_ahead = PLAN_AHEAD_LOCKSTEP if wait_for_plans else PLAN_AHEAD_REALTIME
        self._last_plans: dict[int, Plan] = {}
        """The newest plan admitted from each neighbour (before its link's faults)."""
        self.rejected = 0
        self.processed = 0
        self.controller_errors = 0
        # The last few plans of each neighbour: a step-k solve uses the newest made before k,
        # whichever order plans and sensors arrive in.
        self._plans: dict[int, deque[Plan]] = {}
        self._plan_arrived: dict[int, int] = {}
        """The step of the newest plan that reached this node from each neighbour (before its
        link's faults): who is expected to have sent one for the previous step."""
        self._links = InboundLinks(
            LinkTable(scenario.faults, seed=scenario.seed), agent=agent, ts_s=scenario.time.ts_s
        )
        self._scenario = scenario
        self._topology = bool(scenario.faults.topology)
        self._subs = [bus.subscribe(keys.sensors(run_id, agent), self._on_message)]
        if self._communication:
            # Every UAV this agent observes under any of the run's sensing graphs.
            heard = set(self.logic.targets)
            for change in scenario.faults.topology:
                heard |= set(targets_of([(o, t) for o, t in change.sensing], agent))
            for target in sorted(heard):
                self._subs.append(bus.subscribe(keys.plan(run_id, target), self._on_message))

    def _on_message(self, key: str, payload: bytes) -> None:
        if self._inline:
            with self._inline_lock:  # sensors and plans may arrive on different threads
                if self._closing:
                    return
                is_bundle = not key.endswith("/plan")
                if is_bundle:
                    self._handling = True
                try:
                    self._handle(key, payload)
                finally:
                    if is_bundle:
                        self._handling = False
                        self._inline_lock.notify_all()  # close() may wait for it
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
        sensors = decode_or_none(payload, Sensors)
        if sensors is None:
            why = functools.partial(undecodable_reason, payload, Sensors)
            self._reject(key, "undecodable", why, step=self._last_step)
            return
        if not self._admit_bundle(key, sensors):
            return
        if self._topology:  # the sensing graph of this step (swarm/faults/topology.py)
            self.logic.targets = targets_of(sensing_at(self._scenario, sensors.step), self.agent)
        if self._wait_for_plans:
            self._await_plans(sensors.step)
            if self._closing:
                return  # the node is being closed: nobody waits for this step any more
        if self._links.active:
            for plan in self._links.plans_due(sensors.t_s):
                self._store_plan(plan)
            vision = self._links.vision(sensors.vision, step=sensors.step, t_s=sensors.t_s)
            sensors = msgspec.structs.replace(sensors, vision=vision)
        usable = {}
        for target, history in self._plans.items():
            earlier = [p for p in history if p.step < sensors.step]
            if earlier:
                usable[target] = earlier[-1]
        out = self.logic.step(sensors, usable)
        self.processed += 1
        step = sensors.step
        result = out.result
        # The plan first: a neighbour that records the inputs applied (plan_use 'record')
        # then has it before the world, which waits for this command, sends the next bundle.
        if out.failure is not None:
            self._controller_error(out.failure, step=step, t_s=sensors.t_s)
        if self._communication:  # holding its input, the agent's plan is that input
            shared = result.plan_mps2 if result is not None else None
            inputs = shared if shared is not None else out.u_mps2[None, :]
            self._pub.send(
                self._plan_key,
                Plan(
                    publisher=self.name,
                    step=step,
                    seq=self._pub.next_seq(),
                    agent=self.agent,
                    inputs_mps2=[_vec3(u) for u in inputs],
                ),
            )
        command_seq = self._pub.next_seq()
        telemetry = Telemetry(
            publisher=self.name,
            step=step,
            seq=self._pub.next_seq(),
            agent=self.agent,
            controller=self.logic.controller_name,
            solve_ms=out.solve_ms,
            cost=float(result.cost) if result is not None else 0.0,
            gains=(
                np.asarray(result.gains).ravel().tolist()
                if result is not None and result.gains is not None
                else []
            ),
            error=tuple(out.error.tolist()),
            u_mps2=_vec3(out.u_mps2),
            neighbours_seen=out.neighbours_seen,
            values=(
                {name: float(v) for name, v in result.telemetry.items()}
                if result is not None
                else {}
            ),
        )
        # One message for the world and the recorder: the telemetry rides in the command, as
        # its raw JSON (docs/protocol.md, "Telemetry in the command").
        self._pub.send(
            self._command_key,
            Command(
                publisher=self.name,
                step=step,
                seq=command_seq,
                agent=self.agent,
                u_mps2=_vec3(out.u_mps2),
                telemetry=msgspec.Raw(encode(telemetry)),
            ),
        )
        if self.rejected:
            self._publish_rejections()
        impairments = self._links.take_impairments()
        if impairments:
            self._pub.send(
                self._faults_key,
                Faults(
                    publisher=self.name,
                    step=step,
                    seq=self._pub.next_seq(),
                    t_s=sensors.t_s,
                    impairments=impairments,
                ),
            )

    def _await_plans(self, step: int) -> None:
        """Wait (at most :data:`PLAN_WAIT_S`) for the plans of step ``step - 1`` still on their
        way from neighbours that sent one for ``step - 2``.

        Each plan goes out before its agent's command, so before the world can send this
        bundle; but zenoh hands each subscription its samples on a thread of its own, and the
        plan may be handed over a moment after the bundle. Waiting for it makes a lockstep run
        over zenoh the in-process run (tests/unit/test_input_record.py). A neighbour that crashed or
        froze costs one wait; after it, it is no longer expected.
        """

        def arrived() -> bool:
            return self._closing or all(
                self._plan_arrived.get(t, -1) != step - 2 for t in self.logic.targets
            )

        if not arrived() and not self._inline_lock.wait_for(arrived, PLAN_WAIT_S):
            _log.info("%s: step %d without a plan of step %d", self.name, step, step - 1)

    def _admit_bundle(self, key: str, sensors: Sensors) -> bool:
        """Whether to act on a sensor bundle (docs/admission.md, "An agent"): from the world,
        for this agent, the step after the last one acted on (the first: step 0, or any step of
        the run for a restarted agent). A step outside that window is rejected; after
        :data:`~swarm.core.admission.REANCHOR_BUNDLES` bundles in a row with consecutive steps
        there, it is adopted (one message never moves the agent's clock). A second, different
        bundle for a step acted on is a conflict."""
        step = sensors.step
        if sensors.publisher != WORLD_PUBLISHER:
            self._reject(key, "impostor", f"bundle from {sensors.publisher!r}", step=step)
            return False
        if sensors.agent != self.agent:
            self._reject(key, "mismatch", f"bundle for agent {sensors.agent}", step=step)
            return False
        last = self._last_step
        if last < 0 and self._any_first_step:
            within = step <= self._scenario.time.steps
        else:
            within = step == last + 1
        if not within:
            earlier = self._acted.get(step)
            if earlier is not None:
                same = earlier == (sensors.t_s, sensors.nav, sensors.vision, sensors.reference)
                reason = "duplicate" if same else "conflict"
                self._reject(key, reason, f"a second bundle for step {step}", step=step)
                return False
            if step == self._chain_next:
                self._chain += 1
            else:
                self._chain = 1
            self._chain_next = step + 1
            if self._chain < REANCHOR_BUNDLES:
                reason = "far_future" if step > last else "stale"
                self._reject(key, reason, f"bundle for step {step} after {last}", step=step)
                return False
            _log.warning("%s: steps continue at %d (last acted on: %d)", self.name, step, last)
        self._chain = 0
        self._chain_next = -1
        self._last_step = step
        self._acted[step] = (sensors.t_s, sensors.nav, sensors.vision, sensors.reference)
        self._acted.pop(step - _HISTORY, None)
        return True

    def _handle_plan(self, key: str, payload: bytes) -> None:
        plan = decode_or_none(payload, Plan)
        if plan is None:
            why = functools.partial(undecodable_reason, payload, Plan)
            self._reject(key, "undecodable", why, step=self._last_step)
            return
        if not self._admit_plan(key, plan):
            return
        self._plan_arrived[plan.agent] = max(plan.step, self._plan_arrived.get(plan.agent, -1))
        if self._links.active:
            self._links.plan_arrived(plan)
        else:
            self._store_plan(plan)
        if self._inline:
            self._inline_lock.notify_all()  # a bundle may be waiting for it (_await_plans)

    def _admit_plan(self, key: str, plan: Plan) -> bool:
        """Whether to take a neighbour's plan (docs/admission.md, "An agent"): from that
        neighbour, about itself, inputs within bounds, a step at most ``_plan_ahead`` beyond
        this agent's last bundle and newer than the neighbour's last plan; the same step again
        is a duplicate, or a conflict if it differs."""
        step = plan.step
        if not publisher_may_send(key, plan.publisher):
            self._reject(key, "impostor", f"plan from {plan.publisher!r}", step=step)
            return False
        if plan.agent != keys.agent_of(key):
            self._reject(key, "mismatch", f"plan of agent {plan.agent}", step=step)
            return False
        bx, by, bz = self._bound_mps2
        if any(abs(x) > bx or abs(y) > by or abs(z) > bz for x, y, z in plan.inputs_mps2):
            self._reject(key, "out_of_bounds", f"plan inputs beyond {self._bound_mps2}", step=step)
            return False
        if step > max(self._last_step, 0) + self._plan_ahead:
            self._reject(key, "far_future", f"plan for step {step}", step=step)
            return False
        last = self._last_plans.get(plan.agent)
        if last is not None and step <= last.step:
            if step < last.step:
                reason = "stale"
            elif (last.publisher, last.inputs_mps2) == (plan.publisher, plan.inputs_mps2):
                reason = "duplicate"
            else:
                reason = "conflict"
            self._reject(key, reason, f"plan for step {step} after {last.step}", step=step)
            return False
        self._last_plans[plan.agent] = plan
        return True

    def _store_plan(self, plan: Plan) -> None:
        self.logic.record_plan(plan)  # every plan that got through, older ones included
        history = self._plans.setdefault(plan.agent, deque(maxlen=3))
        if not history or plan.step > history[-1].step:  # a reordered older plan adds nothing
            history.append(plan)

    def _controller_error(self, failure: str, *, step: int, t_s: float) -> None:
        """The controller raised or returned what cannot be applied: say so, with the
        traceback; the command sent is the last one (docs/controllers.md "Failures")."""
        self.controller_errors += 1
        level = logging.ERROR if self.controller_errors == 1 else logging.DEBUG  # once in full
        _log.log(level, "%s: controller failed at step %d: %s", self.name, step, failure)
        self._pub.send(
            keys.events(self.run_id),
            Event(
                publisher=self.name,
                step=step,
                seq=self._pub.next_seq(),
                t_s=t_s,
                kind="controller_error",
                detail=f"agent {self.agent}, {self.logic.controller_name}: {failure}",
                source=f"agent/{self.agent}",
            ),
        )

    def _reject(self, key: str, reason: str, detail: Detail, *, step: int) -> None:
        """Count a rejection per key and reason; the first of each is an event at once (a
        conflict also a ``message_conflict`` event), later ones go out after the next bundle
        handled, one event with the running count (:meth:`_publish_rejections`)."""
        self.rejected += 1
        counted, count = self._book.note(key, reason)
        if count != 1:
            return
        self._book.published(counted, reason)
        text = detail_text(detail)
        _log.warning("%s rejected message on %s (%s): %s", self.name, key, reason, text)
        self._rejection_event(counted, reason, 1, text, step=step)
        if reason == "conflict":
            self._event(CONFLICT_KIND, f"agent {self.agent}: {text}", source=counted, step=step)

    def _rejection_event(
        self, key: str, reason: str, count: int, detail: str, *, step: int
    ) -> None:
        self._event(REJECTED_KIND, detail, source=key, step=step, reason=reason, count=count)

    def _event(
        self, kind: str, detail: str, *, source: str, step: int, reason: str = "", count: int = 0
    ) -> None:
        self._pub.send(
            keys.events(self.run_id),
            Event(
                publisher=self.name,
                step=min(max(step, 0), MAX_COUNT),
                seq=self._pub.next_seq(),
                t_s=0.0,
                kind=kind,
                detail=detail,
                source=source,
                reason=reason,
                count=count,
            ),
        )

    def _publish_rejections(self) -> None:
        """The running counts of the rejections since they were last published."""
        for key, reason, count in list(self._book.take_unpublished()):
            self._rejection_event(
                key, reason, count, f"{count} rejected ({reason})", step=self._last_step
            )

    def close(self) -> None:
        """Stop receiving, after the message being handled (if any) is fully answered: its
        command, telemetry and faults are published before the session may close. A bundle
        waiting for plans (:meth:`_await_plans`) gives up at once and publishes nothing."""
        with self._inline_lock:
            self._closing = True
            self._inline_lock.notify_all()
            # The handler releases the lock while it waits for plans: let it finish first.
            self._inline_lock.wait_for(lambda: not self._handling, timeout=PLAN_WAIT_S + 5.0)
            for sub in self._subs:
                sub.close()
