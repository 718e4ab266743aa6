"""An agent's inbound links through their faults: vision j -> i and plan j -> i.

A link fault (docs/decisions.md, "Faults are transforms") maps a message to itself (now), to a later
delivery, or to nothing. Measurements keep their own time stamp, so the estimator knows the age
of what it receives (agents/estimation.py predicts stale neighbours forward).

Time: a message is due at (the simulated time it was made) + delay and is handed over with the
first bundle at or after that time - a vision measurement delayed by 0.2 s at Ts = 0.1 s arrives
two bundles later, whatever the scheduling, so faulted lockstep runs replay exactly. In realtime
the simulated clock runs at the wall clock times the speed, so at speed 1 the delay is a real one
(quantised to the bundles that carry it).
"""

from __future__ import annotations

from swarm.core.messages import Impairment, Plan, VisionMeasurement
from swarm.faults.links import DelayLine, LinkTable


class InboundLinks:
    """The fault layer in front of agent ``agent``'s estimator and plan store."""

    def __init__(self, table: LinkTable, *, agent: int, ts_s: float) -> None:
        self._table = table
        self.agent = agent
        self._ts_s = ts_s
        self._vision: dict[int, DelayLine[VisionMeasurement]] = {}
        self._plans: dict[int, DelayLine[Plan]] = {}
        self._pending: list[Impairment] = []

    @property
    def active(self) -> bool:
        """False when no inbound link of this run is impaired (the layer is then a no-op)."""
        return self._table.any_impaired

    def vision(
        self, measurements: list[VisionMeasurement], *, step: int, t_s: float
    ) -> list[VisionMeasurement]:
        """The measurements of one bundle (made at ``t_s``, step ``step``) after the links:
        those delivered now, including earlier ones that have become due, oldest first."""
        for m in measurements:
            link = self._table.link("vision", m.target, self.agent)
            line = self._vision.get(m.target)
            if line is None:
                line = self._vision[m.target] = DelayLine(reorder=link.reorder)
            verdict = link.decide(m.t_s)
            if not verdict.delivered:
                self._note("vision", m.target, step, verdict.reason)
                continue
            if verdict.delay_s > 0.0:
                self._note("vision", m.target, step, "delayed", verdict.delay_s)
            line.push(m, m.t_s + verdict.delay_s)
        out = [m for line in self._vision.values() for m in line.pop_due(t_s)]
        out.sort(key=lambda m: (m.t_s, m.target))
        return out

    def plan_arrived(self, plan: Plan) -> None:
        """A neighbour's plan came in: through its link into the waiting line."""
        link = self._table.link("plan", plan.agent, self.agent)
        line = self._plans.get(plan.agent)
        if line is None:
            line = self._plans[plan.agent] = DelayLine(reorder=link.reorder)
        made_s = plan.step * self._ts_s
        verdict = link.decide(made_s)
        if not verdict.delivered:
            self._note("plan", plan.agent, plan.step, verdict.reason)
            return
        if verdict.delay_s > 0.0:
            self._note("plan", plan.agent, plan.step, "delayed", verdict.delay_s)
        line.push(plan, made_s + verdict.delay_s)

    def plans_due(self, t_s: float) -> list[Plan]:
        """Plans delivered by simulated time ``t_s`` (the bundle being handled), oldest first."""
        out = [p for line in self._plans.values() for p in line.pop_due(t_s)]
        out.sort(key=lambda p: (p.step, p.agent))
        return out

    def _note(self, link: str, source: int, step: int, action: str, delay_s: float = 0.0) -> None:
        self._pending.append(
            Impairment(
                link=link,  # type: ignore[arg-type]
                source=source,
                target=self.agent,
                made_step=step,
                action=action,  # type: ignore[arg-type]
                delay_s=delay_s,
            )
        )

    def take_impairments(self) -> list[Impairment]:
        """Everything applied since the last call (to publish on ``agent/<i>/faults``)."""
        out, self._pending = self._pending, []
        return out
