"""Offline analysis of a recording, in one streaming pass (``swarm analyze``, ``swarm compare``).

Everything comes from the MCAP file alone (swarm/recording/writer.py describes its layout): the
resolved scenario is its ``config.json`` attachment, the run's outcome its ``run_end`` metadata.
The file is read once, front to back, by the one reader of recordings
(:class:`swarm.recording.reader.RecordingReader`); one chunk of decoded records is alive at a
time. What is kept is small and numeric: per step and UAV the true state, applied and commanded
input (O(steps x agents) floats), per agent its solve times, per publisher a byte per sequence
number, per link a count and its delays, and the events. Nothing else of a message outlives its
handling.

A damaged recording is analysed with the reader's policy (docs/architecture.md, section
"Offline analysis"): a file cut short is analysed as far as it goes (with the whole records of
the chunk the cut falls in that its bytes still allow), a chunk failing its CRC is skipped, and
the reader's damage becomes warnings such as ``recording ends at step 73 of 150: no final clock,
no run_end metadata; file truncated at byte 812345 inside a chunk record (60 % of it present):
212 messages recovered from it, about 310 lost``.

Units: m, m/s, m/s^2, rad, s; solve times in ms; log times in ns.
"""

from __future__ import annotations

import math
import re
from array import array
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
from scipy.spatial import cKDTree

from swarm.core import config as cfg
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
from swarm.core.metrics import compute_metrics, formation_errors, settling_time
from swarm.recording.damage import Damage, NotMcapError, damage_warnings, record_kind
from swarm.recording.layout import (
    CONFIG_ATTACHMENT,
    RECORDER_PUBLISHER,
    RUN_END_METADATA,
    RUN_METADATA,
)
from swarm.recording.reader import Entry, RecordingReader

__all__ = [
    "KINDS",
    "SEPARATION_THRESHOLD_M",
    "AnalysisError",
    "RunAnalysis",
    "Series",
    "analyze_recording",
    "compare_recordings",
    "damage_report",
    "open_entries",
]

SEPARATION_THRESHOLD_M: Final = 1.0
"""Two UAVs closer than this are a separation violation, m."""
TOLERANCE: Final = 1e-9
"""A value beyond its limit by less than this is not a violation (the world's clips are exact,
but a rate u_k - u_{k-1} of two clipped inputs may exceed da_max by an ulp)."""
KINDS: Final = ("clock", "truth", "sensors", "cmd", "plan", "telemetry", "events", "faults")
"""Message kinds, by the last part of the key (``world/faults`` and ``agent/<i>/faults`` are
both ``faults``)."""
END_STATES: Final = ("done", "failed", "interrupted")
_KIND_CODE: Final = {kind: code for code, kind in enumerate(KINDS, start=1)}
_SEQ_CAP: Final = 1 << 26
"""Sequence numbers up to this are tracked in a byte array per publisher; beyond, in a dict."""
_AGENT_IN: Final = re.compile(r"agent/([0-9]+)")
"""The agent of an ``agent_lost`` event's source (its liveliness key)."""


class AnalysisError(Exception):
    """A file that cannot be analysed at all (missing, not an MCAP, no configuration)."""


# -- reading ---------------------------------------------------------------------------------


def open_entries(reader: RecordingReader) -> Iterator[Entry]:
    """The reader's entries, its errors as :class:`AnalysisError` (a file that cannot be read
    or is not MCAP; the reader raises for nothing else)."""
    try:
        return reader.entries()
    except NotMcapError as exc:
        raise AnalysisError(str(exc)) from None
    except OSError as exc:
        raise AnalysisError(f"cannot read {reader.path}: {exc.strerror or exc}") from None


def damage_report(reader: RecordingReader) -> dict[str, Any]:
    """The report's ``damage`` entry, from the reader's damage list (its keys as before the one
    reader: file size, footer and data-end seen, the cut, the cut chunk, the skipped chunks and
    the skipped messages)."""
    damage = reader.damage
    truncated = [d for d in damage if d.kind == "truncated"]
    cut = next((d for d in truncated), None) or next(
        (d for d in damage if d.kind == "unreadable" and d.record not in ("Chunk", "Message")),
        None,
    )
    partial = next((d for d in truncated if d.partial is not None), None)
    undecodable = [d for d in damage if d.kind == "undecodable"]

    def count(items: list[Damage]) -> int:
        return sum(d.messages_lost or 0 for d in items)

    return {
        "file_size": reader.size_bytes,
        "footer": not truncated,
        "data_end": all(d.messages_lost == 0 for d in truncated),
        "truncated": any(d.length is not None for d in truncated),
        "cut_offset": None if cut is None else cut.offset,
        "cut_record": None if cut is None else record_kind(cut.record),
        "error": None if cut is None else cut.detail,
        "partial_chunk": None
        if partial is None or partial.partial is None
        else {"offset": partial.offset, **vars(partial.partial)},
        "corrupt_chunks": [
            {"offset": d.offset, "reason": d.detail, "messages": d.messages_lost}
            for d in damage
            if d.record == "Chunk" and d.kind in ("crc_mismatch", "unreadable")
        ],
        "undecodable": count([d for d in undecodable if "decode" in d.detail]),
        "unknown_schema": count([d for d in undecodable if "decode" not in d.detail]),
        "unknown_channel": count(
            [d for d in damage if d.kind == "unreadable" and d.record == "Message"]
        ),
    }


# -- accumulating ----------------------------------------------------------------------------


class _Sequences:
    """The sequence numbers one publisher's recorded messages carry, one byte each (the kind
    code of the message, 0 = not recorded)."""

    __slots__ = ("duplicated", "far", "kinds", "max_seq", "recorded")

    def __init__(self) -> None:
        self.kinds = bytearray(1024)
        self.far: dict[int, int] = {}
        self.max_seq = -1
        self.recorded = 0
        self.duplicated = 0

    def add(self, seq: int, code: int) -> bool:
        """Note one message; False if its sequence number was seen before (a duplicate)."""
        self.recorded += 1
        if seq > self.max_seq:
            self.max_seq = seq
        if seq >= _SEQ_CAP:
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
        near = np.frombuffer(bytes(self.kinds[: min(published, _SEQ_CAP)]), dtype=np.uint8)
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
class _Link:
    """One directed link of a kind (vision j -> i, plan j -> i, command i -> UAV i)."""

    sent: int = 0
    lost: int = 0
    link_down: int = 0
    delayed: int = 0
    delays_s: list[float] = field(default_factory=list)


@dataclass
class _Agent:
    """One agent's numbers, in compact arrays (8 bytes a value)."""

    solve_ms: array[float] = field(default_factory=lambda: array("d"))
    cost: array[float] = field(default_factory=lambda: array("d"))
    neighbours_seen: array[int] = field(default_factory=lambda: array("q"))
    command_steps: array[int] = field(default_factory=lambda: array("q"))
    commands_mps2: array[float] = field(default_factory=lambda: array("d"))
    """The commanded inputs, three values per command, in command_steps' order."""
    bundles: int = 0
    plans: int = 0


@dataclass
class _Frame:
    t_s: float
    states: FloatArray
    inputs: FloatArray
    reference_m: tuple[float, float, float]


class _Accumulator:
    """Folds the messages of one recording into small arrays and counters."""

    def __init__(self) -> None:
        self.frames: dict[int, _Frame] = {}
        self.agents: dict[int, _Agent] = {}
        self.sequences: dict[str, _Sequences] = {}
        self.kind_of: dict[str, int] = {}
        self.kind_recorded = [0] * (len(KINDS) + 1)
        self.kind_duplicated = [0] * (len(KINDS) + 1)
        self.kind_bytes = [0] * (len(KINDS) + 1)
        self.recorded = 0
        self.links: dict[tuple[str, int, int], _Link] = {}
        self.sensor_faults: dict[tuple[int, str, int, str], int] = {}
        self.events: list[dict[str, Any]] = []
        self.clocks = 0
        self.first_running_ns: int | None = None
        self.last_end_ns: int | None = None
        self.final_state: str | None = None
        self.last_clock_step: int | None = None
        self.last_wall_s: float | None = None
        self.first_log_ns: int | None = None
        self.last_log_ns: int | None = None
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

    def agent(self, i: int) -> _Agent:
        a = self.agents.get(i)
        if a is None:
            a = self.agents[i] = _Agent()
        return a

    def link(self, kind: str, source: int, target: int) -> _Link:
        key = (kind, source, target)
        link = self.links.get(key)
        if link is None:
            link = self.links[key] = _Link()
        return link

    def add(self, key: str, log_ns: int, message: Message, size: int) -> None:
        code = self.kind_of.get(key)
        if code is None:
            code = self.kind_of[key] = _KIND_CODE.get(key.rsplit("/", 1)[-1], 0)
        self.recorded += 1
        self.kind_recorded[code] += 1
        self.kind_bytes[code] += size
        if self.first_log_ns is None:
            self.first_log_ns = log_ns
        self.last_log_ns = log_ns
        seqs = self.sequences.get(message.publisher)
        if seqs is None:
            seqs = self.sequences[message.publisher] = _Sequences()
        if not seqs.add(message.seq, code):
            self.kind_duplicated[code] += 1
        self._handlers[type(message)](log_ns, message)

    def _clock(self, log_ns: int, m: Clock) -> None:
        self.clocks += 1
        self.last_clock_step = m.step
        self.last_wall_s = m.wall_s
        if m.state == "running" and self.first_running_ns is None:
            self.first_running_ns = log_ns
        elif m.state in END_STATES:
            self.last_end_ns = log_ns
            self.final_state = m.state

    def _truth(self, _log_ns: int, m: Truth) -> None:
        self.frames[m.step] = _Frame(
            t_s=m.t_s,
            states=np.array(m.states, dtype=np.float64),
            inputs=np.array(m.inputs_mps2, dtype=np.float64),
            reference_m=m.reference_pos_m,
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

    def _event(self, log_ns: int, m: Event) -> None:
        self.events.append(
            {
                "step": m.step,
                "t_s": m.t_s,
                "kind": m.kind,
                "detail": m.detail,
                "source": m.source,
                "publisher": m.publisher,
                "log_time_ns": log_ns,
            }
        )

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


# -- the analysis ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Series:
    """Per-step time series of one recording (for plots)."""

    t_s: FloatArray
    """(K+1,) simulated time of each recorded step, s."""
    errors_m: FloatArray
    """(K+1, N): column 0 the leader's tracking error, then each follower's formation error, m."""

    @property
    def follower_rms_m(self) -> FloatArray:
        """(K+1,) RMS over the followers of their formation error at each step, m."""
        if self.errors_m.shape[1] < 2:
            return np.zeros(self.errors_m.shape[0])
        rms: FloatArray = np.sqrt(np.mean(self.errors_m[:, 1:] ** 2, axis=1))
        return rms


@dataclass(frozen=True)
class RunAnalysis:
    report: dict[str, Any]
    """Everything, JSON-ready (what ``swarm analyze --json`` prints)."""
    series: Series
    scenario: cfg.Scenario


def _stats(values: Sequence[float], percentiles: Sequence[int]) -> dict[str, float | int | None]:
    out: dict[str, float | int | None] = {"n": len(values)}
    if not values:
        out.update({f"p{p}": None for p in percentiles})
        out["max"] = None
        return out
    a = np.asarray(values, dtype=np.float64)
    for p in percentiles:
        out[f"p{p}"] = float(np.percentile(a, p))
    out["max"] = float(a.max())
    return out


def _limit(
    values: FloatArray, limit: FloatArray | float, *, axes: bool, low: bool = False
) -> dict[str, Any]:
    """Samples of ``values`` (S, N[, 3]) beyond ``limit`` (above it; below it if ``low``):
    how many, at how many steps, and the worst (step index in the array, UAV, axis)."""
    excess = (limit - values) if low else (values - limit)
    with np.errstate(invalid="ignore"):
        beyond = excess > TOLERANCE  # NaN (no command) is never beyond
    out: dict[str, Any] = {
        "limit": limit.tolist() if isinstance(limit, np.ndarray) else limit,
        "count": int(beyond.sum()),
        "steps": int(beyond.reshape(beyond.shape[0], -1).any(axis=1).sum()) if beyond.size else 0,
        "worst": None,
        "worst_step": None,
        "worst_uav": None,
    }
    if axes:
        out["worst_axis"] = None
    if out["count"]:
        filled = np.where(np.isnan(excess), -np.inf, excess)
        where = np.unravel_index(int(np.argmax(filled)), filled.shape)
        out["worst"] = float(values[where])
        out["worst_step"] = int(where[0])
        out["worst_uav"] = int(where[1]) + 1
        if axes:
            out["worst_axis"] = "xyz"[int(where[2])]
    return out


def _separation(positions: FloatArray, steps: Sequence[int], threshold_m: float) -> dict[str, Any]:
    out: dict[str, Any] = {
        "limit": threshold_m,
        "count": 0,
        "steps": 0,
        "worst": None,
        "worst_step": None,
        "worst_pair": None,
    }
    if positions.shape[1] < 2:
        return out
    best = math.inf
    for k, frame in enumerate(positions):
        tree = cKDTree(frame)
        d, idx = tree.query(frame, k=2)
        j = int(np.argmin(d[:, 1]))
        if d[j, 1] < best:
            best = float(d[j, 1])
            # Two UAVs at one point: the nearest of j may be listed as j itself.
            other = int(idx[j, 1]) if int(idx[j, 1]) != j else int(idx[j, 0])
            pair = sorted((j + 1, other + 1))
            out["worst_step"], out["worst_pair"] = steps[k], pair
        if d[j, 1] < threshold_m:
            out["count"] += len(tree.query_pairs(threshold_m))
            out["steps"] += 1
    out["worst"] = best
    return out


def _constraints(
    scenario: cfg.Scenario,
    states: FloatArray,
    inputs: FloatArray,
    commands: FloatArray,
    steps: Sequence[int],
) -> dict[str, Any]:
    """Limit violations of the vehicle config (swarm/core/config/schema.py), from the true
    states, the applied inputs (what the world's saturation let through) and the commanded
    inputs (what the controllers asked for), each counted per sample (step, UAV[, axis]):

    - ``input_applied`` / ``input_commanded``: |u| > a_max (m/s^2);
    - ``rate_applied``: |u(k) - u(k-1)| > da_max of the applied inputs; ``rate_commanded``:
      |u_cmd(k) - u(k-1)| > da_max, the window the world's saturation clips to (m/s^2);
    - ``speed_low`` / ``speed_high``: v outside [v_min, v_max] (m/s); ``gamma``: |gamma| >
      gamma_max (rad); ``separation``: pairs of UAVs closer than SEPARATION_THRESHOLD_M (m).

    ``worst`` is the value furthest beyond its limit (the smallest distance for separation),
    ``worst_step`` its recorded step."""
    v = scenario.vehicle
    a_max = np.asarray(v.a_max_mps2, dtype=np.float64)
    da_max = np.asarray(v.da_max_mps2, dtype=np.float64)
    step_of = np.asarray(steps, dtype=np.int64)
    out: dict[str, Any] = {}
    if states.shape[0]:
        rate = np.abs(np.diff(inputs, axis=0))
        entries = {
            "input_applied": _limit(np.abs(inputs[1:]), a_max, axes=True),
            "rate_applied": _limit(rate, da_max, axes=True),
            "input_commanded": _limit(np.abs(commands), a_max, axes=True),
            "rate_commanded": _limit(np.abs(commands - inputs), da_max, axes=True),
            "speed_low": _limit(states[:, :, 3], v.v_min_mps, axes=False, low=True),
            "speed_high": _limit(states[:, :, 3], v.v_max_mps, axes=False),
            "gamma": _limit(np.abs(states[:, :, 5]), v.gamma_max_rad, axes=False),
        }
        shift = {"input_applied": 1, "rate_applied": 1}
        for name, entry in entries.items():
            if entry["worst_step"] is not None:
                entry["worst_step"] = int(step_of[entry["worst_step"] + shift.get(name, 0)])
            out[name] = entry
        out["separation"] = _separation(states[:, :, :3], steps, SEPARATION_THRESHOLD_M)
    return out


def _load_scenario(reader: RecordingReader) -> cfg.Scenario:
    if reader.config_json is None:
        raise AnalysisError(f"{reader.path}: no {CONFIG_ATTACHMENT} attachment")
    try:
        return cfg.from_json(reader.config_json, source=f"{reader.path}:{CONFIG_ATTACHMENT}")
    except cfg.ScenarioError as exc:
        raise AnalysisError(str(exc)) from None


def _messages(acc: _Accumulator, reader: RecordingReader) -> dict[str, Any]:
    publishers: list[dict[str, Any]] = []
    published = lost = duplicated = 0
    kind_lost = [0] * (len(KINDS) + 1)
    unattributed = 0
    for name in sorted(acc.sequences):
        seqs = acc.sequences[name]
        p, lo, by_kind = seqs.gaps()
        publishers.append(
            {
                "publisher": name,
                "published": p,
                "recorded": seqs.recorded,
                "lost": lo,
                "duplicated": seqs.duplicated,
            }
        )
        if name == RECORDER_PUBLISHER:  # its own notes, as in the run summary
            continue
        published += p
        lost += lo
        duplicated += seqs.duplicated
        for code, n in by_kind.items():
            kind_lost[code] += n
        unattributed += lo - sum(by_kind.values())
    kinds = [
        {
            "kind": kind,
            "recorded": acc.kind_recorded[code],
            "bytes": acc.kind_bytes[code],
            "lost": kind_lost[code],
            "duplicated": acc.kind_duplicated[code],
        }
        for code, kind in enumerate(KINDS, start=1)
        if acc.kind_recorded[code] or kind_lost[code]
    ]
    return {
        "published": published,
        "recorded": acc.recorded,
        "lost": lost,
        "duplicated": duplicated,
        "lost_unattributed": unattributed,
        "undecodable": sum(
            d.messages_lost or 0
            for d in reader.damage
            if d.kind == "undecodable" or (d.kind == "unreadable" and d.record == "Message")
        ),
        "by_publisher": publishers,
        "by_kind": kinds,
    }


def _observers(scenario: cfg.Scenario) -> dict[int, list[int]]:
    """Who receives UAV j's plans: every agent observing j under any of the run's sensing
    graphs (the agents subscribe so; agents/node.py)."""
    edges = {tuple(e) for e in scenario.formation.sensing}
    for change in scenario.faults.topology:
        edges |= {tuple(e) for e in change.sensing}
    out: dict[int, list[int]] = {}
    for observer, target in sorted(edges):
        out.setdefault(int(target), []).append(int(observer))
    return out


def _links(acc: _Accumulator, scenario: cfg.Scenario) -> dict[str, Any]:
    observers = _observers(scenario)
    for j, agent in acc.agents.items():
        if agent.plans:
            for i in observers.get(j, []):
                acc.link("plan", j, i).sent += agent.plans
    rows: list[dict[str, Any]] = []
    totals: dict[str, _Link] = {}
    order = {"vision": 0, "plan": 1, "command": 2}
    for (kind, source, target), link in sorted(
        acc.links.items(), key=lambda item: (order.get(item[0][0], 3), item[0][2], item[0][1])
    ):
        rows.append(_link_row(link, kind=kind, source=source, target=target))
        total = totals.setdefault(kind, _Link())
        total.sent += link.sent
        total.lost += link.lost
        total.link_down += link.link_down
        total.delayed += link.delayed
        total.delays_s.extend(link.delays_s)
    sensor = [
        {"agent": agent, "sensor": sensor, "source": source, "action": action, "count": n}
        for (agent, sensor, source, action), n in sorted(acc.sensor_faults.items())
    ]
    return {
        "by_link": rows,
        "by_kind": [_link_row(link, kind=kind) for kind, link in totals.items()],
        "sensor_faults": sensor,
    }


def _link_row(
    link: _Link, *, kind: str, source: int | None = None, target: int | None = None
) -> dict[str, Any]:
    row: dict[str, Any] = {"kind": kind}
    if source is not None:
        row["source"], row["target"] = source, target
    dropped = link.lost + link.link_down
    row.update(
        {
            "sent": link.sent,
            "dropped": dropped,
            "lost": link.lost,
            "link_down": link.link_down,
            "delayed": link.delayed,
            "drop_rate": dropped / link.sent if link.sent else None,
            "delay_s": _stats(link.delays_s, (50, 90)),
        }
    )
    return row


def _agents(
    acc: _Accumulator, errors: FloatArray, inputs: FloatArray, ts_s: float, n_agents: int
) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    budget_ms = 1e3 * ts_s
    for i in range(1, n_agents + 1):
        a = acc.agents.get(i, _Agent())
        row: dict[str, Any] = {"uav": i, "role": "leader" if i == 1 else "follower"}
        if errors.shape[0]:
            e = errors[:, i - 1]
            u = inputs[1:, i - 1]
            row.update(
                {
                    "error_rms_m": float(np.sqrt(np.mean(e**2))),
                    "error_final_m": float(e[-1]),
                    "error_max_m": float(e.max()),
                    "settling_time_s": settling_time(e[:, None], ts_s),
                    "control_effort": float((u**2).sum() * ts_s),
                    "control_tv": float(np.abs(np.diff(u, axis=0)).sum()),
                }
            )
        solve = _stats(a.solve_ms, (50, 99))
        solve["over_budget"] = sum(s > budget_ms for s in a.solve_ms)
        row.update(
            {
                "solve_ms": solve,
                "telemetry": len(a.solve_ms),
                "commands": len(a.command_steps),
                "bundles": a.bundles,
                "plans": a.plans,
                "cost_mean": float(np.mean(a.cost)) if a.cost else None,
                "neighbours_seen_min": min(a.neighbours_seen) if a.neighbours_seen else None,
            }
        )
        out.append(row)
    return out


def _warnings(
    reader: RecordingReader,
    acc: _Accumulator,
    *,
    last_step: int | None,
    expected: int,
) -> list[str]:
    missing: list[str] = []
    if acc.final_state is None:
        missing.append("no final clock")
    if RUN_END_METADATA not in reader.metadata:
        missing.append(f"no {RUN_END_METADATA} metadata")
    damage = damage_warnings(reader.damage)
    out: list[str] = []
    if missing or last_step is None or last_step < expected:
        where = "no step" if last_step is None else f"step {last_step}"
        tail = "; ".join(part for part in (", ".join(missing), *damage) if part)
        out.append(f"recording ends at {where} of {expected}" + (f": {tail}" if tail else ""))
    else:
        out.extend(damage)
    if acc.final_state in ("failed", "interrupted"):
        out.append(f"the run ended {acc.final_state!r}")
    end = reader.metadata.get(RUN_END_METADATA, {})
    status = end.get("status")
    if status is not None and status != "ok":
        error = end.get("error")
        out.append(f"run_end status {status!r}" + (f": {error}" if error else ""))
    return out


def analyze_recording(path: str | Path) -> RunAnalysis:
    """Analyse one recording in a single streaming pass.

    The ``metrics`` are :func:`swarm.core.metrics.compute_metrics` of the recorded truth and
    telemetry: the same numbers ``swarm sim --json`` and ``swarm run --json`` print for the
    run. Raises :class:`AnalysisError` for a file that is not a readable recording of ours.
    """
    reader = RecordingReader(path)
    acc = _Accumulator()
    for key, log_ns, message, size in open_entries(reader):
        acc.add(key, log_ns, message, size)
    scenario = _load_scenario(reader)
    n = scenario.n_agents
    ts = scenario.time.ts_s
    steps = sorted(acc.frames)
    frames = [acc.frames[k] for k in steps]
    if frames:
        states = np.stack([f.states for f in frames])
        inputs = np.stack([f.inputs for f in frames])
        reference = np.array([f.reference_m for f in frames], dtype=np.float64)
        t_s = np.array([f.t_s for f in frames], dtype=np.float64)
    else:
        states, inputs = np.zeros((0, n, 6)), np.zeros((0, n, 3))
        reference, t_s = np.zeros((0, 3)), np.zeros(0)
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    solve = [s for i in sorted(acc.agents) for s in acc.agents[i].solve_ms]
    if frames:
        metrics: dict[str, Any] = compute_metrics(
            positions_m=states[:, :, :3],
            reference_m=reference,
            inputs_mps2=inputs[1:].reshape(-1, n, 3),
            offsets_m=offsets,
            ts_s=ts,
            solve_ms=solve,
        )
        errors = formation_errors(states[:, :, :3], reference, offsets)
    else:
        metrics, errors = {}, np.zeros((0, n))
    commands = np.full(inputs.shape, np.nan)
    row_of = {k: r for r, k in enumerate(steps)}
    for i, agent in acc.agents.items():
        if not 1 <= i <= n:
            continue
        u = np.frombuffer(agent.commands_mps2, dtype=np.float64).reshape(-1, 3)
        for k, row in zip(agent.command_steps, u, strict=True):  # the newest command wins
            r = row_of.get(k)
            if r is not None:
                commands[r, i - 1] = row
    last_step = steps[-1] if steps else None
    run = reader.metadata.get(RUN_METADATA, {})
    end = reader.metadata.get(RUN_END_METADATA)
    stepping_s = (
        (acc.last_end_ns - acc.first_running_ns) / 1e9
        if acc.first_running_ns is not None and acc.last_end_ns is not None
        else None
    )
    steps_done = max(len(frames) - 1, 0)
    kinds = sorted({e["kind"] for e in acc.events})
    lost_agents = sorted(
        {
            int(found.group(1))
            for e in acc.events
            if e["kind"] == "agent_lost" and (found := _AGENT_IN.search(e["source"]))
        }
    )
    report: dict[str, Any] = {
        "mcap": str(path),
        "run_id": run.get("run_id"),
        "mode": run.get("mode"),
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "agents": n,
        "steps": steps_done,
        "steps_expected": scenario.time.steps,
        "last_step": last_step,
        "seed": scenario.seed,
        "dt": ts,
        "status": (end or {}).get("status", "unfinished"),
        "complete": acc.final_state is not None,
        "final_state": acc.final_state,
        "warnings": _warnings(reader, acc, last_step=last_step, expected=scenario.time.steps),
        "damage": damage_report(reader),
        "metrics": metrics,
        "timing": {
            "steps_per_s": steps_done / stepping_s if stepping_s else None,
            "log_span_s": (
                (acc.last_log_ns - acc.first_log_ns) / 1e9
                if acc.first_log_ns is not None and acc.last_log_ns is not None
                else None
            ),
            "world_wall_s": acc.last_wall_s,
        },
        "messages": _messages(acc, reader),
        "other_channels": reader.other_channels,
        "links": _links(acc, scenario),
        "per_agent": _agents(acc, errors, inputs, ts, n),
        "constraints": _constraints(scenario, states, inputs, commands, steps),
        "degraded": bool(lost_agents),
        "lost_agents": lost_agents,
        "events": {
            "counts": {k: sum(1 for e in acc.events if e["kind"] == k) for k in kinds},
            "timeline": acc.events,
        },
    }
    return RunAnalysis(report=report, series=Series(t_s=t_s, errors_m=errors), scenario=scenario)


# -- comparing -------------------------------------------------------------------------------


def _label(report: dict[str, Any]) -> str:
    return f"{report['scenario']}/{report['controller']}/seed{report['seed']}"


def recording_labels(analyses: Sequence[RunAnalysis]) -> list[str]:
    """scenario/controller/seed of each recording; the file name where that is ambiguous."""
    labels = [_label(a.report) for a in analyses]
    names = [Path(a.report["mcap"]).name for a in analyses]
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


COMPARED: Final = (
    ("formation_rms_m", "formation error RMS (m)", "{:.3f}"),
    ("formation_rms_last5_m", "formation error RMS, last 5 s (m)", "{:.3f}"),
    ("formation_final_m", "formation error, final max (m)", "{:.3f}"),
    ("leader_tracking_rms_m", "leader tracking RMS (m)", "{:.3f}"),
    ("settling_time_s", "settling time < 0.5 m (s)", "{:.1f}"),
    ("iae_m_s", "IAE of the errors (m s)", "{:.2f}"),
    ("control_tv", "control total variation (m/s^2)", "{:.1f}"),
    ("control_effort", "control effort (m^2/s^3)", "{:.1f}"),
    ("min_separation_m", "min separation (m)", "{:.2f}"),
)


def compare_recordings(paths: Sequence[str | Path]) -> tuple[list[RunAnalysis], dict[str, Any]]:
    """Analyse each recording; the comparison report (JSON-ready): one entry per recording
    with its label, identity, metrics, message totals and warnings."""
    analyses = [analyze_recording(p) for p in paths]
    labels = recording_labels(analyses)
    entries = []
    for label, a in zip(labels, analyses, strict=True):
        r = a.report
        entries.append(
            {
                "label": label,
                "mcap": r["mcap"],
                "scenario": r["scenario"],
                "controller": r["controller"],
                "seed": r["seed"],
                "agents": r["agents"],
                "steps": r["steps"],
                "dt": r["dt"],
                "status": r["status"],
                "metrics": r["metrics"],
                "messages": {k: r["messages"][k] for k in ("published", "recorded", "lost")},
                "warnings": r["warnings"],
            }
        )
    return analyses, {"recordings": entries}
