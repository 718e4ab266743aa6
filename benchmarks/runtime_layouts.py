"""The layouts (agents, agents per process) that :mod:`benchmarks.bench_runtime` measures, and
the scenario each one flies."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

from swarm.core import config as cfg

SCENARIO = "paper-straight"


def cores() -> int:
    """CPUs this process may run on (the processes of a run share them)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Layout:
    """One configuration of the lockstep benchmark."""

    label: str
    role: str  # "small", "large" or "packed": which targets apply
    agents: int
    per_process: int

    @property
    def processes(self) -> int:
        """Agent processes plus the world and the recorder."""
        return -(-self.agents // self.per_process) + 2


def layouts(sizes: Sequence[int], pack: int) -> list[Layout]:
    small, large = sizes
    out = [Layout(f"N={small}", "small", small, 1), Layout(f"N={large}", "large", large, 1)]
    if pack > 1:
        out.append(Layout(f"N={large} x{pack}/proc", "packed", large, pack))
    return out


def scenario_for(agents: int, *, steps: int, controller: str) -> cfg.Scenario:
    return cfg.apply_overrides(
        cfg.load_scenario(SCENARIO),
        source=SCENARIO,
        agents=agents,
        steps=steps,
        controller=controller,
    )
