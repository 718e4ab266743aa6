"""Comparing recordings (``swarm compare``): each analysed alone, then side by side.

One :class:`ComparedRun` per recording with its label, identity, metrics, message totals and
warnings; :data:`COMPARED` names the metrics a comparison shows (docs/architecture.md,
"Offline analysis").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Final

import msgspec

from swarm.core.metrics import Metrics
from swarm.results.analysis import RunAnalysis, analyze_recording
from swarm.results.report import AnalysisReport

__all__ = [
    "COMPARED",
    "ComparedMessages",
    "ComparedRun",
    "Comparison",
    "compare_recordings",
    "recording_labels",
]


def _label(report: AnalysisReport) -> str:
    return f"{report.scenario}/{report.controller}/seed{report.seed}"


def recording_labels(analyses: Sequence[RunAnalysis]) -> list[str]:
    """scenario/controller/seed of each recording; the file name where that is ambiguous."""
    labels = [_label(a.report) for a in analyses]
    names = [Path(a.report.mcap).name for a in analyses]
    out = []
    for label, name in zip(labels, names, strict=True):
        if labels.count(label) == 1:
            out.append(label)
        elif names.count(name) == 1:
            out.append(name)
        else:
            out.append(f"{label} ({name})")
    # Still equal (the same file twice): number them.
    return [f"{lab} #{k + 1}" if out.count(lab) > 1 else lab for k, lab in enumerate(out)]


COMPARED: Final[tuple[tuple[str, str, Callable[[Metrics], float | None]], ...]] = (
    ("formation error RMS (m)", "{:.3f}", lambda m: m.formation_rms_m),
    ("formation error RMS, last 5 s (m)", "{:.3f}", lambda m: m.formation_rms_last5_m),
    ("formation error, final max (m)", "{:.3f}", lambda m: m.formation_final_m),
    ("leader tracking RMS (m)", "{:.3f}", lambda m: m.leader_tracking_rms_m),
    ("settling time < 0.5 m (s)", "{:.1f}", lambda m: m.settling_time_s),
    ("IAE of the errors (m s)", "{:.2f}", lambda m: m.iae_m_s),
    ("control total variation (m/s^2)", "{:.1f}", lambda m: m.control_tv),
    ("control effort (m^2/s^3)", "{:.1f}", lambda m: m.control_effort),
    ("min separation (m)", "{:.2f}", lambda m: m.min_separation_m),
)
"""(row name, format, the metric) of each compared metric."""


class ComparedMessages(msgspec.Struct, frozen=True, kw_only=True):
    published: int
    recorded: int
    lost: int


class ComparedRun(msgspec.Struct, frozen=True, kw_only=True):
    label: str
    mcap: str
    scenario: str
    controller: str
    seed: int
    agents: int
    steps: int
    dt: float
    status: str
    metrics: Metrics | None
    messages: ComparedMessages
    warnings: list[str]


class Comparison(msgspec.Struct, frozen=True, kw_only=True):
    """What ``swarm compare --json`` prints."""

    recordings: list[ComparedRun]
    plot: str | None = None
    """The overlay plot's path, when one was drawn (``-o``)."""


def compare_recordings(paths: Sequence[str | Path]) -> tuple[list[RunAnalysis], Comparison]:
    """Analyse each recording; the comparison: one entry per recording."""
    analyses = [analyze_recording(p) for p in paths]
    labels = recording_labels(analyses)
    entries = []
    for label, a in zip(labels, analyses, strict=True):
        r = a.report
        entries.append(
            ComparedRun(
                label=label,
                mcap=r.mcap,
                scenario=r.scenario,
                controller=r.controller,
                seed=r.seed,
                agents=r.agents,
                steps=r.steps,
                dt=r.dt,
                status=r.status,
                metrics=r.metrics,
                messages=ComparedMessages(
                    published=r.messages.published,
                    recorded=r.messages.recorded,
                    lost=r.messages.lost,
                ),
                warnings=r.warnings,
            )
        )
    return analyses, Comparison(recordings=entries)
