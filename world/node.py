"""The world process loop against a Bus (docs/architecture.md, "Roles and the bus" and "Time").

Per step k: publish every agent's sensors, the clock and the truth; collect the agents' step-k
commands; integrate to k+1. The node is written against
:class:`swarm.transport.bus.Bus` only, so the
in-process runner (``swarm sim``) and the zenoh world process drive the same code.

Commands arrive on any thread (zenoh callbacks). Each one is admitted by the rules of
docs/admission.md (swarm/core/admission.py): what fails them is rejected, counted per key and
reason and reported as events; a second, different command for a step already answered is a
conflict (the first is kept, the run ends degraded); the run goes on. Missing commands are
handled by the policy: hold the last applied input.
"""

from __future__ import annotations

import functools
import logging
import threading
import time

import msgspec
import numpy as np

from swarm.core import keys
from swarm.core.admission import (
    COMMANDS_LATE_KIND,
    COMMANDS_MISSING_KIND,
    CONFLICT_KIND,
    REALTIME_LATE_STEPS,
    REJECTED_KIND,
    Detail,
    LastPayloads,
    RejectionBook,
    command_bound_mps2,
    detail_text,
    publisher_may_send,
)
from swarm.core.config import Scenario
from swarm.core.messages import (
    Clock,
    Command,
    Event,
    Faults,
    Impairment,
    Truth,
    decode_or_none,
    undecodable_reason,
)
from swarm.faults.links import DelayLine, LinkTable
from swarm.faults.sensors import SensorFaultLayer
from swarm.faults.topology import change_steps, sensing_at
from swarm.transport.bus import Bus, Publisher
from world.simulation import WORLD, WorldModel

_log = logging.getLogger(__name__)

_HISTORY = 16
"""Steps of applied commands kept per agent, to tell a late duplicate from a conflict."""


class WorldNode:
    """Owns a :class:`WorldModel` and speaks for it on the bus."""

    def __init__(
        self, bus: Bus, *, run_id: str, scenario: Scenario, late_commands: bool = False
    ) -> None:
        self.model = WorldModel(scenario)
        self.run_id = run_id
        self.n_agents = scenario.n_agents
        self.late_commands = late_commands
        """Realtime mode: a command for an earlier step is applied when it arrives."""
        self._pub = Publisher(bus, WORLD)
        # The keys the world publishes on every step, built once.
        self._sensor_keys = {i: keys.sensors(run_id, i) for i in range(1, self.n_agents + 1)}
        self._clock_key = keys.clock(run_id)
        self._truth_key = keys.truth(run_id)
        self._cond = threading.Condition()
        self._commands: dict[int, np.ndarray] = {}
        """Inputs to apply at the next integration, by agent (after the command links)."""
        self._answered: set[int] = set()
        """Agents whose command for the current step arrived (the lockstep barrier)."""
        self._links = LinkTable(scenario.faults, seed=scenario.seed)
        self._in_flight: dict[int, DelayLine[np.ndarray]] = {}
        self._impairments: list[Impairment] = []
        self._sensor_faults = SensorFaultLayer(scenario.faults.sensor, seed=scenario.seed)
        self._topology_steps = change_steps(scenario)
        self._bound_mps2 = command_bound_mps2(scenario.vehicle.a_max_mps2)
        self._late_steps = REALTIME_LATE_STEPS if late_commands else 0
        self._accepted: dict[int, dict[int, tuple[str, tuple[float, float, float]]]] = {
            i: {} for i in range(1, self.n_agents + 1)
        }
        """Per agent, (publisher, input) of the command applied for each of the last
        :data:`_HISTORY` steps: a second, different one is a conflict."""
        self._last_steps = dict.fromkeys(range(1, self.n_agents + 1), -1)
        """Per agent, the step of the newest command applied."""
        self._book = RejectionBook()
        self.live: set[int] = set(range(1, self.n_agents + 1))
        """Agents whose commands the world waits for (the runtime removes crashed ones)."""
        self.rejected = 0
        self.late_by_agent = dict.fromkeys(range(1, self.n_agents + 1), 0)
        """Per agent, commands applied after the step they were made for (realtime)."""
        self.missing_by_agent = dict.fromkeys(range(1, self.n_agents + 1), 0)
        """Per agent, steps integrated while its command had not arrived (the UAV held)."""
        self._started: float | None = None
        self._last_payload = LastPayloads(max_keys=self.n_agents + 64)
        """The last payload on each command key (a byte-identical repeat is a duplicate)."""
        self._sub = bus.subscribe(keys.commands(run_id), self._on_command)

    # -- inbound --------------------------------------------------------------------------
    def _on_command(self, key: str, payload: bytes) -> None:
        """Admit one command (docs/admission.md, "The world"): its key, publisher and agent
        agree, its input is within bounds, its step is the one the world is at (realtime: at
        most :data:`~swarm.core.admission.REALTIME_LATE_STEPS` before it, and not older than
        one already applied); a second, different command for a step already answered is a
        conflict. Sequence numbers play no part. A payload equal, byte for byte, to the last
        one on its key is a duplicate before any decoding (a flood of one forged command costs a
        comparison each, docs/admission.md "Floods")."""
        if self._last_payload.repeat(key, payload):
            self._reject(key, "duplicate", "the last payload on its key again")
            return
        cmd = decode_or_none(payload, Command)
        if cmd is None:
            why = functools.partial(undecodable_reason, payload, Command)
            self._reject(key, "undecodable", why)
            return
        agent = keys.agent_of(key)
        u = cmd.u_mps2
        bound = self._bound_mps2
        with self._cond:
            step = self.model.step
            if agent is None or not 1 <= agent <= self.n_agents:
                reason, detail = "foreign_key", f"no agent {agent} in this run"
            elif agent != cmd.agent:
                reason, detail = "mismatch", f"command for agent {cmd.agent} on agent {agent}'s key"
            elif not publisher_may_send(key, cmd.publisher):
                reason, detail = "impostor", f"publisher {cmd.publisher!r} on agent {agent}'s key"
            elif abs(u[0]) > bound[0] or abs(u[1]) > bound[1] or abs(u[2]) > bound[2]:
                reason, detail = "out_of_bounds", f"input {list(u)} beyond {list(bound)} m/s^2"
            elif (earlier := self._accepted[agent].get(cmd.step)) is not None:
                if earlier == (cmd.publisher, u):
                    reason, detail = "duplicate", f"step {cmd.step} again from {cmd.publisher!r}"
                else:
                    reason = "conflict"
                    detail = (
                        f"step {cmd.step}: {cmd.publisher!r} sent {list(u)}, but {earlier[0]!r}'s "
                        f"{list(earlier[1])} was applied"
                    )
            elif cmd.step > step:
                reason, detail = "far_future", f"step {cmd.step} while the world is at {step}"
            elif cmd.step < step - self._late_steps or cmd.step < self._last_steps[agent]:
                reason, detail = "stale", f"step {cmd.step} while the world is at {step}"
            else:
                self._accepted[agent][cmd.step] = (cmd.publisher, u)
                self._last_steps[agent] = cmd.step
                if cmd.step < step:  # realtime: made for a step the world has left
                    self.late_by_agent[agent] += 1
                self._through_link(cmd)
                self._answered.add(cmd.agent)
                if self.live.issubset(self._answered):  # wake the barrier once, when complete
                    self._cond.notify_all()
                return
        self._reject(key, reason, detail)

    def _through_link(self, cmd: Command) -> None:
        """The command link agent -> UAV (under the lock): now, later (the delay line), or never
        (the UAV holds its input); see swarm/faults/links.py."""
        u = np.asarray(cmd.u_mps2, dtype=np.float64)
        if not self._links.any_impaired:
            self._commands[cmd.agent] = u
            return
        link = self._links.link("command", cmd.agent, cmd.agent)
        made_s = cmd.step * self.model.scenario.time.ts_s
        verdict = link.decide(made_s)
        action = verdict.reason if not verdict.delivered else "delayed"
        if not verdict.delivered or verdict.delay_s > 0.0:
            self._impairments.append(
                Impairment(
                    link="command",
                    source=cmd.agent,
                    target=cmd.agent,
                    made_step=cmd.step,
                    action=action,  # type: ignore[arg-type]
                    delay_s=verdict.delay_s,
                )
            )
        if not verdict.delivered:
            return
        line = self._in_flight.get(cmd.agent)
        if line is None:
            line = self._in_flight[cmd.agent] = DelayLine(reorder=link.reorder)
        line.push(u, made_s + verdict.delay_s)

    def _reject(self, key: str, reason: str, detail: Detail) -> None:
        """Count a rejection per key and reason; the first of each is an event at once (a
        conflict also a ``message_conflict`` event), later ones go out with the next step as
        one event carrying the running count (:meth:`_publish_rejections`)."""
        with self._cond:
            self.rejected += 1
            counted, count = self._book.note(key, reason)
            if count == 1:
                self._book.published(counted, reason)
        if count != 1:
            return
        text = detail_text(detail)
        _log.warning("rejected message on %s (%s): %s", key, reason, text)
        self._rejection_event(counted, reason, 1, text)
        if reason == "conflict":
            self.event(CONFLICT_KIND, text, source=counted)

    def _rejection_event(self, key: str, reason: str, count: int, detail: str) -> None:
        self.event(REJECTED_KIND, detail, source=key, reason=reason, count=count)

    def _publish_rejections(self) -> None:
        """The running counts of the rejections since they were last published."""
        with self._cond:
            pending = list(self._book.take_unpublished())
        for key, reason, count in pending:
            self._rejection_event(key, reason, count, f"{count} rejected ({reason})")

    @property
    def missing_commands(self) -> int:
        """Steps x agents integrated without a live agent's command, over the run."""
        with self._cond:
            return sum(self.missing_by_agent.values())

    def _publish_command_timing(self) -> None:
        """Per agent with any, the commands applied late and the steps without a command
        (:data:`~swarm.core.admission.COMMANDS_LATE_KIND`, ``COMMANDS_MISSING_KIND``)."""
        with self._cond:
            late, missing = dict(self.late_by_agent), dict(self.missing_by_agent)
        for agent in range(1, self.n_agents + 1):
            source = keys.command(self.run_id, agent)
            if late[agent]:
                n = late[agent]
                self.event(COMMANDS_LATE_KIND, f"{n} commands applied late", source=source, count=n)
            if missing[agent]:
                n = missing[agent]
                what = f"{n} steps without a command: the UAV held its input"
                self.event(COMMANDS_MISSING_KIND, what, source=source, count=n)

    # -- outbound -------------------------------------------------------------------------
    def event(
        self, kind: str, detail: str, *, source: str = "", reason: str = "", count: int = 0
    ) -> None:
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
                reason=reason,
                count=count,
            ),
        )

    def _publish_clock(self, state: str, stamp: float | None = None) -> None:
        """``stamp``: the monotonic time the step began (default now); ``wall_s`` counts from the
        beginning of the first step."""
        now = time.monotonic() if stamp is None else stamp
        if self._started is None:
            self._started = now
        self._pub.send(
            self._clock_key,
            Clock(
                publisher=WORLD,
                step=self.model.step,
                seq=self._pub.next_seq(),
                t_s=self.model.t_s,
                state=state,  # type: ignore[arg-type]
                wall_s=now - self._started,
            ),
        )

    def _publish_truth(self) -> None:
        m = self.model
        ref = m.reference.sample(m.t_s)
        self._pub.send(
            self._truth_key,
            Truth(
                publisher=WORLD,
                step=m.step,
                seq=self._pub.next_seq(),
                t_s=m.t_s,
                # Lists of Python floats (tolist: one call per array); JSON has no tuples.
                states=m.x.tolist(),
                inputs_mps2=m.u_applied.tolist(),  # type: ignore[arg-type]
                wind_mps=m.wind_now().tolist(),
                reference_pos_m=(float(ref.pos_m[0]), float(ref.pos_m[1]), float(ref.pos_m[2])),
                reference_state=(float(ref.state[0]), float(ref.state[1]), float(ref.state[2])),
            ),
        )

    def publish_step(self) -> None:
        """Announce the current step: each agent's sensors first (they are on the critical
        path of the step), then the clock and the truth."""
        began = time.monotonic()
        self._publish_rejections()
        if not self.late_commands:
            with self._cond:
                self._commands.clear()
                self._answered.clear()
        step = self.model.step
        if step in self._topology_steps:
            edges = sensing_at(self.model.scenario, step)
            self.model.set_sensing(edges)
            self.event("topology_changed", f"sensing graph now {edges}")
        for bundle in self.model.sensor_bundles():
            if self._sensor_faults.active:
                bundle, impairments = self._sensor_faults.apply(bundle)
                with self._cond:
                    self._impairments.extend(impairments)
            stamped = msgspec.structs.replace(bundle, seq=self._pub.next_seq())
            self._pub.send(self._sensor_keys[bundle.agent], stamped)
        self._publish_clock("running", stamp=began)
        self._publish_truth()

    def wait_for_commands(self, timeout_s: float) -> bool:
        """Block until every live agent has answered the current step, or the timeout.

        :meth:`set_live` wakes the wait, so a crashed agent does not hold the world up.
        """
        with self._cond:
            return self._cond.wait_for(lambda: self.live.issubset(self._answered), timeout_s)

    def set_live(self, agent: int, alive: bool) -> None:
        """Mark an agent alive or lost (from liveliness) and wake a waiting step."""
        with self._cond:
            if alive:
                self.live.add(agent)
            else:
                self.live.discard(agent)
            self._cond.notify_all()

    def advance(self) -> list[int]:
        """Integrate to the next step with the inputs that reached their UAVs; returns the live
        agents whose command did not arrive (policy: a UAV without a new input - missing, lost,
        still in flight on its link, or its agent gone - holds its last applied input)."""
        with self._cond:
            now_s = self.model.t_s
            for agent, line in self._in_flight.items():
                due = line.pop_due(now_s)
                if due:
                    self._commands[agent] = due[-1]  # the newest arrival wins
            u = self.model.u_applied.copy()
            missing = []
            for agent in range(1, self.n_agents + 1):
                cmd = self._commands.get(agent)
                if cmd is not None:
                    u[agent - 1] = cmd
                if agent not in self._answered and agent in self.live:
                    missing.append(agent)
                    self.missing_by_agent[agent] += 1
            step, t_s = self.model.step, self.model.t_s
            self.model.advance(u)
            for accepted in self._accepted.values():
                accepted.pop(step - _HISTORY, None)  # the window moves one step per advance
            self._commands.clear()
            self._answered.clear()
            impairments, self._impairments = self._impairments, []
        if impairments:
            self._pub.send(
                keys.world_faults(self.run_id),
                Faults(
                    publisher=WORLD,
                    step=step,
                    seq=self._pub.next_seq(),
                    t_s=t_s,
                    impairments=impairments,
                ),
            )
        return missing

    def finish(self, state: str = "done") -> None:
        """Publish the commands' timing, the final truth (step K), the last rejection counts and
        the end of the run."""
        self._publish_command_timing()
        self._publish_rejections()
        self._publish_truth()
        self._publish_clock(state)

    def close(self) -> None:
        self._sub.close()
