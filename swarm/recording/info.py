"""The reports of ``swarm log info`` and ``swarm log recover``, as text and as JSON.

From a :class:`~swarm.recording.scan.ScanResult` (swarm/recording/scan.py) and a
:class:`~swarm.recording.recover.RecoverResult` (swarm/recording/recover.py).
"""

from __future__ import annotations

from typing import Any

from swarm.recording.damage import damage_dict, format_time
from swarm.recording.layout import CONFIG_ATTACHMENT, RUN_END_METADATA, RUN_METADATA
from swarm.recording.recover import RECOVERED_METADATA, RecoverResult
from swarm.recording.scan import ScanResult

__all__ = ["config_summary", "format_info", "format_recover", "info_dict", "recover_dict"]


def _faults_short(faults: Any) -> str:
    """The non-default parts of a ``faults`` table, in a few words."""
    if not isinstance(faults, dict):
        return "none"
    parts: list[str] = []
    for name, value in faults.items():
        if isinstance(value, dict):
            bits = []
            if value.get("loss_p"):
                bits.append(f"{value.get('loss', 'loss')} p={value['loss_p']:g}")
            if value.get("latency_s"):
                bits.append(f"latency {value['latency_s']:g} s")
            if value.get("jitter_s"):
                bits.append(f"jitter {value['jitter_s']:g} s")
            if bits:
                parts.append(f"{name}: {', '.join(bits)}")
        elif isinstance(value, list) and value:
            parts.append(f"{name} x{len(value)}")
    return "; ".join(parts) or "none"


def _table(config: dict[str, Any], name: str) -> dict[str, Any]:
    """A table of the configuration ({} if it is missing or not a table)."""
    value = config.get(name)
    return value if isinstance(value, dict) else {}


def config_summary(result: ScanResult) -> dict[str, Any] | None:
    """Scenario name, agents, steps, Ts, controller, seed and faults in short (None: no
    configuration attachment)."""
    config = result.config()
    if config is None:
        return None
    time_table, controller = _table(config, "time"), _table(config, "controller")
    offsets = _table(config, "formation").get("offsets_m")
    return {
        "scenario": config.get("name"),
        "agents": len(offsets) if isinstance(offsets, list) else None,
        "steps": time_table.get("steps"),
        "ts_s": time_table.get("ts_s"),
        "controller": controller.get("kind"),
        "seed": config.get("seed"),
        "faults": _faults_short(config.get("faults")),
    }


def info_dict(result: ScanResult) -> dict[str, Any]:
    """The report of ``swarm log info --json``: plain JSON types, the whole configuration."""
    run_end = result.metadata_named(RUN_END_METADATA)
    clock = result.clock
    return {
        "path": str(result.path),
        "size_bytes": result.size_bytes,
        "profile": result.profile,
        "library": result.library,
        "read": result.method,
        "indexed": result.indexed,
        "verified": result.verified,
        "complete": not result.damaged,
        "notes": result.notes,
        "channels": [
            {
                "id": c.id,
                "topic": c.topic,
                "schema": c.schema_name,
                "encoding": c.message_encoding,
                "messages": result.counts.get(c.id, 0),
            }
            for c in sorted(result.channels.values(), key=lambda c: c.topic)
        ],
        "schemas": sorted({s.name for s in result.schemas.values()}),
        "messages": result.message_count,
        "chunks": result.chunk_count,
        "first_log_time_ns": result.first_log_time,
        "last_log_time_ns": result.last_log_time,
        "duration_s": result.duration_s,
        "run": result.metadata_named(RUN_METADATA),
        "run_end": run_end,
        "finalised": run_end is not None,
        "recovered": result.metadata_named(RECOVERED_METADATA),
        "steps": None
        if clock is None
        else {
            "topic": clock.topic,
            "first": clock.first_step,
            "last": clock.last_step,
            "clock_messages": clock.messages,
            "last_state": clock.last_state,
        },
        "attachments": [
            {"name": a.name, "media_type": a.media_type, "bytes": len(a.data)}
            for a in result.attachments
        ],
        "config_summary": config_summary(result),
        "config": result.config(),
        "damage": [damage_dict(d) for d in result.damage],
        "messages_lost": result.messages_lost,
        "losses_unknown": result.losses_unknown,
    }


def _kv(values: dict[str, str]) -> str:
    return " ".join(f"{k}={v}" for k, v in values.items())


def format_info(result: ScanResult) -> str:
    """The report of ``swarm log info``, as text (lines end with a newline)."""
    lines: list[str] = [f"file        {result.path} ({result.size_bytes:,} bytes)"]
    lines.append(f"header      profile {result.profile!r}, library {result.library!r}")
    if not result.damaged:
        state = "complete and indexed" if result.indexed else "complete (no summary index)"
    else:
        kinds = sorted({d.kind for d in result.damage})
        state = f"DAMAGED ({', '.join(kinds)})"
    lines.append(f"state       {state}")
    lines.extend(f"read        {note}" for note in result.notes)
    span = ""
    if result.first_log_time is not None and result.last_log_time is not None:
        span = (
            f"; log time {format_time(result.first_log_time)} .. "
            f"{format_time(result.last_log_time)} ({result.duration_s:.3f} s)"
        )
    lines.append(
        f"messages    {result.message_count:,} in {len(result.channels)} channels, "
        f"{result.chunk_count} chunk(s){span}"
    )
    if result.channels:
        width = max(len(c.topic) for c in result.channels.values())
        swidth = max(len(c.schema_name) for c in result.channels.values())
        lines.append(f"  {'topic':<{width}}  {'schema':<{swidth}}  {'messages':>8}")
        for c in sorted(result.channels.values(), key=lambda c: c.topic):
            lines.append(
                f"  {c.topic:<{width}}  {c.schema_name:<{swidth}}  {result.counts.get(c.id, 0):>8}"
            )
    run = result.metadata_named(RUN_METADATA)
    lines.append(f"run         {_kv(run) if run is not None else 'missing'}")
    run_end = result.metadata_named(RUN_END_METADATA)
    lines.append(
        "run_end     "
        + (_kv(run_end) if run_end is not None else "missing: the recording was not finalised")
    )
    recovered = result.metadata_named(RECOVERED_METADATA)
    if recovered is not None:
        lines.append(
            f"recovered   from {recovered.get('source', '?')}: "
            f"{recovered.get('messages_lost', '?')} message(s) lost; "
            f"{recovered.get('detail', '')}"
        )
    summary = config_summary(result)
    steps_cfg = summary.get("steps") if summary else None
    clock = result.clock
    if clock is None:
        lines.append("steps       no clock messages")
    else:
        of = f" of {steps_cfg} configured" if steps_cfg is not None else ""
        lines.append(
            f"steps       {clock.first_step} .. {clock.last_step}{of} ({clock.messages} clock "
            f"messages, last state {clock.last_state})"
        )
    if summary is None:
        lines.append("config      missing (no intact config.json attachment)")
    else:
        lines.append(
            f"config      {summary['scenario']}: {summary['agents']} agents, "
            f"{summary['steps']} steps (Ts {summary['ts_s']} s), controller "
            f"{summary['controller']}, seed {summary['seed']}, faults: {summary['faults']}"
        )
    others = [a for a in result.attachments if a.name != CONFIG_ATTACHMENT]
    for a in others:
        lines.append(f"attachment  {a.name} ({a.media_type}, {len(a.data):,} bytes)")
    if not result.damage:
        lines.append("damage      none")
    for d in result.damage:
        lines.append(f"damage      {d.describe()}")
        if d.lost_by_topic:
            lost_here = {k: str(v) for k, v in d.lost_by_topic.items()}
            lines.append("              lost: " + _kv(lost_here))
    if result.damaged:
        lost = result.messages_lost
        more = " (and an unknown number more)" if result.losses_unknown else ""
        lines.append(f"lost        {lost} message(s) known{more}; `swarm log recover` rewrites it")
    return "\n".join(lines) + "\n"


def recover_dict(result: RecoverResult) -> dict[str, Any]:
    """What ``swarm log recover --json`` prints: plain JSON types."""
    return {
        "source": str(result.source),
        "output": str(result.output),
        "output_bytes": result.check.size_bytes,
        "messages": result.messages,
        "channels": result.channels,
        "schemas": result.schemas,
        "attachments": result.attachments,
        "metadata": result.metadata,
        "finalised": result.finalised,
        "damage": [damage_dict(d) for d in result.damage],
        "messages_lost": result.messages_lost,
        "losses_unknown": result.losses_unknown,
        "output_chunks": result.check.chunk_count,
    }


def format_recover(result: RecoverResult) -> str:
    """What ``swarm log recover`` did, as text."""
    lines = [f"recovered   {result.source} -> {result.output}"]
    for d in result.damage:
        lines.append(f"damage      {d.describe()}")
    if not result.damage:
        lines.append("damage      none: the copy holds everything")
    more = " (and an unknown number more)" if result.losses_unknown else ""
    lines.append(
        f"written     {result.messages:,} messages on {result.channels} channels, "
        f"{result.schemas} schemas, {result.attachments} attachment(s), {result.metadata} "
        f"metadata record(s) + {RECOVERED_METADATA!r}"
    )
    lines.append(f"lost        {result.messages_lost} message(s) known{more}")
    if not result.finalised:
        lines.append("run_end     missing: the recording was not finalised")
    check = result.check
    lines.append(
        f"output      {check.size_bytes:,} bytes, complete and indexed: {check.chunk_count} "
        f"chunk(s), {check.message_count:,} messages"
    )
    return "\n".join(lines) + "\n"
