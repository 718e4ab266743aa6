"""The analysis report's shape (what ``swarm analyze --json`` prints), as typed structures.

Every field is present in every report: what a recording may lack is ``X | None`` (null in
JSON), never a missing key, so a reader of the report gets a type error from mypy instead of a
KeyError at run time (docs/decisions.md, "Typed results"). The sections are built by
swarm/results/sections.py and swarm/results/constraints.py from one
:class:`~swarm.results.accumulate.Accumulator`; :func:`swarm.results.strict_json.dumps` encodes
them. Units: m, m/s, m/s^2, rad, s; solve times in ms; log times in ns.
"""

from __future__ import annotations

import msgspec

from swarm.core.metrics import Metrics
from swarm.results.accumulate import EventRecord

__all__ = [
    "AgentRow",
    "AnalysisReport",
    "Constraints",
    "CorruptChunk",
    "DamageReport",
    "DelayStats",
    "Events",
    "KindRow",
    "Limit",
    "LinkRow",
    "LinksReport",
    "MessageReport",
    "PartialChunkReport",
    "PublisherRow",
    "RejectionRow",
    "SensorFaultRow",
    "Separation",
    "SolveTimes",
    "Timing",
]


# -- damage ----------------------------------------------------------------------------------


class PartialChunkReport(msgspec.Struct, frozen=True, kw_only=True):
    """The chunk a cut falls in: how much of it was present and read
    (:class:`swarm.recording.damage.PartialChunk`)."""

    offset: int
    compressed_present: int
    compressed_size: int
    uncompressed_size: int
    recovered_bytes: int
    recovered_messages: int
    lost_messages_estimate: int


class CorruptChunk(msgspec.Struct, frozen=True, kw_only=True):
    offset: int
    reason: str
    messages: int | None


class DamageReport(msgspec.Struct, frozen=True, kw_only=True):
    """What the reader could not read (docs/architecture.md, "Offline analysis")."""

    file_size: int
    footer: bool
    data_end: bool
    truncated: bool
    cut_offset: int | None
    cut_record: str | None
    error: str | None
    partial_chunk: PartialChunkReport | None
    corrupt_chunks: list[CorruptChunk]
    undecodable: int
    unknown_schema: int
    unknown_channel: int


# -- messages and links ----------------------------------------------------------------------


class PublisherRow(msgspec.Struct, frozen=True, kw_only=True):
    publisher: str
    published: int
    recorded: int
    lost: int
    duplicated: int


class KindRow(msgspec.Struct, frozen=True, kw_only=True):
    kind: str
    recorded: int
    bytes: int
    lost: int
    duplicated: int


class MessageReport(msgspec.Struct, frozen=True, kw_only=True):
    """Totals over every publisher but the recorder's own notes (as in the run summary)."""

    published: int
    recorded: int
    lost: int
    duplicated: int
    lost_unattributed: int
    undecodable: int
    by_publisher: list[PublisherRow]
    by_kind: list[KindRow]


class DelayStats(msgspec.Struct, frozen=True, kw_only=True):
    """Delays of the delayed messages of a link, s (None without any)."""

    n: int
    p50: float | None
    p90: float | None
    max: float | None


class LinkRow(msgspec.Struct, frozen=True, kw_only=True):
    """One directed link (``source`` -> ``target``), or a kind's total (both None)."""

    kind: str
    source: int | None
    target: int | None
    sent: int
    dropped: int
    lost: int
    link_down: int
    delayed: int
    drop_rate: float | None
    delay_s: DelayStats


class SensorFaultRow(msgspec.Struct, frozen=True, kw_only=True):
    agent: int
    sensor: str
    source: int
    action: str
    count: int


class LinksReport(msgspec.Struct, frozen=True, kw_only=True):
    by_link: list[LinkRow]
    by_kind: list[LinkRow]
    sensor_faults: list[SensorFaultRow]


# -- per agent -------------------------------------------------------------------------------


class SolveTimes(msgspec.Struct, frozen=True, kw_only=True):
    """An agent's solve times, ms (None without telemetry); ``over_budget``: those over Ts."""

    n: int
    p50: float | None
    p99: float | None
    max: float | None
    over_budget: int


class AgentRow(msgspec.Struct, frozen=True, kw_only=True):
    """One UAV's numbers; the error and input ones are None when no truth was recorded."""

    uav: int
    role: str
    error_rms_m: float | None
    error_final_m: float | None
    error_max_m: float | None
    settling_time_s: float | None
    control_effort: float | None
    control_tv: float | None
    solve_ms: SolveTimes
    telemetry: int
    commands: int
    commands_late: int
    """Applied after the step they were made for (realtime: the world's count)."""
    commands_missing: int
    """Steps integrated without this agent's command: its UAV held its input."""
    bundles: int
    plans: int
    cost_mean: float | None
    neighbours_seen_min: int | None


# -- constraints -----------------------------------------------------------------------------


class Limit(msgspec.Struct, frozen=True, kw_only=True):
    """Samples beyond one limit of the vehicle (swarm/results/constraints.py)."""

    limit: float | list[float]
    count: int
    steps: int
    worst: float | None
    worst_step: int | None
    worst_uav: int | None
    worst_axis: str | None
    """``x``, ``y`` or ``z`` for a per-axis limit; None for a scalar one or without a violation."""


class Separation(msgspec.Struct, frozen=True, kw_only=True):
    """Pairs of UAVs closer than the separation threshold; ``worst`` the smallest distance."""

    limit: float
    count: int
    steps: int
    worst: float | None
    worst_step: int | None
    worst_pair: list[int] | None


class Constraints(msgspec.Struct, frozen=True, kw_only=True):
    input_applied: Limit
    rate_applied: Limit
    input_commanded: Limit
    rate_commanded: Limit
    speed_low: Limit
    speed_high: Limit
    gamma: Limit
    separation: Separation

    def named(self) -> list[tuple[str, Limit | Separation]]:
        """(name, entry) of every constraint, in the report's order."""
        return [
            ("input_applied", self.input_applied),
            ("rate_applied", self.rate_applied),
            ("input_commanded", self.input_commanded),
            ("rate_commanded", self.rate_commanded),
            ("speed_low", self.speed_low),
            ("speed_high", self.speed_high),
            ("gamma", self.gamma),
            ("separation", self.separation),
        ]


# -- the report ------------------------------------------------------------------------------


class ValueRow(msgspec.Struct, frozen=True, kw_only=True):
    """One named telemetry value of one agent's controller over the run (``Decision.telemetry``,
    docs/controllers.md): how many periods reported it, and its mean, extremes and last value."""

    uav: int
    name: str
    n: int
    mean: float
    min: float
    max: float
    last: float


class GainRow(msgspec.Struct, frozen=True, kw_only=True):
    """How smoothly one agent's controller chose its gains (the DMPC's k1, k2 of the first
    horizon step, ``Telemetry.gains``; swarm/results/gains.py): over the ``n`` periods that
    reported them, each gain's total variation sum |k(t+1) - k(t)|, its mean step (the total
    variation over n - 1) and its interquartile range [q25, q75]."""

    uav: int
    n: int
    k1_tv: float
    k2_tv: float
    k1_mean_step: float
    k2_mean_step: float
    k1_q25: float
    k1_q75: float
    k2_q25: float
    k2_q75: float


class RejectionRow(msgspec.Struct, frozen=True, kw_only=True):
    """Messages one receiver rejected on one key for one reason (docs/admission.md); the
    receiver ``analysis`` is what the analysis itself set aside."""

    receiver: str
    key: str
    reason: str
    count: int


class Timing(msgspec.Struct, frozen=True, kw_only=True):
    steps_per_s: float | None
    """Steps over the log time from the first ``running`` clock to the last end clock."""
    log_span_s: float | None
    world_wall_s: float | None
    """The world's wall clock at its last clock message, s."""


class Events(msgspec.Struct, frozen=True, kw_only=True):
    counts: dict[str, int]
    timeline: list[EventRecord]


class AnalysisReport(msgspec.Struct, frozen=True, kw_only=True):
    """Everything ``swarm analyze`` knows about a recording."""

    mcap: str
    run_id: str | None
    mode: str | None
    scenario: str
    controller: str
    agents: int
    steps: int
    steps_expected: int
    last_step: int | None
    seed: int
    dt: float
    status: str
    complete: bool
    final_state: str | None
    warnings: list[str]
    damage: DamageReport
    metrics: Metrics | None
    """:func:`swarm.core.metrics.compute_metrics`; None without any truth."""
    timing: Timing
    messages: MessageReport
    other_channels: dict[str, int]
    links: LinksReport
    per_agent: list[AgentRow]
    constraints: Constraints | None
    """None without any truth."""
    degraded: bool
    lost_agents: list[int]
    events: Events
    rejections: list[RejectionRow]
    """Every message rejected, per receiver, key and reason (docs/admission.md)."""
    conflicts: list[str]
    """The keys on which two different messages claimed one step (the run is degraded)."""
    seq_jumps: int
    """Messages whose sequence number jumped too far to be trusted (not counted as lost)."""
    controller_values: list[ValueRow] = msgspec.field(default_factory=list)
    """Each agent's named controller telemetry values, by UAV then name."""
    gain_smoothness: list[GainRow] = msgspec.field(default_factory=list)
    """Each agent's gain total variation and interquartile range, by UAV (agents that reported
    gains only: none for the input search, backstepping's are constant)."""
