"""What a run's faults leave to be marked on a time axis: its events, the spans while an agent
was down or frozen, and the impairments applied per step.

Built from the recording's ``events`` channel and its ``agent/<i>/faults`` / ``world/faults``
channels (docs/architecture.md, section "Offline analysis"); drawn by
:mod:`swarm.present.fault_drawing`.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from swarm.core.frames import FloatArray, IntArray
from swarm.core.messages import Event, Faults

__all__ = ["FaultMarks", "IntArray", "MarkedEvent", "fault_marks"]

_DOWN_START: Final = frozenset({"fault_kill", "agent_lost", "agent_killed"})
_DOWN_END: Final = frozenset({"fault_restart", "agent_joined"})
_FREEZE_START: Final = frozenset({"fault_freeze"})
_FREEZE_END: Final = frozenset({"fault_thaw"})
_AGENT_IN_TEXT: Final = re.compile(r"agent[/ ](\d+)")


@dataclass(frozen=True)
class MarkedEvent:
    """One event of the ``events`` channel, as marked on the time axes."""

    t_s: float
    kind: str
    agent: int | None
    """The UAV it is about (1-based), if it names one."""
    detail: str


@dataclass(frozen=True)
class FaultMarks:
    """What is marked on every time axis: events, down / frozen spans, the impairment rug."""

    events: tuple[MarkedEvent, ...] = ()
    impairment_t_s: FloatArray = field(default_factory=lambda: np.zeros(0))
    """Times with at least one impairment, s (sorted, unique)."""
    impairment_counts: IntArray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    """Impairments at each of those times."""
    impairment_actions: tuple[tuple[str, int], ...] = ()
    """Total impairments per action (``lost``, ``delayed``, ...), most frequent first."""
    end_t_s: float = 0.0
    """End of the run, s: a span still open at the end (never restarted) ends here."""

    @property
    def empty(self) -> bool:
        return not self.events and self.impairment_t_s.size == 0

    def spans(self) -> list[tuple[float, float, str, int]]:
        """(start s, end s, ``down`` | ``frozen``, agent) while an agent was down or frozen."""
        spans: list[tuple[float, float, str, int]] = []
        open_: dict[tuple[str, int], float] = {}
        for ev in sorted(self.events, key=lambda e: e.t_s):
            if ev.agent is None:
                continue
            for what, starts, ends in (
                ("down", _DOWN_START, _DOWN_END),
                ("frozen", _FREEZE_START, _FREEZE_END),
            ):
                key = (what, ev.agent)
                if ev.kind in starts and key not in open_:
                    open_[key] = ev.t_s
                elif ev.kind in ends and key in open_:
                    spans.append((open_.pop(key), ev.t_s, what, ev.agent))
        for (what, agent), t0 in open_.items():
            spans.append((t0, max(self.end_t_s, t0), what, agent))
        return sorted(spans)


def fault_marks(events: Iterable[Event], faults: Iterable[Faults], *, end_t_s: float) -> FaultMarks:
    """Collect the marks of a run from its ``events`` and ``*/faults`` messages."""
    marked: list[MarkedEvent] = []
    for ev in events:
        m = _AGENT_IN_TEXT.search(ev.source) or _AGENT_IN_TEXT.search(ev.detail)
        agent = int(m.group(1)) if m else None
        marked.append(MarkedEvent(t_s=ev.t_s, kind=ev.kind, agent=agent, detail=ev.detail))
    per_time: dict[float, int] = {}
    actions: dict[str, int] = {}
    for f in faults:
        if not f.impairments:
            continue
        per_time[f.t_s] = per_time.get(f.t_s, 0) + len(f.impairments)
        for imp in f.impairments:
            actions[imp.action] = actions.get(imp.action, 0) + 1
    times = sorted(per_time)
    return FaultMarks(
        events=tuple(sorted(marked, key=lambda e: e.t_s)),
        impairment_t_s=np.array(times, dtype=np.float64),
        impairment_counts=np.array([per_time[t] for t in times], dtype=np.int64),
        impairment_actions=tuple(sorted(actions.items(), key=lambda kv: (-kv[1], kv[0]))),
        end_t_s=end_t_s,
    )
