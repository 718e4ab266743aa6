"""Controller failures of a run, from its ``controller_error`` events (docs/controllers.md
"Failures"): which agent, from which step, how often, and the exception.

Both summaries (``swarm sim``'s in swarm/run/sim.py, ``swarm run``'s in
swarm/results/summary.py) carry :func:`controller_failures`; any failure makes the run
"degraded" (exit code 3).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from typing import Final, Protocol

import msgspec

CONTROLLER_ERROR: Final = "controller_error"
"""The event kind an agent publishes when its controller raises or is refused."""


class EventLike(Protocol):
    """What is read of an event: a live :class:`~swarm.core.messages.Event` or a recorded one."""

    @property
    def kind(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def step(self) -> int: ...
    @property
    def detail(self) -> str: ...


class ControllerFailure(msgspec.Struct, frozen=True, kw_only=True):
    """The controller failures of one agent."""

    agent: int
    """1-based."""
    first_step: int
    periods: int
    """Periods in which it failed (each held the last command)."""
    error: str
    """The last line of the first failure's traceback (``ZeroDivisionError: ...``)."""


def _exception_line(detail: str) -> str:
    """The last line of a traceback, or the reason."""
    lines = [line.strip() for line in detail.strip().splitlines() if line.strip()]
    return lines[-1] if lines else detail


AGENT_IN: Final = re.compile(r"agent/([0-9]+)")
"""The agent an event's source names (``agent/<i>``, or its liveliness key)."""


def _agent_of(source: str) -> int | None:
    found = AGENT_IN.search(source)
    return int(found.group(1)) if found else None


def controller_failures(events: Iterable[EventLike]) -> list[ControllerFailure]:
    """One entry per failing agent, in agent order; an event whose source names no agent is
    left out (it cannot be told which agent it is about)."""
    first: dict[int, tuple[int, str]] = {}
    periods: dict[int, int] = {}
    for e in events:
        if e.kind != CONTROLLER_ERROR:
            continue
        agent = _agent_of(e.source)
        if agent is None:
            continue
        periods[agent] = periods.get(agent, 0) + 1
        if agent not in first or e.step < first[agent][0]:
            first[agent] = (e.step, _exception_line(e.detail))
    return [
        ControllerFailure(agent=a, first_step=first[a][0], periods=periods[a], error=first[a][1])
        for a in sorted(first)
    ]
