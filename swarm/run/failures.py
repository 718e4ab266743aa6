"""Controller failures of a run, from its ``controller_error`` events (docs/controllers.md
"Failures"): which agent, from which step, how often, and the exception.

Both runners (swarm/run/sim.py, swarm/run/launcher.py) put :func:`controller_failures` in their
summary; any failure makes the run "degraded" (exit code 3).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from swarm.core.messages import Event

CONTROLLER_ERROR = "controller_error"
"""The event kind an agent publishes when its controller raises or is refused."""


def _exception_line(detail: str) -> str:
    """The last line of a traceback (``ZeroDivisionError: division by zero``), or the reason."""
    lines = [line.strip() for line in detail.strip().splitlines() if line.strip()]
    return lines[-1] if lines else detail


def controller_failures(events: Iterable[Event]) -> list[dict[str, Any]]:
    """One entry per failing agent: agent (1-based), first step, periods failed, error."""
    by_agent: dict[int, dict[str, Any]] = {}
    for e in events:
        if e.kind != CONTROLLER_ERROR:
            continue
        agent = int(e.source.split("/")[-1])
        entry = by_agent.setdefault(
            agent, {"agent": agent, "first_step": e.step, "periods": 0, "error": ""}
        )
        entry["periods"] += 1
        if e.step <= entry["first_step"]:
            entry["first_step"] = e.step
            entry["error"] = _exception_line(e.detail)
        elif not entry["error"]:
            entry["error"] = _exception_line(e.detail)
    return [by_agent[a] for a in sorted(by_agent)]
