"""Offline analysis of a recording, in one streaming pass (``swarm analyze``).

Everything comes from the MCAP file alone (swarm/recording/writer.py describes its layout): the
resolved scenario is its ``config.json`` attachment, the run's outcome its ``run_end`` metadata.
The file is read once, front to back, by the one reader of recordings
(:class:`swarm.recording.reader.RecordingReader`) into an
:class:`~swarm.results.accumulate.Accumulator`; one chunk of decoded records is alive at a time.
The report (:class:`~swarm.results.report.AnalysisReport`) is made of its sections
(swarm/results/sections.py, swarm/results/constraints.py); comparing recordings is
swarm/results/compare.py.

A damaged recording is analysed with the reader's policy (docs/architecture.md, section
"Offline analysis"): a file cut short is analysed as far as it goes (with the whole records of
the chunk the cut falls in that its bytes still allow), a chunk failing its CRC is skipped, and
the reader's damage becomes warnings such as ``recording ends at step 73 of 150: no final clock,
no run_end metadata; file truncated at byte 812345 inside a chunk record (60 % of it present):
212 messages recovered from it, about 310 lost``.

Units: m, m/s, m/s^2, rad, s; solve times in ms; log times in ns.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.truth_series import TruthSeries, truth_metrics
from swarm.recording.layout import RUN_END_METADATA, RUN_METADATA
from swarm.recording.reader import RecordingReader
from swarm.results.accumulate import Accumulator
from swarm.results.constraints import constraints
from swarm.results.gains import gain_rows
from swarm.results.reading import AnalysisError, accumulate, load_scenario
from swarm.results.report import AnalysisReport, Events, Timing
from swarm.results.sections import (
    agent_rows,
    damage_report,
    links_report,
    message_report,
    report_warnings,
    value_rows,
)
from swarm.results.summary import rejection_rows

__all__ = ["AnalysisError", "RunAnalysis", "analyze_recording"]


@dataclass(frozen=True)
class RunAnalysis:
    report: AnalysisReport
    """Everything (``swarm analyze --json`` prints its strict JSON)."""
    series: TruthSeries
    """The recorded trajectory and its errors (for plots)."""
    scenario: cfg.Scenario


def _commands(acc: Accumulator, series: TruthSeries, n: int) -> FloatArray:
    """(K, N, 3) the commanded input of each recorded step and UAV (NaN where none)."""
    commands = np.full(series.inputs_mps2.shape, np.nan)
    row_of = {int(k): r for r, k in enumerate(series.steps)}
    for i, agent in acc.agents.items():
        if not 1 <= i <= n:
            continue
        u = np.frombuffer(agent.commands_mps2, dtype=np.float64).reshape(-1, 3)
        for k, row in zip(agent.command_steps, u, strict=True):  # the newest command wins
            r = row_of.get(k)
            if r is not None:
                commands[r, i - 1] = row
    return commands


def analyze_recording(path: str | Path) -> RunAnalysis:
    """Analyse one recording in a single streaming pass.

    The ``metrics`` are :func:`swarm.core.metrics.compute_metrics` of the recorded truth and
    telemetry: the same numbers ``swarm sim --json`` and ``swarm run --json`` print for the
    run. Raises :class:`AnalysisError` for a file that is not a readable recording of ours.
    """
    reader = RecordingReader(path)
    acc = accumulate(reader)
    scenario = load_scenario(reader)
    n = scenario.n_agents
    ts = scenario.time.ts_s
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    series = acc.series(n_agents=n, offsets_m=offsets)
    steps = [int(k) for k in series.steps]
    last_step = steps[-1] if steps else None
    run = reader.metadata.get(RUN_METADATA, {})
    end = reader.metadata.get(RUN_END_METADATA)
    stepping_s = acc.stepping_s()
    steps_done = max(len(steps) - 1, 0)
    report = AnalysisReport(
        mcap=str(path),
        run_id=run.get("run_id"),
        mode=run.get("mode"),
        scenario=scenario.name,
        controller=scenario.controller.kind,
        agents=n,
        steps=steps_done,
        steps_expected=scenario.time.steps,
        last_step=last_step,
        seed=scenario.seed,
        dt=ts,
        status=(end or {}).get("status", "unfinished"),
        complete=acc.final_state is not None,
        final_state=acc.final_state,
        warnings=report_warnings(reader, acc, last_step=last_step, expected=scenario.time.steps),
        damage=damage_report(reader),
        metrics=truth_metrics(series, offsets_m=offsets, ts_s=ts, solve_ms=acc.solve_ms()),
        timing=Timing(
            steps_per_s=steps_done / stepping_s if stepping_s else None,
            log_span_s=(
                (acc.last_log_ns - acc.first_log_ns) / 1e9
                if acc.first_log_ns is not None and acc.last_log_ns is not None
                else None
            ),
            world_wall_s=acc.last_wall_s,
        ),
        messages=message_report(acc, reader),
        other_channels=reader.other_channels,
        links=links_report(acc, scenario),
        per_agent=agent_rows(acc, series.errors_m, series.inputs_mps2, ts, n),
        constraints=constraints(
            scenario, series.states, series.inputs_mps2, _commands(acc, series, n), steps
        ),
        degraded=acc.degraded(),
        lost_agents=acc.lost_agents(),
        events=Events(counts=acc.event_counts(), timeline=acc.events),
        rejections=rejection_rows(acc.rejection_rows()),
        conflicts=acc.conflict_keys(),
        seq_jumps=acc.seq_jumps(),
        controller_values=value_rows(acc),
        gain_smoothness=gain_rows(acc),
    )
    return RunAnalysis(report=report, series=series, scenario=scenario)
