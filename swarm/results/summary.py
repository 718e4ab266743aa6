"""The run summary of ``swarm sim`` and ``swarm run`` (what their ``--json`` prints).

``swarm run``'s summary is computed from the recording alone (plus the launcher's timings), in
one streaming pass of the one reader into the same
:class:`~swarm.results.accumulate.Accumulator` as ``swarm analyze``, so the two agree where
they overlap (metrics, message totals, lost agents, degraded). ``swarm sim`` fills the same
structure from its in-process collector. Every field is present; what a run did not measure is
None (docs/decisions.md, "Typed results"). The rule for ``degraded`` is
:data:`swarm.results.accumulate.DEGRADING_EVENTS`.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import numpy as np

from swarm.core import config as cfg
from swarm.core.metrics import Metrics
from swarm.core.truth_series import truth_metrics
from swarm.recording.damage import damage_warnings
from swarm.recording.layout import RECORDER_PUBLISHER, RUN_END_METADATA
from swarm.recording.reader import RecordingReader
from swarm.results.accumulate import Accumulator
from swarm.results.failures import ControllerFailure, controller_failures
from swarm.results.reading import accumulate
from swarm.results.report import RejectionRow

__all__ = [
    "CommandTiming",
    "ExitReport",
    "MessageCounts",
    "RejectionRow",
    "RunSummary",
    "StartupDetail",
    "Transition",
    "summarise",
]


class MessageCounts(msgspec.Struct, frozen=True, kw_only=True):
    """Messages of the run; ``lost`` and ``duplicated`` (from the publishers' sequence
    numbers) are None for ``swarm sim``, whose in-memory bus loses nothing."""

    published: int
    recorded: int
    lost: int | None
    duplicated: int | None


class CommandTiming(msgspec.Struct, frozen=True, kw_only=True):
    """One agent's commands that the world applied late or never had (the world's count at the
    end of the run; docs/protocol.md, "A late, missing or bad command")."""

    agent: int
    late: int
    """Applied one step or more after the step they were made for (realtime)."""
    missing: int
    """Steps integrated without a new command from this live agent: its UAV held its input."""


def command_timing(acc: Accumulator) -> list[CommandTiming]:
    """The agents with a late or missing command, in agent order."""
    return [
        CommandTiming(agent=i, late=a.commands_late, missing=a.commands_missing)
        for i, a in sorted(acc.agents.items())
        if a.commands_late or a.commands_missing
    ]


def rejection_rows(rows: list[tuple[str, str, str, int]]) -> list[RejectionRow]:
    """:meth:`~swarm.results.accumulate.Accumulator.rejection_rows` as typed rows."""
    return [RejectionRow(receiver=r, key=k, reason=why, count=n) for r, k, why, n in rows]


class StartupDetail(msgspec.Struct, frozen=True, kw_only=True):
    """A process missing at a failed start: its log, last lines and likely cause."""

    log: str
    tail: list[str]
    cause: str


Transition = tuple[float, str, str]
"""(seconds since launch, state, why) of one supervisor state change."""


class ExitReport(msgspec.Struct, frozen=True, kw_only=True):
    """How ``swarm run`` ended (the supervisor's report, swarm/run/supervisor.py)."""

    code: int
    outcome: str
    reason: str
    final_state: str
    logs: str | None
    """The kept per-process logs; None once removed (a clean or interrupted run)."""
    processes: dict[str, int | None]
    missing: list[str]
    rejected_fault_requests: int
    transitions: list[Transition]
    startup: dict[str, StartupDetail] | None
    """For a failed start, each missing or exited process; None otherwise."""


class RunSummary(msgspec.Struct, frozen=True, kw_only=True):
    """The summary of one run."""

    scenario: str
    controller: str
    agents: int
    steps: int
    """Steps done (recorded truth messages - 1)."""
    seed: int
    dt: float
    mcap: str
    wall_time_s: float
    steps_per_s: float | None
    """Steps per second of log time while stepping (``swarm run``); None for ``swarm sim``."""
    startup_s: float | None
    """Launch to the first ``running`` clock (``swarm run``), s; None for ``swarm sim``."""
    metrics: Metrics | None
    """None when no truth was recorded."""
    messages: MessageCounts
    degraded: bool | None
    """An event of DEGRADING_EVENTS was recorded (``swarm run``); a controller failed
    (``swarm sim``)."""
    complete: bool | None
    """The recording has the world's final clock (``swarm run``); None for ``swarm sim``."""
    lost_agents: list[int]
    events: dict[str, int] | None
    """Recorded events per kind (``swarm run``); None for ``swarm sim``."""
    status: str | None
    """The recording's ``run_end`` status (``unfinished`` without one, ``no recording (...)``
    for a file that cannot be read); None for ``swarm sim``."""
    warnings: list[str]
    """What the reader could not read of the recording (``swarm run``)."""
    exit: ExitReport | None
    """How ``swarm run`` ended; None for ``swarm sim``."""
    controller_errors: list[ControllerFailure] = msgspec.field(default_factory=list)
    """The agents whose controller failed (swarm/results/failures.py), in agent order."""
    rejections: list[RejectionRow] = msgspec.field(default_factory=list)
    """Every message rejected, per receiver, key and reason (``swarm run``)."""
    conflicts: list[str] = msgspec.field(default_factory=list)
    """The keys on which two different messages claimed one step: the run is degraded."""
    seq_jumps: int = 0
    """Messages whose sequence number jumped too far to be trusted (not counted as lost)."""
    commands: list[CommandTiming] = msgspec.field(default_factory=list)
    """The agents whose commands came late or not at all (a controller slower than the
    period, a stalled agent), in agent order; empty when every command was on time."""


def summarise(
    scenario: cfg.Scenario,
    *,
    out: Path,
    wall_time_s: float,
    launched_ns: int,
) -> RunSummary:
    """The run summary, computed from the recording alone (plus the launcher's timings);
    ``exit`` is the launcher's to fill in."""
    base = RunSummary(
        scenario=scenario.name,
        controller=scenario.controller.kind,
        agents=scenario.n_agents,
        steps=0,
        seed=scenario.seed,
        dt=scenario.time.ts_s,
        mcap=str(out),
        wall_time_s=wall_time_s,
        steps_per_s=None,
        startup_s=None,
        metrics=None,
        messages=MessageCounts(published=0, recorded=0, lost=0, duplicated=0),
        degraded=False,
        complete=None,
        lost_agents=[],
        events={},
        status=None,
        warnings=[],
        exit=None,
    )
    reader = RecordingReader(out)
    try:
        acc = accumulate(reader)
    except Exception as exc:  # missing or unreadable: say so, with what the launcher knows
        cause = exc.__cause__ or exc.__context__ or exc
        return msgspec.structs.replace(base, status=f"no recording ({type(cause).__name__}: {exc})")
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    series = acc.series(n_agents=scenario.n_agents, offsets_m=offsets)
    metrics = truth_metrics(
        series, offsets_m=offsets, ts_s=scenario.time.ts_s, solve_ms=acc.solve_ms()
    )
    steps_done = max(series.t_s.size - 1, 0)
    stepping_s = acc.stepping_s()
    published, lost, duplicated = acc.totals(exclude=RECORDER_PUBLISHER)
    return msgspec.structs.replace(
        base,
        steps=steps_done,
        steps_per_s=steps_done / stepping_s if stepping_s else None,
        startup_s=(
            (acc.first_running_ns - launched_ns) / 1e9 if acc.first_running_ns is not None else None
        ),
        metrics=metrics,
        messages=MessageCounts(
            published=published, recorded=acc.recorded, lost=lost, duplicated=duplicated
        ),
        degraded=acc.degraded(),
        complete=acc.last_end_ns is not None,
        lost_agents=acc.lost_agents(),
        events=acc.event_counts(),
        status=reader.metadata.get(RUN_END_METADATA, {}).get("status", "unfinished"),
        warnings=damage_warnings(reader.damage),
        controller_errors=controller_failures(acc.events),
        rejections=rejection_rows(acc.rejection_rows()),
        conflicts=acc.conflict_keys(),
        seq_jumps=acc.seq_jumps(),
        commands=command_timing(acc),
    )
