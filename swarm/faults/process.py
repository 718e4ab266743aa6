"""Process faults as a schedule of actions at control steps: kill, restart, freeze, thaw.

The world carries them out at the beginning of the step they fall on, before it publishes that
step's sensors (in the distributed runtime it asks the launcher and waits until the action has
taken effect; ``swarm sim`` emulates them in-process), so a faulted lockstep run is the same
trajectory in both runners: the agent misses exactly the steps [kill, restart) or
[freeze, thaw). A restarted agent starts afresh (new estimator, controller generator from the
run seed); a thawed one works through the bundles it missed, whose commands the world rejects
as late.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from swarm.core.config import Scenario

Action = Literal["kill", "restart", "freeze", "thaw"]


@dataclass(frozen=True)
class ProcessAction:
    step: int
    agent: int
    action: Action


def step_at(t_s: float, ts_s: float) -> int:
    """The first control step at or after ``t_s``."""
    return max(math.ceil(t_s / ts_s - 1e-9), 0)


def process_schedule(scenario: Scenario) -> dict[int, list[ProcessAction]]:
    """Every process fault of the scenario by step (actions within the run only)."""
    ts, steps = scenario.time.ts_s, scenario.time.steps
    actions: list[ProcessAction] = []
    for c in scenario.faults.crash:
        actions.append(ProcessAction(step_at(c.at_s, ts), c.agent, "kill"))
        if c.restart_s is not None:
            actions.append(ProcessAction(step_at(c.restart_s, ts), c.agent, "restart"))
    for z in scenario.faults.freeze:
        actions.append(ProcessAction(step_at(z.at_s, ts), z.agent, "freeze"))
        actions.append(ProcessAction(step_at(z.at_s + z.duration_s, ts), z.agent, "thaw"))
    schedule: dict[int, list[ProcessAction]] = {}
    for a in sorted(actions, key=lambda a: (a.step, a.agent)):
        if a.step < steps:
            schedule.setdefault(a.step, []).append(a)
    return schedule


def faulted_agents(scenario: Scenario) -> set[int]:
    """Agents with a process fault (each needs a process of its own)."""
    return {c.agent for c in scenario.faults.crash} | {z.agent for z in scenario.faults.freeze}
