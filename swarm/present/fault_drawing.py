"""Faults on a time axis: a line per event, a shaded span while an agent is down or frozen, a
rug of the impairments along the top, and their legend entries.

Draws :class:`~swarm.present.fault_marks.FaultMarks` (:mod:`swarm.present.plots`, module
docstring, says what each mark means).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from swarm.present.fault_marks import FaultMarks, MarkedEvent

__all__ = ["draw_fault_marks", "event_style", "fault_legend"]

_EVENT_STYLE: Final[dict[str, tuple[str, Any]]] = {
    "fault_kill": ("#b2182b", (0, (5, 2))),
    "agent_killed": ("#b2182b", (0, (1, 2))),
    "agent_lost": ("#d6604d", (0, (5, 2))),
    "fault_restart": ("#1b7837", (0, (5, 2))),
    "agent_joined": ("#5aae61", (0, (5, 2))),
    "fault_freeze": ("#2166ac", (0, (5, 2))),
    "fault_thaw": ("#4393c3", (0, (5, 2))),
    "topology_changed": ("#762a83", (0, (6, 2, 1, 2))),
    "world_error": ("#000000", "-"),
}
_OTHER_EVENT_STYLE: Final = ("#555555", (0, (1, 2)))
_DOWN_COLOR: Final = "#f4a582"
_FREEZE_COLOR: Final = "#92c5de"
_RUG_COLOR: Final = "#4d4d4d"


def event_style(kind: str) -> tuple[str, Any]:
    """(colour, matplotlib line style) of an event of ``kind`` (a grey dotted line if unknown)."""
    return _EVENT_STYLE.get(kind, _OTHER_EVENT_STYLE)


def _uavs_text(agents: Sequence[int]) -> str:
    ids = sorted(set(agents))
    if len(ids) > 4:
        return f"{len(ids)} UAVs"
    return ("UAV " if len(ids) == 1 else "UAVs ") + ", ".join(map(str, ids))


def fault_legend(marks: FaultMarks) -> list[tuple[Artist, str]]:
    """Legend entries (handle, label) for what :func:`draw_fault_marks` draws."""
    entries: list[tuple[Artist, str]] = []
    spans = marks.spans()
    for what, color in (("down", _DOWN_COLOR), ("frozen", _FREEZE_COLOR)):
        mine = [(t0, t1, a) for t0, t1, w, a in spans if w == what]
        if not mine:
            continue
        if len(mine) <= 3:
            text = "; ".join(f"UAV {a} {what} {t0:.1f}-{t1:.1f} s" for t0, t1, a in mine)
        else:
            text = f"{len(mine)} spans with a UAV {what} ({_uavs_text([a for *_, a in mine])})"
        entries.append((Patch(facecolor=color, alpha=0.35, edgecolor="none"), text))
    by_kind: dict[str, list[MarkedEvent]] = {}
    for ev in marks.events:
        by_kind.setdefault(ev.kind, []).append(ev)
    for kind, evs in by_kind.items():
        color, style = event_style(kind)
        agents = [e.agent for e in evs if e.agent is not None]
        label = kind
        if agents:
            label += f" ({_uavs_text(agents)})"
        if len(evs) > 1:
            label += f" x{len(evs)}"
        entries.append((Line2D([], [], color=color, linestyle=style, linewidth=1.3), label))
    if marks.impairment_t_s.size:
        actions = ", ".join(f"{a} {c}" for a, c in marks.impairment_actions)
        handle = Line2D(
            [], [], color=_RUG_COLOR, marker="|", linestyle="none", markersize=9, alpha=0.7
        )
        entries.append((handle, f"impairments (top rug, height ~ count):\n{actions}"))
    return entries


def draw_fault_marks(ax: Axes, marks: FaultMarks | None) -> None:
    """Mark faults on a time axis (x in s): shaded down / frozen spans, a dashed vertical line
    per event, a rug of impairments along the top. Leaves the x limits as they were."""
    if marks is None or marks.empty:
        return
    xlim = ax.get_xlim()
    for t0, t1, what, _agent in marks.spans():
        ax.axvspan(
            t0,
            t1,
            facecolor=_DOWN_COLOR if what == "down" else _FREEZE_COLOR,
            alpha=0.25,
            edgecolor="none",
            zorder=0.5,
        )
    for ev in marks.events:
        color, style = event_style(ev.kind)
        ax.axvline(ev.t_s, color=color, linestyle=style, linewidth=1.2, alpha=0.9, zorder=1.5)
    if marks.impairment_t_s.size:
        top = 0.06 * marks.impairment_counts / max(int(marks.impairment_counts.max()), 1)
        ax.vlines(
            marks.impairment_t_s,
            1.0 - np.maximum(top, 0.015),
            1.0,
            transform=ax.get_xaxis_transform(),
            colors=_RUG_COLOR,
            linewidth=0.9,
            alpha=0.6,
            zorder=1.0,
        )
    ax.set_xlim(xlim)
