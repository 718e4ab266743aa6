"""Topology changes (``[[faults.topology]]``): which UAV observes which, as a function of time.

World and agents both read the sensing graph of step k from the scenario, so a change takes
effect at the same step on both sides of the link, in every runner.
"""

from __future__ import annotations

from swarm.core.config import Scenario
from swarm.faults.process import step_at


def sensing_at(scenario: Scenario, step: int) -> list[tuple[int, int]]:
    """The (observer, observed) pairs in force at ``step`` (1-based ids)."""
    edges = [tuple(e) for e in scenario.formation.sensing]
    ts = scenario.time.ts_s
    for change in sorted(scenario.faults.topology, key=lambda c: c.at_s):
        if step_at(change.at_s, ts) <= step:
            edges = [tuple(e) for e in change.sensing]
    return [(int(a), int(b)) for a, b in edges]


def change_steps(scenario: Scenario) -> set[int]:
    """Steps at which the sensing graph changes."""
    ts = scenario.time.ts_s
    return {step_at(c.at_s, ts) for c in scenario.faults.topology}


def targets_of(edges: list[tuple[int, int]], agent: int) -> tuple[int, ...]:
    """The sorted ids agent ``agent`` observes under ``edges``."""
    return tuple(sorted(t for o, t in edges if o == agent))
