"""The report's sections built from one :class:`~swarm.results.accumulate.Accumulator`:
``damage``, ``messages``, ``links``, ``per_agent`` and the ``warnings``.

Shapes in swarm/results/report.py; the damage policy behind ``damage`` and the warnings is the
reader's (docs/architecture.md, "Offline analysis").
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.metrics import settling_time
from swarm.recording.damage import Damage, damage_warnings, record_kind
from swarm.recording.layout import RECORDER_PUBLISHER, RUN_END_METADATA
from swarm.recording.reader import RecordingReader
from swarm.results.accumulate import KINDS, Accumulator, AgentNumbers, Link
from swarm.results.report import (
    AgentRow,
    CorruptChunk,
    DamageReport,
    DelayStats,
    KindRow,
    LinkRow,
    LinksReport,
    MessageReport,
    PartialChunkReport,
    PublisherRow,
    SensorFaultRow,
    SolveTimes,
    ValueRow,
)

__all__ = ["agent_rows", "damage_report", "links_report", "message_report", "report_warnings"]


def _percentiles(values: Sequence[float], percentiles: Sequence[int]) -> list[float | None]:
    """The given percentiles of ``values``, then their maximum (all None without values)."""
    if not values:
        return [None] * (len(percentiles) + 1)
    a = np.asarray(values, dtype=np.float64)
    return [*(float(np.percentile(a, p)) for p in percentiles), float(a.max())]


def damage_report(reader: RecordingReader) -> DamageReport:
    """The report's ``damage`` entry, from the reader's damage list: file size, footer and
    data-end seen, the cut, the cut chunk, the skipped chunks and the skipped messages."""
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

    return DamageReport(
        file_size=reader.size_bytes,
        footer=not truncated,
        data_end=all(d.messages_lost == 0 for d in truncated),
        truncated=any(d.length is not None for d in truncated),
        cut_offset=None if cut is None else cut.offset,
        cut_record=None if cut is None else record_kind(cut.record),
        error=None if cut is None else cut.detail,
        partial_chunk=None
        if partial is None or partial.partial is None
        else PartialChunkReport(offset=partial.offset, **vars(partial.partial)),
        corrupt_chunks=[
            CorruptChunk(offset=d.offset, reason=d.detail, messages=d.messages_lost)
            for d in damage
            if d.record == "Chunk" and d.kind in ("crc_mismatch", "unreadable")
        ],
        undecodable=count([d for d in undecodable if "decode" in d.detail]),
        unknown_schema=count([d for d in undecodable if "decode" not in d.detail]),
        unknown_channel=count(
            [d for d in damage if d.kind == "unreadable" and d.record == "Message"]
        ),
    )


def message_report(acc: Accumulator, reader: RecordingReader) -> MessageReport:
    """Published, recorded, lost and duplicated messages, per publisher and per kind."""
    publishers: list[PublisherRow] = []
    published = lost = duplicated = 0
    kind_lost = [0] * (len(KINDS) + 1)
    unattributed = 0
    for name in sorted(acc.sequences):
        seqs = acc.sequences[name]
        p, lo, by_kind = seqs.gaps()
        publishers.append(
            PublisherRow(
                publisher=name,
                published=p,
                recorded=seqs.recorded,
                lost=lo,
                duplicated=seqs.duplicated,
            )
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
        KindRow(
            kind=kind,
            recorded=acc.kind_recorded[code],
            bytes=acc.kind_bytes[code],
            lost=kind_lost[code],
            duplicated=acc.kind_duplicated[code],
        )
        for code, kind in enumerate(KINDS, start=1)
        if acc.kind_recorded[code] or kind_lost[code]
    ]
    return MessageReport(
        published=published,
        recorded=acc.recorded,
        lost=lost,
        duplicated=duplicated,
        lost_unattributed=unattributed,
        undecodable=sum(
            d.messages_lost or 0
            for d in reader.damage
            if d.kind == "undecodable" or (d.kind == "unreadable" and d.record == "Message")
        ),
        by_publisher=publishers,
        by_kind=kinds,
    )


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


def links_report(acc: Accumulator, scenario: cfg.Scenario) -> LinksReport:
    """Sent, dropped and delayed messages per directed link and per kind, and the sensor
    faults (the plans sent on a link are counted here, from the plans each agent sent)."""
    observers = _observers(scenario)
    for j, agent in acc.agents.items():
        if agent.plans:
            for i in observers.get(j, []):
                acc.link("plan", j, i).sent += agent.plans
    rows: list[LinkRow] = []
    totals: dict[str, Link] = {}
    order = {"vision": 0, "plan": 1, "command": 2}
    for (kind, source, target), link in sorted(
        acc.links.items(), key=lambda item: (order.get(item[0][0], 3), item[0][2], item[0][1])
    ):
        rows.append(_link_row(link, kind=kind, source=source, target=target))
        total = totals.setdefault(kind, Link())
        total.sent += link.sent
        total.lost += link.lost
        total.link_down += link.link_down
        total.delayed += link.delayed
        total.delays_s.extend(link.delays_s)
    sensor = [
        SensorFaultRow(agent=agent, sensor=sensor, source=source, action=action, count=n)
        for (agent, sensor, source, action), n in sorted(acc.sensor_faults.items())
    ]
    return LinksReport(
        by_link=rows,
        by_kind=[_link_row(link, kind=kind) for kind, link in totals.items()],
        sensor_faults=sensor,
    )


def _link_row(
    link: Link, *, kind: str, source: int | None = None, target: int | None = None
) -> LinkRow:
    dropped = link.lost + link.link_down
    p50, p90, top = _percentiles(link.delays_s, (50, 90))
    return LinkRow(
        kind=kind,
        source=source,
        target=target,
        sent=link.sent,
        dropped=dropped,
        lost=link.lost,
        link_down=link.link_down,
        delayed=link.delayed,
        drop_rate=dropped / link.sent if link.sent else None,
        delay_s=DelayStats(n=len(link.delays_s), p50=p50, p90=p90, max=top),
    )


def agent_rows(
    acc: Accumulator, errors: FloatArray, inputs: FloatArray, ts_s: float, n_agents: int
) -> list[AgentRow]:
    """One row per UAV: its error and input numbers (errors (K, N), inputs (K, N, 3) as
    recorded), its solve times against the budget Ts, its message counts."""
    out: list[AgentRow] = []
    budget_ms = 1e3 * ts_s
    for i in range(1, n_agents + 1):
        a = acc.agents.get(i, AgentNumbers())
        rms = final = top = settle = effort = tv = None
        if errors.shape[0]:
            e = errors[:, i - 1]
            u = inputs[1:, i - 1]
            rms, final, top = float(np.sqrt(np.mean(e**2))), float(e[-1]), float(e.max())
            settle = settling_time(e[:, None], ts_s)
            effort = float((u**2).sum() * ts_s)
            tv = float(np.abs(np.diff(u, axis=0)).sum())
        p50, p99, slowest = _percentiles(a.solve_ms, (50, 99))
        out.append(
            AgentRow(
                uav=i,
                role="leader" if i == 1 else "follower",
                error_rms_m=rms,
                error_final_m=final,
                error_max_m=top,
                settling_time_s=settle,
                control_effort=effort,
                control_tv=tv,
                solve_ms=SolveTimes(
                    n=len(a.solve_ms),
                    p50=p50,
                    p99=p99,
                    max=slowest,
                    over_budget=sum(s > budget_ms for s in a.solve_ms),
                ),
                telemetry=len(a.solve_ms),
                commands=len(a.command_steps),
                commands_late=a.commands_late,
                commands_missing=a.commands_missing,
                bundles=a.bundles,
                plans=a.plans,
                cost_mean=float(np.mean(a.cost)) if a.cost else None,
                neighbours_seen_min=min(a.neighbours_seen) if a.neighbours_seen else None,
            )
        )
    return out


def report_warnings(
    reader: RecordingReader,
    acc: Accumulator,
    *,
    last_step: int | None,
    expected: int,
) -> list[str]:
    """What a reader of the numbers must know: a run cut short, the reader's damage, a run
    that did not end ``done``, a ``run_end`` status other than ``ok``."""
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


def value_rows(acc: Accumulator) -> list[ValueRow]:
    """One row per agent and named controller value (``Telemetry.values``), by UAV then name."""
    rows = []
    for uav in sorted(acc.agents):
        for name, series in sorted(acc.agents[uav].values.items()):
            values = np.frombuffer(series, dtype=np.float64)
            rows.append(
                ValueRow(
                    uav=uav,
                    name=name,
                    n=int(values.size),
                    mean=float(values.mean()),
                    min=float(values.min()),
                    max=float(values.max()),
                    last=float(values[-1]),
                )
            )
    return rows
