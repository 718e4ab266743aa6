"""Figures of one recording: the figure set of the paper's section IV, as PNG files.

The paper shows, for each flight (straight, variable-radius turn, 8 UAVs; Figs. 5-23): the
position error, the velocity / heading / pitch error, the control input, the cost function, the
3D formation trajectory with the virtual navigator, and the solve time per UAV against the
sampling time Ts. :func:`plot_recording` draws the same set from an MCAP recording:

==========================  ===============================================================
``position_error.png``      |p_i - p_1 - d_i| per follower, |p_1 - p_ref| for the leader
                            (truth, :func:`swarm.core.metrics.formation_errors`), and the three
                            components of e1 (telemetry ``error[0:3]``), m
``state_error.png``         e2 = [e_v m/s, e_chi rad, e_gamma rad] (telemetry ``error[3:6]``)
``control_input.png``       applied input [a_x, a_y, a_z] per UAV (truth), m/s^2, with +-a_max
``cost.png``                predicted cost of the applied plan per UAV (telemetry ``cost``)
``trajectory_3d.png``       every UAV's path in 3D and from above, with the reference path
``solve_time.png``          estimation + control wall time per UAV-step, ms, and the Ts budget
==========================  ===============================================================

Figures that need telemetry (``state_error``, ``cost``, ``solve_time``) are left out for a
recording without it; the position error then shows the truth panel only.

Every time axis carries the run's faults: a vertical line per event of the ``events`` channel
(``fault_kill``, ``fault_restart``, ``agent_lost``, ``topology_changed``, ...), a shaded span
while an agent is down (kill / lost -> restart / joined) or frozen (freeze -> thaw), and a grey
rug along the bottom at every step in which an impairment (``agent/<i>/faults``,
``world/faults``) was applied, its height proportional to the number of impairments.

Up to :data:`LEGEND_MAX_UAVS` UAVs get a legend entry each; beyond that lines are thinner,
coloured along a colour map, and a colour bar gives the UAV id.

The figure functions (``plot_*``) take plain numpy arrays and return a
:class:`matplotlib.figure.Figure` (Agg canvas, no pyplot state), so that other code (a report
writer, a comparison of runs) can reuse them on series it built itself; :func:`load_series`
extracts a :class:`RunSeries` from a recording.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Colormap, Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator
from numpy.typing import NDArray

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.messages import Event, Faults, Telemetry, Truth
from swarm.core.truth_series import TruthSeries, truth_series
from swarm.recording.damage import damage_warnings
from swarm.recording.layout import CONFIG_ATTACHMENT, RUN_END_METADATA
from swarm.recording.reader import RecordingReader

__all__ = [
    "FIGURE_NAMES",
    "LEGEND_MAX_UAVS",
    "FaultMarks",
    "MarkedEvent",
    "RunSeries",
    "UavPalette",
    "draw_fault_marks",
    "draw_uav_lines",
    "fault_legend",
    "fault_marks",
    "figures",
    "load_series",
    "plot_control_input",
    "plot_cost",
    "plot_position_error",
    "plot_recording",
    "plot_solve_time",
    "plot_state_error",
    "plot_trajectory_3d",
    "save_figure",
]

LEGEND_MAX_UAVS: Final = 10
"""Up to this many UAVs, one legend entry per UAV; beyond, a colour bar of the UAV id."""
DPI: Final = 110
FIGURE_NAMES: Final = (
    "position_error",
    "state_error",
    "control_input",
    "cost",
    "trajectory_3d",
    "solve_time",
)
"""File stems written by :func:`plot_recording` (``<name>.png``), in this order."""
TELEMETRY_FIGURES: Final = frozenset({"state_error", "cost", "solve_time"})
"""Figures left out of a recording without telemetry."""

_LOG_DECADES: Final = 2.0
"""A positive series spanning at least this many decades is drawn on a log axis."""

_DOWN_START: Final = frozenset({"fault_kill", "agent_lost", "agent_killed"})
_DOWN_END: Final = frozenset({"fault_restart", "agent_joined"})
_FREEZE_START: Final = frozenset({"fault_freeze"})
_FREEZE_END: Final = frozenset({"fault_thaw"})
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
_AGENT_IN_TEXT: Final = re.compile(r"agent[/ ](\d+)")

IntArray = NDArray[np.int64]


# --------------------------------------------------------------------------------------------
# Data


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


@dataclass(frozen=True)
class RunSeries:
    """The time series of one recording, as numpy arrays (index i-1 for UAV i).

    Truth arrays have one row per recorded truth message (K rows, in step order); telemetry
    arrays one row per step 0..M-1 with NaN where an agent published nothing (down, frozen,
    lost message).
    """

    path: Path
    scenario: str
    controller: str
    seed: int
    n_agents: int
    ts_s: float
    """Sampling time Ts, s."""
    steps: int
    """Steps the scenario asked for (a complete run records steps + 1 truth messages)."""
    status: str
    """The recorder's ``run_end`` status (``ok``, ``interrupted``, ...), ``unfinished`` if none."""
    truth: TruthSeries
    """The recorded trajectory (:func:`swarm.core.truth_series.truth_series`, the conversion
    every reader of truth shares)."""
    a_max_mps2: FloatArray
    """(3,) input amplitude bounds |a_x|, |a_y|, |a_z|, m/s^2."""
    telemetry_t_s: FloatArray
    """(M,) time of telemetry step k (k Ts), s."""
    error: FloatArray
    """(M, N, 6) e = x_ref - x (e1 m; e_v m/s, e_chi rad, e_gamma rad), NaN where missing."""
    cost: FloatArray
    """(M, N) predicted cost of the applied plan (dimensionless), NaN where missing."""
    solve_ms: FloatArray
    """(M, N) estimation + control wall time, ms, NaN where missing."""
    marks: FaultMarks
    warnings: tuple[str, ...] = ()
    """What the reader could not read (:func:`swarm.recording.damage.damage_warnings`)."""

    @property
    def t_s(self) -> FloatArray:
        """(K,) time of each truth message, s."""
        return self.truth.t_s

    @property
    def states(self) -> FloatArray:
        """(K, N, 6) true [x m, y m, z m, v m/s, chi rad, gamma rad]."""
        return self.truth.states

    @property
    def reference_m(self) -> FloatArray:
        """(K, 3) reference position (virtual navigator), m."""
        return self.truth.reference_m

    @property
    def formation_error_m(self) -> FloatArray:
        """(K, N) |p_1 - p_ref| for the leader, |p_i - p_1 - d_i| for follower i, m."""
        return self.truth.errors_m

    @property
    def inputs_mps2(self) -> FloatArray:
        """(K-1, N, 3) input applied over each period, velocity frame, m/s^2."""
        return self.truth.applied_inputs_mps2

    @property
    def input_t_s(self) -> FloatArray:
        """(K-1,) start of each control period whose applied input is in ``inputs_mps2``, s."""
        t_s = self.truth.t_s
        return t_s[1:] - self.ts_s if t_s.size > 1 else np.zeros(0)

    @property
    def positions_m(self) -> FloatArray:
        """(K, N, 3) true positions, m."""
        return self.truth.positions_m

    @property
    def has_telemetry(self) -> bool:
        return bool(np.isfinite(self.solve_ms).any())

    @property
    def truncated(self) -> bool:
        """Fewer truth messages than the scenario's steps + 1 (a run cut short)."""
        return self.t_s.size < self.steps + 1

    def title(self, what: str) -> str:
        """A figure title: what, then scenario, controller, seed, UAVs (and a cut-short note)."""
        run = f"{self.scenario} | {self.controller} | seed {self.seed} | {self.n_agents} UAVs"
        if self.truncated:
            run += f" | cut short: {max(self.t_s.size - 1, 0)} of {self.steps} steps"
        if self.status not in ("ok", "done"):
            run += f" | status {self.status}"
        return f"{what}\n{run}"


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


def load_series(path: Path) -> RunSeries:
    """Read a recording and extract its series.

    One streaming pass of the one reader (:class:`swarm.recording.reader.RecordingReader`): a
    damaged recording (cut short: its recorder was killed; or with a corrupted chunk) is plotted
    from what the reader returns, by its policy (docs/architecture.md, section "Offline
    analysis"); the titles then say the run was cut short, and ``warnings`` says what was lost.
    Raises ValueError for a recording without a ``config.json`` attachment (the formation
    offsets and limits come from it), :class:`~swarm.core.config.ScenarioError` for an invalid
    one, and :class:`swarm.recording.damage.NotMcapError` (a ValueError) for a file that is not
    MCAP at all.
    """
    path = Path(path)
    rec = RecordingReader(path)
    truth: dict[int, list[Truth]] = {}
    telemetry: list[Telemetry] = []
    events: list[Event] = []
    faults: list[Faults] = []
    for _key, _log_time, msg, _size in rec.entries():
        if isinstance(msg, Truth):
            truth.setdefault(msg.step, []).append(msg)
        elif isinstance(msg, Telemetry):
            telemetry.append(msg)
        elif isinstance(msg, Event):
            events.append(msg)
        elif isinstance(msg, Faults):
            faults.append(msg)
    if rec.config_json is None:
        raise ValueError(f"{path}: no {CONFIG_ATTACHMENT} attachment: not a swarm recording")
    scenario = cfg.from_json(rec.config_json, source=f"{path} (config.json)")
    n = scenario.n_agents
    ts = scenario.time.ts_s
    # The last one of the scenario's size wins, should a step be duplicated.
    valid = {k: [m for m in ms if len(m.states) == n] for k, ms in truth.items()}
    frames = [valid[k][-1] for k in sorted(valid) if valid[k]]
    series = truth_series(frames, n_agents=n, offsets_m=scenario.formation.offsets_m)
    t_s = series.t_s

    steps_seen = [m.step for m in telemetry if 1 <= m.agent <= n]
    m_rows = max(steps_seen) + 1 if steps_seen else 0
    error = np.full((m_rows, n, 6), np.nan)
    cost = np.full((m_rows, n), np.nan)
    solve = np.full((m_rows, n), np.nan)
    for m in telemetry:
        if 1 <= m.agent <= n:
            error[m.step, m.agent - 1] = m.error
            cost[m.step, m.agent - 1] = m.cost
            solve[m.step, m.agent - 1] = m.solve_ms
    tel_t = np.arange(m_rows, dtype=np.float64) * ts

    end = max(float(t_s[-1]) if t_s.size else 0.0, float(tel_t[-1]) if tel_t.size else 0.0)
    return RunSeries(
        path=path,
        scenario=scenario.name,
        controller=scenario.controller.kind,
        seed=scenario.seed,
        n_agents=n,
        ts_s=ts,
        steps=scenario.time.steps,
        status=rec.metadata.get(RUN_END_METADATA, {}).get("status", "unfinished"),
        truth=series,
        a_max_mps2=np.asarray(scenario.vehicle.a_max_mps2, dtype=np.float64),
        telemetry_t_s=tel_t,
        error=error,
        cost=cost,
        solve_ms=solve,
        marks=fault_marks(events, faults, end_t_s=end),
        warnings=tuple(damage_warnings(rec.damage)),
    )


# --------------------------------------------------------------------------------------------
# Drawing helpers


@dataclass(frozen=True)
class UavPalette:
    """Colours and line width of the per-UAV lines of a figure of ``n`` UAVs."""

    n: int

    @property
    def legend(self) -> bool:
        """One legend entry per UAV (else a colour bar)."""
        return self.n <= LEGEND_MAX_UAVS

    @property
    def cmap(self) -> Colormap:
        from matplotlib import colormaps

        return colormaps["tab10" if self.legend else "viridis"]

    @property
    def linewidth(self) -> float:
        return 1.4 if self.n <= LEGEND_MAX_UAVS else (0.9 if self.n <= 32 else 0.6)

    def color(self, i: int) -> tuple[float, float, float, float]:
        """Colour of UAV i+1 (0-based index)."""
        if self.legend:
            rgba: tuple[float, float, float, float] = self.cmap(i % 10)
        else:
            rgba = self.cmap(i / max(self.n - 1, 1))
        return rgba

    def label(self, i: int, leader: str = "leader") -> str:
        return f"UAV {i + 1}" + (f" ({leader})" if i == 0 and leader else "")


def draw_uav_lines(
    ax: Axes,
    t_s: FloatArray,
    values: FloatArray,
    palette: UavPalette,
    *,
    drawstyle: str = "default",
    leader: str = "leader",
) -> list[Line2D]:
    """One line per UAV: ``values`` (K, N) against ``t_s`` (K,). Each line has the gid
    ``uav-<i>`` (1-based) and, when the palette has a legend, the label ``UAV <i>``."""
    lines: list[Line2D] = []
    for i in range(values.shape[1]):
        (line,) = ax.plot(
            t_s,
            values[:, i],
            color=palette.color(i),
            linewidth=palette.linewidth,
            drawstyle=drawstyle,
            label=palette.label(i, leader) if palette.legend else "_nolegend_",
            zorder=2.0 + (0.1 if i == 0 else 0.0),
        )
        line.set_gid(f"uav-{i + 1}")
        lines.append(line)
    return lines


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
        color, style = _EVENT_STYLE.get(kind, _OTHER_EVENT_STYLE)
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
        color, style = _EVENT_STYLE.get(ev.kind, _OTHER_EVENT_STYLE)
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


def _new_figure(rows: int, *, height_per_row: float = 2.3, width: float = 11.5) -> Figure:
    fig = Figure(figsize=(width, height_per_row * rows + 1.3), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _time_axes(fig: Figure, rows: int) -> list[Axes]:
    grid = fig.subplots(rows, 1, sharex=True, squeeze=False)
    axes = [grid[r][0] for r in range(rows)]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time t (s)")
    return axes


def _no_data(ax: Axes, text: str, *, y: float = 0.5) -> None:
    ax.text(
        0.5,
        y,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        color="0.4",
        fontsize=10,
    )


def _set_time_limits(axes: Sequence[Axes], *series: FloatArray) -> None:
    times = [s for s in series if s.size]
    if not times:
        return
    t0 = min(float(s[0]) for s in times)
    t1 = max(float(s[-1]) for s in times)
    if t1 > t0:
        axes[0].set_xlim(t0, t1)


def _finish(
    fig: Figure,
    axes: Sequence[Axes],
    palette: UavPalette,
    marks: FaultMarks | None,
    *,
    extra: Sequence[tuple[Artist, str]] = (),
    title: str = "",
) -> None:
    """Fault marks on every axis, then the legend (or colour bar) to the right of the axes,
    the fault marks' legend, and the title."""
    for ax in axes:
        draw_fault_marks(ax, marks)
    entries: list[tuple[Artist, str]] = []
    if palette.legend:
        for line in axes[0].get_lines():
            gid = line.get_gid()
            if gid is not None and gid.startswith("uav-"):
                entries.append((line, str(line.get_label())))
    else:
        mappable = ScalarMappable(norm=Normalize(0.5, palette.n + 0.5), cmap=palette.cmap)
        bar = fig.colorbar(mappable, ax=list(axes), location="right", pad=0.01, aspect=40)
        bar.set_label(f"UAV id (1 = leader; {palette.n} UAVs, one line each)")
    entries.extend(extra)
    if marks is not None:
        entries.extend(fault_legend(marks))
    if entries:
        fig.legend(
            [h for h, _ in entries],
            [label for _, label in entries],
            loc="outside right upper",
            fontsize=8,
            frameon=False,
        )
    if title:
        fig.suptitle(title, fontsize=11)


def _component_panels(
    axes: Sequence[Axes],
    t_s: FloatArray,
    values: FloatArray,
    labels: Sequence[str],
    palette: UavPalette,
) -> None:
    """Component c of the telemetry ``values`` (M, N, C) against ``t_s`` (M,) on ``axes[c]``,
    one line per UAV, labelled ``labels[c]``, with the zero line."""
    for c, (ax, label) in enumerate(zip(axes, labels, strict=True)):
        if t_s.size:
            draw_uav_lines(ax, t_s, values[:, :, c], palette)
        else:
            _no_data(ax, "no telemetry")
        ax.set_ylabel(label)
        ax.axhline(0.0, color="0.6", linewidth=0.6, zorder=1)


def _finite_range(values: FloatArray) -> tuple[float, float] | None:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return None
    return float(finite.min()), float(finite.max())


def _spans_decades(values: FloatArray) -> bool:
    positive = values[np.isfinite(values) & (values > 0)]
    if positive.size < 2:
        return False
    low = float(np.percentile(positive, 1))
    return math.log10(float(positive.max()) / low) >= _LOG_DECADES


# --------------------------------------------------------------------------------------------
# Figures


def plot_position_error(
    t_s: FloatArray,
    formation_error_m: FloatArray,
    *,
    telemetry_t_s: FloatArray | None = None,
    e1_m: FloatArray | None = None,
    marks: FaultMarks | None = None,
    title: str = "Position error",
) -> Figure:
    """Paper Figs. 5, 13, 19. Top: ``formation_error_m`` (K, N) against ``t_s`` (K,), s:
    |p_1 - p_ref| for the leader, |p_i - p_1 - d_i| for follower i, m. Below, when ``e1_m``
    (M, N, 3) is given against ``telemetry_t_s`` (M,): its x, y, z components, m."""
    n = formation_error_m.shape[1] if formation_error_m.ndim == 2 else 0
    if e1_m is not None and e1_m.ndim == 3:
        n = max(n, e1_m.shape[1])
    palette = UavPalette(n)
    with_e1 = e1_m is not None and telemetry_t_s is not None
    rows = 4 if with_e1 else 1
    fig = _new_figure(rows, height_per_row=2.3 if with_e1 else 3.6)
    axes = _time_axes(fig, rows)
    ax = axes[0]
    if t_s.size:
        draw_uav_lines(ax, t_s, formation_error_m, palette, leader="leader: tracking")
    else:
        _no_data(ax, "no truth messages in this recording")
    ax.set_ylabel("error norm (m)")
    ax.set_title(
        "formation error |p_i - p_1 - d_i| (followers), tracking error |p_1 - p_ref| (leader)",
        fontsize=9,
        loc="left",
    )
    ax.set_ylim(bottom=0.0)
    tel_t = telemetry_t_s if telemetry_t_s is not None else np.zeros(0)
    if with_e1 and e1_m is not None:
        _component_panels(axes[1:], tel_t, e1_m, [f"e1,{c} (m)" for c in "xyz"], palette)
        axes[1].set_title(
            "e1 = p_ref - p, against the mean neighbour reference (agent telemetry)",
            fontsize=9,
            loc="left",
        )
    _set_time_limits(axes, t_s, tel_t)
    _finish(fig, axes, palette, marks, title=title)
    return fig


def plot_state_error(
    telemetry_t_s: FloatArray,
    e2: FloatArray,
    *,
    marks: FaultMarks | None = None,
    title: str = "Velocity, heading and pitch error",
) -> Figure:
    """Paper Figs. 6, 14, 20: ``e2`` (M, N, 3) = [e_v m/s, e_chi rad, e_gamma rad] (telemetry
    ``error[3:6]``) against ``telemetry_t_s`` (M,), s."""
    palette = UavPalette(e2.shape[1] if e2.ndim == 3 else 0)
    fig = _new_figure(3)
    axes = _time_axes(fig, 3)
    labels = (
        "e_v, airspeed (m/s)",
        "e_chi, heading (rad)",
        "e_gamma, pitch (rad)",
    )
    _component_panels(axes, telemetry_t_s, e2, labels, palette)
    axes[0].set_title(
        "e2 = [v_ref - v, chi_ref - chi, gamma_ref - gamma] (agent telemetry)",
        fontsize=9,
        loc="left",
    )
    _set_time_limits(axes, telemetry_t_s)
    _finish(fig, axes, palette, marks, title=title)
    return fig


def plot_control_input(
    period_start_s: FloatArray,
    inputs_mps2: FloatArray,
    a_max_mps2: FloatArray,
    *,
    ts_s: float,
    marks: FaultMarks | None = None,
    title: str = "Control input",
) -> Figure:
    """Paper Figs. 9, 15, 21: the input applied over each period, ``inputs_mps2`` (K, N, 3)
    [a_x, a_y, a_z] in the velocity frame, m/s^2, held from ``period_start_s`` (K,) for
    ``ts_s`` s (a staircase), with the bounds +-``a_max_mps2`` (3,) dashed."""
    n = inputs_mps2.shape[1] if inputs_mps2.ndim == 3 else 0
    palette = UavPalette(n)
    fig = _new_figure(3)
    axes = _time_axes(fig, 3)
    if period_start_s.size:
        t = np.append(period_start_s, period_start_s[-1] + ts_s)
        u = np.concatenate([inputs_mps2, inputs_mps2[-1:]], axis=0)
    else:
        t, u = period_start_s, inputs_mps2
    names = ("a_x, along v", "a_y, lateral", "a_z, normal")
    for c, (ax, name) in enumerate(zip(axes, names, strict=True)):
        if t.size:
            draw_uav_lines(ax, t, u[:, :, c], palette, drawstyle="steps-post")
        else:
            _no_data(ax, "no applied inputs in this recording")
        limit = float(a_max_mps2[c])
        for sign in (1.0, -1.0):
            ax.axhline(sign * limit, color="0.25", linestyle=(0, (4, 3)), linewidth=1.0)
        ax.set_ylim(-1.2 * limit, 1.2 * limit)
        ax.set_ylabel(f"{name} (m/s²)")
    axes[0].set_title(
        "applied input per UAV, velocity frame (truth; zero-order hold over Ts)",
        fontsize=9,
        loc="left",
    )
    _set_time_limits(axes, t)
    limits = "/".join(dict.fromkeys(f"{float(a):g}" for a in a_max_mps2))
    handle = Line2D([], [], color="0.25", linestyle=(0, (4, 3)), linewidth=1.0)
    _finish(fig, axes, palette, marks, extra=[(handle, f"±a_max ({limits} m/s²)")], title=title)
    return fig


def plot_cost(
    telemetry_t_s: FloatArray,
    cost: FloatArray,
    *,
    controller: str = "",
    marks: FaultMarks | None = None,
    title: str = "Cost function",
) -> Figure:
    """Paper Figs. 4, 10, 16: predicted cost of the applied plan per UAV (eqs. 11-12,
    dimensionless), ``cost`` (M, N) against ``telemetry_t_s`` (M,), s; on a log axis when the
    positive values span two decades or more."""
    palette = UavPalette(cost.shape[1] if cost.ndim == 2 else 0)
    fig = _new_figure(1, height_per_row=4.2)
    axes = _time_axes(fig, 1)
    ax = axes[0]
    rng = _finite_range(cost)
    if not telemetry_t_s.size or rng is None:
        _no_data(ax, "no telemetry")
    elif rng[1] <= 0.0:
        draw_uav_lines(ax, telemetry_t_s, cost, palette)
        who = f"controller {controller!r}" if controller else "the controller"
        _no_data(ax, f"{who} reports no predicted cost (0 throughout)", y=0.7)
    else:
        draw_uav_lines(ax, telemetry_t_s, cost, palette)
        if _spans_decades(cost):
            ax.set_yscale("log")
            ax.set_title("log scale (values <= 0 not shown)", fontsize=9, loc="left")
        else:
            ax.set_ylim(bottom=0.0)
    ax.set_ylabel("cost J_i (-)")
    _set_time_limits(axes, telemetry_t_s)
    _finish(fig, axes, palette, marks, title=title)
    return fig


def plot_solve_time(
    telemetry_t_s: FloatArray,
    solve_ms: FloatArray,
    ts_s: float,
    *,
    marks: FaultMarks | None = None,
    title: str = "Solution time",
) -> Figure:
    """Paper Figs. 12, 18, 23: wall time of estimation + control per UAV-step, ``solve_ms``
    (M, N) ms, against ``telemetry_t_s`` (M,), s, with the budget Ts (``ts_s`` s) as a
    horizontal line; a log axis when the budget is 20 or more times the median."""
    palette = UavPalette(solve_ms.shape[1] if solve_ms.ndim == 2 else 0)
    fig = _new_figure(1, height_per_row=4.2)
    axes = _time_axes(fig, 1)
    ax = axes[0]
    budget_ms = ts_s * 1e3
    finite = solve_ms[np.isfinite(solve_ms)]
    if telemetry_t_s.size and finite.size:
        draw_uav_lines(ax, telemetry_t_s, solve_ms, palette)
        p50, p99, top = (float(v) for v in np.percentile(finite, [50, 99, 100]))
        over = int((finite > budget_ms).sum())
        ax.set_title(
            f"all UAV-steps: p50 {p50:.3g} ms, p99 {p99:.3g} ms, max {top:.3g} ms; "
            f"{over} of {finite.size} over Ts",
            fontsize=9,
            loc="left",
        )
        if budget_ms >= 20 * max(p50, 1e-9):
            ax.set_yscale("log")
            ax.set_ylim(max(float(finite.min()) * 0.5, 1e-4), budget_ms * 4.0)
        else:
            ax.set_ylim(0.0, max(top, budget_ms) * 1.2)
    else:
        _no_data(ax, "no telemetry")
    ax.axhline(budget_ms, color="#b2182b", linewidth=1.5)
    ax.set_ylabel("solve time (ms)")
    _set_time_limits(axes, telemetry_t_s)
    handle = Line2D([], [], color="#b2182b", linewidth=1.5)
    _finish(
        fig, axes, palette, marks, extra=[(handle, f"budget Ts = {budget_ms:g} ms")], title=title
    )
    return fig


def plot_trajectory_3d(
    positions_m: FloatArray,
    reference_m: FloatArray,
    *,
    t_s: FloatArray | None = None,
    marks: FaultMarks | None = None,
    title: str = "Formation flight trajectory",
) -> Figure:
    """Paper Figs. 11, 17, 22: every UAV's path ``positions_m`` (K, N, 3), m, in 3D (left) and
    seen from above (right), with the reference path ``reference_m`` (K, 3) (the virtual
    navigator, a star at its last position); each UAV's start is a circle, its end a diamond.
    With ``t_s`` (K,) and ``marks``, a cross marks where each event's UAV was at that time."""
    n = positions_m.shape[1] if positions_m.ndim == 3 else 0
    palette = UavPalette(n)
    fig = Figure(figsize=(15.5, 7.0), layout="constrained")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1, 2, width_ratios=(1.3, 1.0), wspace=0.12)
    ax3: Any = fig.add_subplot(grid[0, 0], projection="3d")
    top: Axes = fig.add_subplot(grid[0, 1])
    markersize = 5.0 if palette.legend else 2.5
    if positions_m.shape[0] == 0:
        _no_data(top, "no truth messages in this recording")
    for i in range(n if positions_m.shape[0] else 0):
        p = positions_m[:, i, :]
        color = palette.color(i)
        label = palette.label(i) if palette.legend else "_nolegend_"
        (line,) = ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=palette.linewidth)
        line.set_gid(f"uav-{i + 1}")
        (line2,) = top.plot(p[:, 0], p[:, 1], color=color, lw=palette.linewidth, label=label)
        line2.set_gid(f"uav-{i + 1}")
        for ax in (ax3, top):
            start = (p[0, 0], p[0, 1], p[0, 2]) if ax is ax3 else (p[0, 0], p[0, 1])
            end = (p[-1, 0], p[-1, 1], p[-1, 2]) if ax is ax3 else (p[-1, 0], p[-1, 1])
            ax.plot(*[[v] for v in start], marker="o", ms=markersize, color=color, mfc="white")
            ax.plot(*[[v] for v in end], marker="D", ms=markersize, color=color)
    if reference_m.shape[0]:
        r = reference_m
        ax3.plot(r[:, 0], r[:, 1], r[:, 2], color="black", linestyle="--", lw=1.0)
        ax3.plot([r[-1, 0]], [r[-1, 1]], [r[-1, 2]], marker="*", ms=12, color="black")
        top.plot(r[:, 0], r[:, 1], color="black", linestyle="--", lw=1.0)
        top.plot([r[-1, 0]], [r[-1, 1]], marker="*", ms=12, color="black")
    event_entries: list[tuple[Artist, str]] = []
    if marks is not None and t_s is not None and t_s.size and positions_m.shape[0]:
        hits = [e for e in marks.events if e.agent is not None and 1 <= e.agent <= n]
        for ev in hits:
            assert ev.agent is not None
            k = int(np.clip(np.searchsorted(t_s, ev.t_s), 0, t_s.size - 1))
            p = positions_m[k, ev.agent - 1]
            ev_color, _ = _EVENT_STYLE.get(ev.kind, _OTHER_EVENT_STYLE)
            ax3.plot([p[0]], [p[1]], [p[2]], marker="X", ms=9, color=ev_color, linestyle="none")
            top.plot([p[0]], [p[1]], marker="X", ms=9, color=ev_color, linestyle="none")
        for kind in dict.fromkeys(e.kind for e in hits):
            ev_color, _ = _EVENT_STYLE.get(kind, _OTHER_EVENT_STYLE)
            handle = Line2D([], [], marker="X", ms=8, color=ev_color, linestyle="none")
            event_entries.append((handle, f"{kind}: where the UAV was"))
    _frame_3d(ax3, positions_m, reference_m)
    ax3.set_xlabel("x, east (m)")
    ax3.set_ylabel("y, north (m)")
    ax3.set_zlabel("z, up (m)")
    ax3.set_title("3D", fontsize=9)
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x, east (m)")
    top.set_ylabel("y, north (m)")
    top.set_title("seen from above (x-y)", fontsize=9)
    top.grid(True, alpha=0.3)
    extra: list[tuple[Artist, str]] = [
        (
            Line2D([], [], color="black", linestyle="--", marker="*", ms=10),
            "reference path (virtual navigator * at the end)",
        ),
        (Line2D([], [], color="0.3", marker="o", mfc="white", linestyle="none"), "start"),
        (Line2D([], [], color="0.3", marker="D", linestyle="none"), "end"),
        *event_entries,
    ]
    entries: list[tuple[Artist, str]] = []
    if palette.legend:
        entries = [
            (line, str(line.get_label()))
            for line in top.get_lines()
            if (line.get_gid() or "").startswith("uav-")
        ]
    else:
        mappable = ScalarMappable(norm=Normalize(0.5, n + 0.5), cmap=palette.cmap)
        bar = fig.colorbar(mappable, ax=top, location="right", pad=0.01, aspect=40)
        bar.set_label(f"UAV id (1 = leader; {n} UAVs)")
    entries.extend(extra)
    fig.legend(
        [h for h, _ in entries],
        [label for _, label in entries],
        loc="outside right upper",
        fontsize=8,
        frameon=False,
    )
    fig.suptitle(title, fontsize=11)
    return fig


def _frame_3d(ax3: Any, positions_m: FloatArray, reference_m: FloatArray) -> None:
    """Equal x-y scale; z at least a fifth of the horizontal extent, so a flat flight is not
    stretched into noise."""
    pts = [a.reshape(-1, 3) for a in (positions_m, reference_m) if a.size]
    if not pts:
        return
    allp = np.concatenate(pts, axis=0)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    centre = (lo + hi) / 2.0
    half_xy = max(float((hi - lo)[:2].max()) / 2.0, 1.0) * 1.05
    half_z = max(float(hi[2] - lo[2]) / 2.0 * 1.05, half_xy / 5.0)
    ax3.set_xlim(centre[0] - half_xy, centre[0] + half_xy)
    ax3.set_ylim(centre[1] - half_xy, centre[1] + half_xy)
    ax3.set_zlim(centre[2] - half_z, centre[2] + half_z)
    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5 if axis is not ax3.zaxis else 4))
    ax3.set_box_aspect((1.0, 1.0, max(min(half_z / half_xy, 1.0), 0.25)), zoom=0.92)


# --------------------------------------------------------------------------------------------
# A whole recording


def figures(series: RunSeries) -> dict[str, Figure]:
    """Every figure of :data:`FIGURE_NAMES` that ``series`` has data for, by name."""
    s = series
    out: dict[str, Figure] = {}
    tel = s.has_telemetry
    out["position_error"] = plot_position_error(
        s.t_s,
        s.formation_error_m,
        telemetry_t_s=s.telemetry_t_s if tel else None,
        e1_m=s.error[:, :, 0:3] if tel else None,
        marks=s.marks,
        title=s.title("Position error"),
    )
    if tel:
        out["state_error"] = plot_state_error(
            s.telemetry_t_s,
            s.error[:, :, 3:6],
            marks=s.marks,
            title=s.title("Velocity, heading and pitch error"),
        )
    out["control_input"] = plot_control_input(
        s.input_t_s,
        s.inputs_mps2,
        s.a_max_mps2,
        ts_s=s.ts_s,
        marks=s.marks,
        title=s.title("Control input"),
    )
    if tel:
        out["cost"] = plot_cost(
            s.telemetry_t_s,
            s.cost,
            controller=s.controller,
            marks=s.marks,
            title=s.title("Cost function"),
        )
    out["trajectory_3d"] = plot_trajectory_3d(
        s.positions_m,
        s.reference_m,
        t_s=s.t_s,
        marks=s.marks,
        title=s.title("Formation flight trajectory"),
    )
    if tel:
        out["solve_time"] = plot_solve_time(
            s.telemetry_t_s,
            s.solve_ms,
            s.ts_s,
            marks=s.marks,
            title=s.title("Solution time (estimation + control)"),
        )
    return {name: out[name] for name in FIGURE_NAMES if name in out}


def save_figure(fig: Figure, path: Path, *, dpi: int = DPI) -> Path:
    """Write ``fig`` as PNG to ``path`` (parent directories created); returns ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, format="png")
    return path


def plot_recording(path: Path, out_dir: Path) -> list[Path]:
    """Draw the figure set of the recording at ``path`` into ``out_dir/<name>.png``
    (:data:`FIGURE_NAMES`; the telemetry figures only if it has telemetry) and return the files
    written, in :data:`FIGURE_NAMES` order."""
    series = load_series(Path(path))
    return [
        save_figure(fig, Path(out_dir) / f"{name}.png") for name, fig in figures(series).items()
    ]
