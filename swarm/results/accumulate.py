"""The one streaming pass of offline analysis: messages folded into small arrays and counters.

:class:`Accumulator` is handed every entry of :class:`swarm.recording.reader.RecordingReader`
in file order (docs/architecture.md, "Offline analysis"); what it keeps is small and numeric:
per step and UAV the true state, applied and commanded input (O(steps x agents) floats), per
agent its solve times, per publisher a byte per sequence number, per link a count and its
delays, and the events. Nothing else of a message outlives its handling. The analysis report
(swarm/results/analysis.py) and the run summary (swarm/results/summary.py) are both computed
from it, so that they agree where they overlap.

Units: m, m/s, m/s^2, rad, s; solve times in ms; log times in ns.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass, field
from typing import Any, Final

import msgspec
import numpy as np

from swarm.core.admission import (
    COMMANDS_LATE_KIND,
    COMMANDS_MISSING_KIND,
    CONFLICT_KIND,
    REJECTED_KIND,
    SEQ_JUMP_MAX,
    WORLD_PUBLISHER,
    publisher_may_send,
)
from swarm.core.frames import FloatArray
from swarm.core.messages import (
    Clock,
    Command,
    Event,
    Faults,
    Message,
    Plan,
    Sensors,
    Telemetry,
    Truth,
)
from swarm.core.truth_series import TruthSeries, truth_series
from swarm.results.failures import AGENT_IN, CONTROLLER_ERROR

__all__ = [
    "DEGRADING_EVENTS",
    "END_STATES",
    "KINDS",
    "Accumulator",
    "AgentNumbers",
    "EventRecord",
    "Frame",
    "Link",
    "Sequences",
]

KINDS: Final = ("clock", "truth", "sensors", "cmd", "plan", "telemetry", "events", "faults")
"""Message kinds, by the last part of the key (``world/faults`` and ``agent/<i>/faults`` are
both ``faults``)."""
END_STATES: Final = ("done", "failed", "interrupted")
KIND_CODE: Final = {kind: code for code, kind in enumerate(KINDS, start=1)}
SEQ_CAP: Final = 1 << 26
"""Sequence numbers up to this are tracked in a byte array per publisher; beyond, in a dict."""
LOCKSTEP_MISSING_KIND: Final = "command_missing"
"""The world's event of a lockstep step integrated without the command of a live agent (it
had not answered within the step timeout): that agent could not act."""
DEGRADING_EVENTS: Final = frozenset(
    {"agent_lost", CONTROLLER_ERROR, CONFLICT_KIND, LOCKSTEP_MISSING_KIND}
)
"""Event kinds that make a run degraded (``degraded`` of the run summary and of the analysis
report; ``swarm run`` then exits 3): a new kind of failure is one more name here. A realtime
run's late or missing commands are counted, not degrading (a controller slower than the period
is a property of the controller under test, shown per agent). A conflict
(docs/admission.md) degrades the run also when only a rejection count or this analysis saw
it (:meth:`Accumulator.conflict_keys`)."""
ANALYSIS_RECEIVER: Final = "analysis"
"""The receiver named for what the analysis itself set aside (impostors, conflicts)."""


class EventRecord(msgspec.Struct, frozen=True, kw_only=True):
    """One recorded ``events`` message, with its log time (the report's timeline)."""

    step: int
    t_s: float
    kind: str
    detail: str
    source: str
    publisher: str
    log_time_ns: int


class Sequences:
    """The sequence numbers one publisher's recorded messages carry, one byte each (the kind
    code of the message, 0 = not recorded)."""

    __slots__ = ("duplicated", "far", "jumps", "kinds", "max_seq", "recorded")

    def __init__(self) -> None:
        self.kinds = bytearray(1024)
        self.far: dict[int, int] = {}
        self.max_seq = -1
        self.recorded = 0
        self.duplicated = 0
        self.jumps = 0
        """Messages whose seq was more than SEQ_JUMP_MAX beyond the highest so far: counted
        here, never taken as that many lost (docs/admission.md, "Sequence numbers")."""

    def add(self, seq: int, code: int) -> bool:
        """Note one message; False if its sequence number was seen before (a duplicate)."""
        self.recorded += 1
        if seq > self.max_seq + SEQ_JUMP_MAX:
            self.jumps += 1
            return True
        if seq > self.max_seq:
            self.max_seq = seq
        if seq >= SEQ_CAP:
            if seq in self.far:
                self.duplicated += 1
                return False
            self.far[seq] = code
            return True
        kinds = self.kinds
        if seq >= len(kinds):
            kinds.extend(bytes(max(seq + 1, 2 * len(kinds)) - len(kinds)))
        if kinds[seq]:
            self.duplicated += 1
            return False
        kinds[seq] = code
        return True

    def gaps(self) -> tuple[int, int, dict[int, int]]:
        """(published, lost, lost per kind code): a run of missing numbers is a kind's when the
        messages on both sides of it are of that kind and the publisher sends that kind in runs
        (a gap between two commands of an agent that alternates command and telemetry is not
        a command); the others are not attributed."""
        published = self.max_seq + 1
        if published <= 0:
            return 0, 0, {}
        near = np.frombuffer(bytes(self.kinds[: min(published, SEQ_CAP)]), dtype=np.uint8)
        unique = int(np.count_nonzero(near)) + len(self.far)
        lost = published - unique
        by_kind: dict[int, int] = {}
        if lost and not self.far:
            # Kinds this publisher sends in runs (two in a row recorded somewhere): only inside
            # such a run is the kind of a missing message known (the world's sensor bundles).
            same = (near[1:] == near[:-1]) & (near[1:] != 0)
            in_runs = set(np.unique(near[1:][same]).tolist())
            missing = np.concatenate(([False], near == 0, [False]))
            edges = np.flatnonzero(np.diff(missing.astype(np.int8)))
            for a, b in zip(edges[0::2], edges[1::2], strict=True):
                left = int(near[a - 1]) if a > 0 else 0
                right = int(near[b]) if b < near.size else 0
                if left and left == right and left in in_runs:
                    by_kind[left] = by_kind.get(left, 0) + int(b - a)
        return published, lost, by_kind


@dataclass
class Link:
    """One directed link of a kind (vision j -> i, plan j -> i, command i -> UAV i)."""

    sent: int = 0
    lost: int = 0
    link_down: int = 0
    delayed: int = 0
    delays_s: list[float] = field(default_factory=list)


@dataclass
class AgentNumbers:
    """One agent's numbers, in compact arrays (8 bytes a value)."""

    solve_ms: array[float] = field(default_factory=lambda: array("d"))
    cost: array[float] = field(default_factory=lambda: array("d"))
    neighbours_seen: array[int] = field(default_factory=lambda: array("q"))
    command_steps: array[int] = field(default_factory=lambda: array("q"))
    commands_mps2: array[float] = field(default_factory=lambda: array("d"))
    """The commanded inputs, three values per command, in command_steps' order."""
    bundles: int = 0
    plans: int = 0
    commands_late: int = 0
    """Commands the world applied after their step (realtime; the world's end-of-run count)."""
    commands_missing: int = 0
    """Steps the world integrated without this agent's command (the UAV held its input)."""
    values: dict[str, array[float]] = field(default_factory=dict)
    """The controller's named telemetry values (``Telemetry.values``), by name, in step order."""
    gains: array[float] = field(default_factory=lambda: array("d"))
    """(k1, k2) of the first horizon step of each telemetry message that has gains, two values
    each, in step order (the gain smoothness, swarm/results/gains.py)."""


@dataclass
class Frame:
    """The numbers of one ``world/truth`` message (a
    :class:`~swarm.core.truth_series.TruthFrame`), in arrays."""

    step: int
    t_s: float
    states: FloatArray
    inputs_mps2: FloatArray
    reference_pos_m: tuple[float, float, float]


class Accumulator:
    """Folds the messages of one recording into small arrays and counters."""

    def __init__(self) -> None:
        self.frames: dict[int, Frame] = {}
        self.agents: dict[int, AgentNumbers] = {}
        self.sequences: dict[str, Sequences] = {}
        self.kind_of: dict[str, int] = {}
        self.kind_recorded = [0] * (len(KINDS) + 1)
        self.kind_duplicated = [0] * (len(KINDS) + 1)
        self.kind_bytes = [0] * (len(KINDS) + 1)
        self.recorded = 0
        self.links: dict[tuple[str, int, int], Link] = {}
        self.sensor_faults: dict[tuple[int, str, int, str], int] = {}
        self.events: list[EventRecord] = []
        self.clocks = 0
        self.first_running_ns: int | None = None
        """Receipt clock (publish_time, ns) of the first running clock."""
        self.last_end_ns: int | None = None
        """Receipt clock (publish_time, ns) of the last end clock."""
        self._publish_ns = 0
        self.final_state: str | None = None
        self.last_clock_step: int | None = None
        self.last_wall_s: float | None = None
        self.first_log_ns: int | None = None
        self.last_log_ns: int | None = None
        self.rejections: dict[tuple[str, str, str], int] = {}
        """(receiver, key, reason) -> count: the receivers' rejection events (their newest
        running count), and what this analysis set aside (receiver ``analysis``)."""
        self.conflicts: set[str] = set()
        """Keys with a conflict: a ``message_conflict`` event, a conflict count, or two
        different world messages for one step found here."""
        self._key = ""
        self._handlers: dict[type[Message], Any] = {
            Clock: self._clock,
            Truth: self._truth,
            Sensors: self._sensors,
            Command: self._command,
            Plan: self._plan,
            Telemetry: self._telemetry,
            Event: self._event,
            Faults: self._faults,
        }

    def agent(self, i: int) -> AgentNumbers:
        a = self.agents.get(i)
        if a is None:
            a = self.agents[i] = AgentNumbers()
        return a

    def link(self, kind: str, source: int, target: int) -> Link:
        key = (kind, source, target)
        link = self.links.get(key)
        if link is None:
            link = self.links[key] = Link()
        return link

    def add(
        self, key: str, log_ns: int, message: Message, size: int, publish_ns: int | None = None
    ) -> None:
        """Fold one entry in; ``publish_ns`` (its receipt clock, default ``log_ns``) times the
        world's clocks for the throughput and startup (:meth:`stepping_s`)."""
        self._publish_ns = log_ns if publish_ns is None else publish_ns
        code = self.kind_of.get(key)
        if code is None:
            code = self.kind_of[key] = KIND_CODE.get(key.rsplit("/", 1)[-1], 0)
        self.recorded += 1
        self.kind_recorded[code] += 1
        self.kind_bytes[code] += size
        if self.first_log_ns is None:
            self.first_log_ns = log_ns
        self.last_log_ns = log_ns
        if not publisher_may_send(key, message.publisher):
            self._set_aside(key, "impostor")  # recorded, marked; not part of the results
            return
        self._key = key
        seqs = self.sequences.get(message.publisher)
        if seqs is None:
            seqs = self.sequences[message.publisher] = Sequences()
        if not seqs.add(message.seq, code):
            self.kind_duplicated[code] += 1
        self._handlers[type(message)](log_ns, message)

    def _set_aside(self, key: str, reason: str) -> None:
        pair = (ANALYSIS_RECEIVER, key, reason)
        self.rejections[pair] = self.rejections.get(pair, 0) + 1
        if reason == "conflict":
            self.conflicts.add(key)

    def _clock(self, log_ns: int, m: Clock) -> None:
        if m.state == "running" and self.final_state is not None:
            # The world ran on after an end: that end was not the world's (a forgery).
            self._set_aside(self._key, "conflict")
            self.final_state = self.last_end_ns = None
        self.clocks += 1
        self.last_clock_step = m.step
        self.last_wall_s = m.wall_s
        receipt_ns = self._publish_ns  # the recorder's clock at receipt, not simulated time
        if m.state == "running" and self.first_running_ns is None:
            self.first_running_ns = receipt_ns
        elif m.state in END_STATES:
            self.last_end_ns = receipt_ns
            self.final_state = m.state

    def _truth(self, _log_ns: int, m: Truth) -> None:
        first = self.frames.get(m.step)
        if first is not None:  # the first truth of a step is kept; a different one conflicts
            same = np.array_equal(first.states, np.array(m.states, dtype=np.float64))
            self._set_aside(self._key, "duplicate" if same else "conflict")
            return
        self.frames[m.step] = Frame(
            step=m.step,
            t_s=m.t_s,
            states=np.array(m.states, dtype=np.float64),
            inputs_mps2=np.array(m.inputs_mps2, dtype=np.float64),
            reference_pos_m=m.reference_pos_m,
        )

    def _sensors(self, _log_ns: int, m: Sensors) -> None:
        self.agent(m.agent).bundles += 1
        for v in m.vision:
            self.link("vision", v.target, m.agent).sent += 1

    def _command(self, _log_ns: int, m: Command) -> None:
        a = self.agent(m.agent)
        a.command_steps.append(m.step)
        a.commands_mps2.extend(m.u_mps2)
        self.link("command", m.agent, m.agent).sent += 1

    def _plan(self, _log_ns: int, m: Plan) -> None:
        self.agent(m.agent).plans += 1

    def _telemetry(self, _log_ns: int, m: Telemetry) -> None:
        a = self.agent(m.agent)
        a.solve_ms.append(m.solve_ms)
        a.cost.append(m.cost)
        a.neighbours_seen.append(m.neighbours_seen)
        if len(m.gains) >= 2:
            a.gains.extend(m.gains[:2])
        for name, value in m.values.items():
            series = a.values.get(name)
            if series is None:
                series = a.values[name] = array("d")
            series.append(value)

    def _event(self, log_ns: int, m: Event) -> None:
        if m.kind == REJECTED_KIND:
            pair = (m.publisher, m.source, m.reason or "unspecified")
            # A running count (its newest is the total); 0: an older recording, one each.
            seen = self.rejections.get(pair, 0)
            self.rejections[pair] = max(seen, m.count) if m.count else seen + 1
            if m.reason == "conflict":
                self.conflicts.add(m.source)
        elif m.kind == CONFLICT_KIND:
            self.conflicts.add(m.source)
        elif m.kind in (COMMANDS_LATE_KIND, COMMANDS_MISSING_KIND):
            self._command_timing(m)
        self.events.append(
            EventRecord(
                step=m.step,
                t_s=m.t_s,
                kind=m.kind,
                detail=m.detail,
                source=m.source,
                publisher=m.publisher,
                log_time_ns=log_ns,
            )
        )

    def _command_timing(self, m: Event) -> None:
        """The world's end-of-run count of one agent's late or missing commands."""
        found = AGENT_IN.search(m.source)
        if found is None or m.publisher != WORLD_PUBLISHER or m.count < 0:
            return
        a = self.agent(int(found.group(1)))
        if m.kind == COMMANDS_LATE_KIND:
            a.commands_late = max(a.commands_late, m.count)
        else:
            a.commands_missing = max(a.commands_missing, m.count)

    def _faults(self, _log_ns: int, m: Faults) -> None:
        for imp in m.impairments:
            if imp.action in ("lost", "link_down", "delayed") and imp.link != "nav":
                link = self.link(imp.link, imp.source, imp.target)
                if imp.action == "lost":
                    link.lost += 1
                elif imp.action == "link_down":
                    link.link_down += 1
                else:
                    link.delayed += 1
                    link.delays_s.append(imp.delay_s)
            else:
                key = (imp.target, imp.link, imp.source, imp.action)
                self.sensor_faults[key] = self.sensor_faults.get(key, 0) + 1

    # -- what both the report and the summary read ------------------------------------------

    def series(self, *, n_agents: int, offsets_m: FloatArray) -> TruthSeries:
        """The recorded truth as arrays, in step order (the newest frame of a step wins)."""
        frames = [self.frames[k] for k in sorted(self.frames)]
        return truth_series(frames, n_agents=n_agents, offsets_m=offsets_m)

    def solve_ms(self) -> list[float]:
        """Every agent's solve times, agent by agent."""
        return [s for i in sorted(self.agents) for s in self.agents[i].solve_ms]

    def event_counts(self) -> dict[str, int]:
        """Recorded events per kind, kinds in sorted order."""
        counts: dict[str, int] = {}
        for e in self.events:
            counts[e.kind] = counts.get(e.kind, 0) + 1
        return dict(sorted(counts.items()))

    def lost_agents(self) -> list[int]:
        """The agents named by an ``agent_lost`` event, sorted."""
        return sorted(
            {
                int(found.group(1))
                for e in self.events
                if e.kind == "agent_lost" and (found := AGENT_IN.search(e.source))
            }
        )

    def degraded(self) -> bool:
        """Whether an event of :data:`DEGRADING_EVENTS` was recorded or a conflict found."""
        return bool(self.conflicts) or any(e.kind in DEGRADING_EVENTS for e in self.events)

    def conflict_keys(self) -> list[str]:
        """The keys with a conflict, sorted (the summary and the report name them)."""
        return sorted(self.conflicts)

    def rejection_rows(self) -> list[tuple[str, str, str, int]]:
        """(receiver, key, reason, count) of every rejection, sorted."""
        return [(r, k, why, n) for (r, k, why), n in sorted(self.rejections.items())]

    def stepping_s(self) -> float | None:
        """From the first ``running`` clock to the last end clock, by the recorder's clock at
        receipt (publish_time: the wall clock in ``swarm run``; older recordings: log time), s."""
        if self.first_running_ns is None or self.last_end_ns is None:
            return None
        return (self.last_end_ns - self.first_running_ns) / 1e9

    def seq_jumps(self) -> int:
        """Messages whose sequence number jumped too far to be trusted, every publisher."""
        return sum(s.jumps for s in self.sequences.values())

    def totals(self, exclude: str) -> tuple[int, int, int]:
        """(published, lost, duplicated) over every publisher but ``exclude``."""
        published = lost = duplicated = 0
        for name, seqs in self.sequences.items():
            if name != exclude:
                p, lo, _ = seqs.gaps()
                published, lost = published + p, lost + lo
                duplicated += seqs.duplicated
        return published, lost, duplicated
