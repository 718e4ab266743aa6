"""The analysis report on a terminal (rich tables) and the comparison overlay plot.

``swarm analyze`` prints :func:`report_tables`; ``swarm compare`` prints
:func:`comparison_table` and draws :func:`plot_comparison`. The numbers come from
swarm/results/analysis.py and swarm/results/compare.py (typed, swarm/results/report.py); this
module only presents them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np
from rich.markup import escape
from rich.table import Table
from rich.text import Text

from swarm.core.metrics import separation_text
from swarm.results.analysis import RunAnalysis
from swarm.results.compare import COMPARED
from swarm.results.report import AnalysisReport, Separation


def plot_comparison(analyses: Sequence[RunAnalysis], labels: Sequence[str], path: Path) -> Path:
    """One PNG: the followers' formation error RMS and the leader's tracking error against
    time, one line per recording (log scale when the errors span more than two decades)."""
    from swarm.present.figure_canvas import new_figure, save_figure

    fig = new_figure(9.0, 7.0)
    top, bottom = fig.subplots(2, 1, sharex=True)
    for a, label in zip(analyses, labels, strict=True):
        s = a.series
        if s.t_s.size == 0:
            continue
        top.plot(s.t_s, s.follower_rms_m, label=label, linewidth=1.4)
        bottom.plot(s.t_s, s.errors_m[:, 0], label=label, linewidth=1.4)
    for ax in (top, bottom):
        ax.grid(True, which="both", alpha=0.3)
        lines = [ln for ln in ax.get_lines() if len(ln.get_ydata())]
        values = (
            np.concatenate([np.asarray(ln.get_ydata(), dtype=float) for ln in lines])
            if lines
            else np.zeros(0)
        )
        positive = values[values > 0]
        if positive.size and positive.max() / positive.min() > 100.0:
            ax.set_yscale("log")
    top.set_ylabel("follower formation error RMS (m)")
    top.set_title("Followers: RMS over UAVs 2..N of |p_i - p_1 - d_i|")
    bottom.set_ylabel("leader tracking error (m)")
    bottom.set_title("Leader: |p_1 - p_ref|")
    bottom.set_xlabel("time (s)")
    top.legend(fontsize=8, loc="upper right")
    fig.suptitle("swarm compare: " + ", ".join(labels) if len(labels) <= 3 else "swarm compare")
    save_figure(fig, path, dpi=110)
    return path


# -- tables ----------------------------------------------------------------------------------


def _fmt(value: Any, spec: str = "{:.3f}") -> str:
    if value is None:
        return "-"
    if isinstance(value, float) and math.isinf(value):
        return "inf"
    return spec.format(value)


def comparison_table(analyses: Sequence[RunAnalysis], labels: Sequence[str]) -> Table:
    """The metrics side by side: one row per metric, one column per recording."""
    table = Table(title="swarm compare", header_style="bold")
    table.add_column("metric", style="bold")
    for label in labels:
        # One line per part (scenario/, controller/, seed): narrow columns break between them.
        table.add_column(escape(label.replace("/", "/\n")), justify="right", overflow="fold")
    reports = [a.report for a in analyses]
    table.add_row("agents x steps", *[f"{r.agents} x {r.steps}" for r in reports])
    for name, spec, metric in COMPARED:
        table.add_row(
            name, *[_fmt(None if r.metrics is None else metric(r.metrics), spec) for r in reports]
        )
    table.add_row(
        "solve time p50 / p99 (ms)",
        *[
            "- / -"
            if r.metrics is None
            else f"{_fmt(r.metrics.solve_ms.p50)} / {_fmt(r.metrics.solve_ms.p99)}"
            for r in reports
        ],
    )
    table.add_row(
        "messages lost / published",
        *[f"{r.messages.lost} / {r.messages.published}" for r in reports],
    )
    table.add_row("status", *[str(r.status) for r in reports])
    return table


EVENTS_SHOWN: Final = 40


def report_tables(report: AnalysisReport) -> list[Table]:
    """``swarm analyze``'s tables: summary, per agent, the controllers' named values (if any),
    messages, links, constraints, events, rejected messages (if any)."""
    m = report.metrics
    summary = Table(
        title=escape(f"{report.scenario} - {report.controller} ({report.mcap})"),
        show_header=False,
    )
    summary.add_column("metric", style="bold")
    summary.add_column("value", justify="right")
    msgs = report.messages
    rows = [
        (
            "agents x steps",
            f"{report.agents} x {report.steps} of {report.steps_expected} (Ts = {report.dt} s)",
        ),
        ("seed, mode", f"{report.seed}, {report.mode}"),
        ("status", f"{report.status} (final clock: {report.final_state or 'none'})"),
    ]
    if m is not None:
        solve = m.solve_ms
        rows += [
            ("formation error RMS", f"{m.formation_rms_m:.3f} m"),
            ("formation error RMS, last 5 s", _fmt(m.formation_rms_last5_m, "{:.3f} m")),
            ("formation error, final (max)", f"{m.formation_final_m:.3f} m"),
            ("leader tracking RMS", f"{m.leader_tracking_rms_m:.3f} m"),
            ("settling time (< 0.5 m)", _fmt(m.settling_time_s, "{:.1f} s")),
            ("IAE of the errors", f"{m.iae_m_s:.2f} m s"),
            ("control total variation", f"{m.control_tv:.1f} m/s^2"),
            ("control effort", f"{m.control_effort:.1f} m^2/s^3"),
            ("min separation", separation_text(m)),
            (
                "solve time p50 / p99 / max",
                f"{solve.p50:.3f} / {solve.p99:.3f} / {solve.max:.3f} ms",
            ),
        ]
    rows += [
        (
            "messages published / recorded",
            f"{msgs.published} / {msgs.recorded}",
        ),
        ("lost / duplicated", f"{msgs.lost} / {msgs.duplicated}"),
        ("agents lost", ", ".join(map(str, report.lost_agents)) or "none"),
    ]
    if report.mode != "sim":  # swarm sim logs simulated time: no pacing to measure
        rows.append(("steps per second", _fmt(report.timing.steps_per_s, "{:.1f}")))
    other = report.other_channels
    if other:
        rows.append(("other channels (not decoded)", f"{len(other)}, {sum(other.values())} msgs"))
    for name, value in rows:
        summary.add_row(name, value)
    if report.warnings:
        summary.caption = Text("\n".join(f"warning: {w}" for w in report.warnings), style="yellow")
        summary.caption_justify = "left"
    tables = [summary]

    agents = Table(title="per agent (UAV 1: tracking error against the reference)")
    for col in (
        "UAV",
        "err RMS m",
        "final m",
        "max m",
        "settle s",
        "effort",
        "TV",
        "solve p50 ms",
        "p99",
        "max",
        "over Ts",
        "late cmds",
        "missing",
    ):
        agents.add_column(col, justify="right")
    for a in report.per_agent:
        s = a.solve_ms
        agents.add_row(
            str(a.uav),
            _fmt(a.error_rms_m),
            _fmt(a.error_final_m),
            _fmt(a.error_max_m),
            _fmt(a.settling_time_s, "{:.1f}"),
            _fmt(a.control_effort, "{:.1f}"),
            _fmt(a.control_tv, "{:.1f}"),
            _fmt(s.p50),
            _fmt(s.p99),
            _fmt(s.max),
            str(s.over_budget),
            str(a.commands_late),
            str(a.commands_missing),
        )
    tables.append(agents)
    if report.controller_values:
        tables.append(_values_table(report))
    if report.gain_smoothness:
        tables.append(_gains_table(report))

    publishers = Table(title="messages per publisher (from sequence numbers) and per kind")
    for col in ("publisher / kind", "published", "recorded", "lost", "duplicated", "MB"):
        publishers.add_column(col, justify="right")
    for p in msgs.by_publisher:
        publishers.add_row(
            Text(p.publisher),
            str(p.published),
            str(p.recorded),
            str(p.lost),
            str(p.duplicated),
            "",
        )
    publishers.add_section()
    for k in msgs.by_kind:
        publishers.add_row(
            k.kind,
            "",
            str(k.recorded),
            str(k.lost),
            str(k.duplicated),
            f"{k.bytes / 1e6:.2f}",
        )
    if msgs.lost_unattributed:
        publishers.add_row("(lost, kind unknown)", "", "", str(msgs.lost_unattributed), "", "")
    tables.append(publishers)

    links = report.links
    impaired = [r for r in links.by_link if r.dropped or r.delayed]
    link_table = Table(
        title="links (fault records): every kind; each directed link with an impairment",
        caption=None if len(impaired) <= EVENTS_SHOWN else f"{len(impaired)} links; see --json",
    )
    for col in ("link", "sent", "dropped", "lost", "down", "delayed", "delay p50 s", "p90", "max"):
        link_table.add_column(col, justify="right")
    for r in [*links.by_kind, *impaired[:EVENTS_SHOWN]]:
        name = r.kind if r.source is None else f"{r.kind} {r.source} -> {r.target}"
        d = r.delay_s
        link_table.add_row(
            name,
            str(r.sent),
            str(r.dropped),
            str(r.lost),
            str(r.link_down),
            str(r.delayed),
            _fmt(d.p50),
            _fmt(d.p90),
            _fmt(d.max),
        )
    for f in links.sensor_faults:
        link_table.add_row(
            f"{f.sensor} fault {f.action} (agent {f.agent}, of {f.source})",
            "",
            str(f.count),
            "",
            "",
            "",
            "",
            "",
            "",
        )
    tables.append(link_table)

    constraints = Table(title="constraint violations (vehicle limits of the scenario)")
    for col in ("constraint", "limit", "count", "steps", "worst", "at step", "where"):
        constraints.add_column(col, justify="right")
    for name, c in report.constraints.named() if report.constraints is not None else []:
        limit = c.limit
        if isinstance(c, Separation):
            where = f"UAVs {c.worst_pair[0]}, {c.worst_pair[1]}" if c.worst_pair else ""
        else:
            where = f"UAV {c.worst_uav}" if c.worst_uav else ""
            if c.worst_axis:
                where += f" {c.worst_axis}"
        constraints.add_row(
            name,
            " ".join(f"{x:g}" for x in limit) if isinstance(limit, list) else f"{limit:g}",
            str(c.count),
            str(c.steps),
            _fmt(c.worst, "{:.4g}"),
            _fmt(c.worst_step, "{}"),
            where,
        )
    tables.append(constraints)

    timeline = report.events.timeline
    events = Table(
        title=f"events ({len(timeline)})",
        caption=None
        if len(timeline) <= EVENTS_SHOWN
        else f"first {EVENTS_SHOWN} of {len(timeline)}; all with --json",
    )
    for col in ("step", "t s", "kind", "detail", "source", "publisher"):
        events.add_column(col)
    for e in timeline[:EVENTS_SHOWN]:
        events.add_row(
            str(e.step),
            f"{e.t_s:.2f}",
            *(Text(t) for t in (e.kind, e.detail, e.source, e.publisher)),
        )
    tables.append(events)
    if report.rejections:
        tables.append(_rejections_table(report))
    return tables


def _values_table(report: AnalysisReport) -> Table:
    """The controllers' named telemetry values (docs/controllers.md), one row per UAV and name."""
    table = Table(title="controller values (Decision.telemetry) per agent")
    for col in ("UAV", "name", "periods", "mean", "min", "max", "last"):
        table.add_column(col, justify="left" if col == "name" else "right")
    for v in report.controller_values:
        table.add_row(
            str(v.uav),
            Text(v.name),
            str(v.n),
            *(f"{x:.4g}" for x in (v.mean, v.min, v.max, v.last)),
        )
    return table


def _gains_table(report: AnalysisReport) -> Table:
    """Each agent's gain smoothness (swarm/results/gains.py): total variation, mean step and
    interquartile range of k1 and k2."""
    table = Table(title="gain smoothness per agent (k1, k2 of the first horizon step)")
    for col in (
        "UAV",
        "periods",
        "k1 TV",
        "k1 step",
        "k1 IQR",
        "k2 TV",
        "k2 step",
        "k2 IQR",
    ):
        table.add_column(col, justify="right")
    for g in report.gain_smoothness:
        table.add_row(
            str(g.uav),
            str(g.n),
            f"{g.k1_tv:.2f}",
            f"{g.k1_mean_step:.3f}",
            f"{g.k1_q25:.2f}-{g.k1_q75:.2f}",
            f"{g.k2_tv:.2f}",
            f"{g.k2_mean_step:.3f}",
            f"{g.k2_q25:.2f}-{g.k2_q75:.2f}",
        )
    return table


def _rejections_table(report: AnalysisReport) -> Table:
    """What each receiver refused, per key and reason (docs/admission.md), and the conflicts."""
    notes = []
    if report.seq_jumps:
        notes.append(f"{report.seq_jumps} sequence jumps not counted as lost")
    if report.conflicts:
        notes.append(f"conflicts (the run is degraded): {', '.join(report.conflicts)}")
    table = Table(
        title="messages rejected (per receiver, key and reason)",
        caption="; ".join(notes) or None,
    )
    for col in ("receiver", "key", "reason", "count"):
        table.add_column(col, justify="right" if col == "count" else "left")
    for r in report.rejections:
        table.add_row(Text(r.receiver), Text(r.key), r.reason, str(r.count))
    return table
