"""What a recording holds and what is wrong with it (``swarm log info``): :func:`scan`.

A file with a valid footer and summary (summary CRC checked) is described from its summary and
indexes without walking its records (every chunk is still decompressed, its CRC checked and its
messages decoded unless ``verify=False``); anything else by the one walk of
swarm/recording/walk.py, whose policy for damage is docs/architecture.md's, section "Offline
analysis". Channels of other schemas (``foxglove.*``, anything) are listed and counted, never
decoded (except ``swarm.Clock``, read to say which steps a recording covers).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mcap.opcode import Opcode
from mcap.records import Header, Message
from mcap.stream_reader import CRCValidationError

from swarm.core.messages import Clock, MessageError, decode
from swarm.recording.damage import Damage, losses_unknown, messages_lost
from swarm.recording.layout import CONFIG_ATTACHMENT, MAGIC, RUN_END_METADATA, schema_name
from swarm.recording.mcapfile import (
    HEADER_SIZE,
    AttachmentInfo,
    ChannelInfo,
    MalformedError,
    McapFile,
    MetadataInfo,
    SchemaInfo,
    Tail,
    attachment_crc_ok,
    channel_info,
    chunk_records,
    lost_by_topic,
    parse_record,
    read_tail,
    schema_info,
    summary_problem,
)
from swarm.recording.reader import MessageDecoder
from swarm.recording.walk import ChunkSeen, Msg, Walker

__all__ = ["ClockSpan", "ScanResult", "scan"]

CLOCK_SCHEMA = schema_name(Clock)


@dataclass(frozen=True)
class ClockSpan:
    """The world's clock messages of a recording: which steps it covers."""

    topic: str
    messages: int
    """Intact clock messages."""
    first_step: int
    last_step: int
    last_state: str
    """State of the last clock message: ``running`` (cut short) or a final state (``done``)."""


@dataclass(frozen=True)
class ScanResult:
    """What a file holds (intact parts only) and what is wrong with it."""

    path: Path
    size_bytes: int
    profile: str | None
    """Header profile (``swarm``); None if the header record is missing or unreadable."""
    library: str | None
    method: Literal["summary", "linear"]
    """``summary``: described from the summary section and indexes; ``linear``: every record
    read in file order (no usable summary, or asked for)."""
    indexed: bool
    """The file ends with a valid footer and summary section (chunk indexes, statistics)."""
    verified: bool
    """Every chunk was decompressed and its CRC checked."""
    schemas: dict[int, SchemaInfo]
    channels: dict[int, ChannelInfo]
    counts: dict[int, int]
    """Intact messages per channel id."""
    message_count: int
    """Intact messages in all."""
    first_log_time: int | None
    """ns, earliest log time of an intact message."""
    last_log_time: int | None
    chunk_count: int
    """Chunks found (intact or not)."""
    attachments: list[AttachmentInfo]
    metadata: list[MetadataInfo]
    damage: list[Damage]
    clock: ClockSpan | None
    notes: list[str]
    """How the file was read, in words (e.g. why the summary was not used)."""

    @property
    def damaged(self) -> bool:
        return bool(self.damage)

    @property
    def truncated(self) -> bool:
        return any(d.kind == "truncated" for d in self.damage)

    @property
    def messages_lost(self) -> int:
        """Messages known to be lost (damaged chunks whose message indexes survived)."""
        return messages_lost(self.damage)

    @property
    def losses_unknown(self) -> bool:
        """Some damage lost an unknown number of messages (a cut or unreadable chunk)."""
        return losses_unknown(self.damage)

    @property
    def counts_by_topic(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for cid, channel in self.channels.items():
            out[channel.topic] = out.get(channel.topic, 0) + self.counts.get(cid, 0)
        return out

    @property
    def duration_s(self) -> float | None:
        if self.first_log_time is None or self.last_log_time is None:
            return None
        return (self.last_log_time - self.first_log_time) / 1e9

    def metadata_named(self, name: str) -> dict[str, str] | None:
        """The last metadata record of that name, or None."""
        found = [m.values for m in self.metadata if m.name == name]
        return found[-1] if found else None

    @property
    def finalised(self) -> bool:
        """The recorder wrote its ``run_end`` record (it closed the file)."""
        return self.metadata_named(RUN_END_METADATA) is not None

    @property
    def config_json(self) -> bytes | None:
        """The ``config.json`` attachment (the run's resolved configuration), if intact."""
        for attachment in self.attachments:
            if attachment.name == CONFIG_ATTACHMENT:
                return attachment.data
        return None

    def config(self) -> dict[str, Any] | None:
        """The configuration as a JSON object, or None (missing or not JSON)."""
        raw = self.config_json
        if raw is None:
            return None
        try:
            value = json.loads(raw)
        except ValueError:
            return None
        return value if isinstance(value, dict) else None


# -- scan ------------------------------------------------------------------------------------


def scan(path: str | Path, *, verify: bool = True, linear: bool = False) -> ScanResult:
    """Describe a recording and everything wrong with it.

    A file with a valid footer and summary is described from its summary and indexes (fast:
    messages are not parsed); with ``verify`` (default) every chunk is still decompressed and
    its CRC checked, so that a corrupted chunk is reported. A file without a usable summary
    (truncated, or ``linear=True``) is read record by record. Raises :class:`NotMcapError` for a
    file that is not MCAP at all, OSError if it cannot be read.
    """
    path = Path(path)
    with McapFile.open(path) as f:
        tail = read_tail(f)
        problem = tail.problem if tail.summary is None else summary_problem(f, tail.summary)
        usable = tail.summary is not None and problem is None
        if usable and not linear:
            indexed = _scan_indexed(f, tail.summary, verify=verify)
            if indexed is not None:
                return indexed
            problem = "a damaged chunk has no message indexes to count its loss"
        why = problem or "asked for"
        notes = [f"linear scan of every record ({why})"]
        return _scan_linear(
            f, tail, preload=tail.summary if usable else None, notes=notes, indexed=usable
        )


class ClockTracker:
    def __init__(self) -> None:
        self.topic = ""
        self.count = 0
        self.first: Clock | None = None
        self.last: Clock | None = None

    def add(self, topic: str, data: bytes) -> None:
        try:
            clock = decode(data, Clock)
        except MessageError:
            return
        if self.first is None:
            self.topic = topic
            self.first = clock
        elif topic != self.topic:
            return  # another run's clock: the first one seen is the recording's
        self.count += 1
        self.last = clock

    def span(self, count: int | None = None) -> ClockSpan | None:
        if self.first is None or self.last is None:
            return None
        return ClockSpan(
            topic=self.topic,
            messages=self.count if count is None else count,
            first_step=self.first.step,
            last_step=self.last.step,
            last_state=self.last.state,
        )


def _scan_linear(
    f: McapFile, tail: Tail, *, preload: Any | None, notes: list[str], indexed: bool
) -> ScanResult:
    walker = Walker(f, tail=tail, preload=preload)
    profile = library = None
    counts: dict[int, int] = {}
    first = last = None
    chunks = 0
    attachments: list[AttachmentInfo] = []
    metadata: list[MetadataInfo] = []
    damage: list[Damage] = []
    clock = ClockTracker()
    decoder = MessageDecoder()
    for event in walker.events():
        if isinstance(event, Msg):
            decoder.decode(event)
            cid = event.channel.id
            counts[cid] = counts.get(cid, 0) + 1
            first = event.log_time if first is None else min(first, event.log_time)
            last = event.log_time if last is None else max(last, event.log_time)
            if event.channel.schema_name == CLOCK_SCHEMA:
                clock.add(event.channel.topic, event.data)
        elif isinstance(event, ChunkSeen):
            chunks += 1
        elif isinstance(event, Header):
            profile, library = event.profile, event.library
        elif isinstance(event, AttachmentInfo):
            attachments.append(event)
        elif isinstance(event, MetadataInfo):
            metadata.append(event)
        elif isinstance(event, Damage):
            damage.append(event)
    damage.extend(decoder.damage())
    return ScanResult(
        path=f.path,
        size_bytes=f.size,
        profile=profile,
        library=library,
        method="linear",
        indexed=indexed,
        verified=True,
        schemas=dict(walker.schemas),
        channels=dict(walker.channels),
        counts=counts,
        message_count=sum(counts.values()),
        first_log_time=first,
        last_log_time=last,
        chunk_count=chunks,
        attachments=attachments,
        metadata=metadata,
        damage=damage,
        clock=clock.span(),
        notes=notes,
    )


def _scan_indexed(f: McapFile, summary: Any, *, verify: bool) -> ScanResult | None:
    """The scan from the summary (None: a damaged chunk's loss cannot be counted from it)."""
    notes = ["from the summary section and indexes (fast)"]
    damage: list[Damage] = []
    profile = library = None
    try:
        header, _ = f.record_at(len(MAGIC), Opcode.HEADER)
        profile, library = header.profile, header.library
    except MalformedError as exc:
        damage.append(
            Damage(kind="unreadable", offset=len(MAGIC), record="Header", detail=str(exc))
        )
    schemas = {s.id: schema_info(s) for s in summary.schemas.values()}
    channels = {c.id: channel_info(c, schemas) for c in summary.channels.values()}
    metadata: list[MetadataInfo] = []
    for mi in summary.metadata_indexes:
        try:
            record, _ = f.record_at(mi.offset, Opcode.METADATA)
            metadata.append(MetadataInfo(record.name, dict(record.metadata), mi.offset))
        except MalformedError as exc:
            damage.append(
                Damage(kind="unreadable", offset=mi.offset, record="Metadata", detail=str(exc))
            )
    attachments: list[AttachmentInfo] = []
    for ai in summary.attachment_indexes:
        try:
            record, body = f.record_at(ai.offset, Opcode.ATTACHMENT)
        except MalformedError as exc:
            damage.append(
                Damage(kind="unreadable", offset=ai.offset, record="Attachment", detail=str(exc))
            )
            continue
        if not attachment_crc_ok(body):
            damage.append(
                Damage(
                    kind="crc_mismatch",
                    offset=ai.offset,
                    length=ai.length,
                    record="Attachment",
                    detail=f"the attachment {ai.name!r}'s CRC does not match its content: skipped",
                )
            )
            continue
        attachments.append(
            AttachmentInfo(
                record.name,
                record.media_type,
                record.log_time,
                record.create_time,
                bytes(record.data),
                ai.offset,
            )
        )
    stats = summary.statistics
    counts = {cid: int(n) for cid, n in stats.channel_message_counts.items()}
    chunk_indexes = sorted(summary.chunk_indexes, key=lambda ci: ci.chunk_start_offset)
    bad: set[int] = set()
    if verify:
        notes.append(
            f"{len(chunk_indexes)} chunk(s) decompressed, their CRC checked and their messages "
            "decoded"
        )
        decoder = MessageDecoder()
        for ci in chunk_indexes:
            loss = _check_indexed_chunk(f, ci, channels, decoder)
            if loss is not None and loss.messages_lost is None:
                return None
            if loss is not None:
                damage.append(loss)
                bad.add(ci.chunk_start_offset)
                for cid, n in (_index_counts(f, ci) or {}).items():
                    counts[cid] = counts.get(cid, 0) - n
        undecodable = decoder.damage()
    else:
        notes.append("chunk CRCs not checked")
        undecodable = []
    intact = [ci for ci in chunk_indexes if ci.chunk_start_offset not in bad]
    total = sum(counts.values())
    if bad:
        first = min((ci.message_start_time for ci in intact), default=None)
        last = max((ci.message_end_time for ci in intact), default=None)
    else:
        first = stats.message_start_time if stats.message_count else None
        last = stats.message_end_time if stats.message_count else None
    return ScanResult(
        path=f.path,
        size_bytes=f.size,
        profile=profile,
        library=library,
        method="summary",
        indexed=True,
        verified=verify,
        schemas=schemas,
        channels=channels,
        counts=counts,
        message_count=total,
        first_log_time=first,
        last_log_time=last,
        chunk_count=len(chunk_indexes),
        attachments=attachments,
        metadata=metadata,
        damage=damage + undecodable,
        clock=_indexed_clock(f, intact, channels, counts),
        notes=notes,
    )


def _index_counts(f: McapFile, ci: Any) -> dict[int, int] | None:
    """Messages per channel id in a chunk, from its message index records (None: there are
    none, or one is damaged: message indexes carry no CRC, so a count is trusted only when every
    index record parses to exactly its length and they tile the indexed range)."""
    counts: dict[int, int] = {}
    pos = ci.chunk_start_offset + ci.chunk_length
    end = pos + ci.message_index_length
    while pos < end:
        try:
            index, body = f.record_at(pos, Opcode.MESSAGE_INDEX, exact=True)
        except MalformedError:
            return None
        counts[index.channel_id] = len(index.records)
        pos += HEADER_SIZE + len(body)
    if pos != end or not counts:
        return None
    return counts


def _chunk_by_index(f: McapFile, ci: Any) -> Any:
    """The chunk a chunk index points at, read by the index's length (the summary's CRC vouches
    for it), not by the record's own length field; the opcode must still say Chunk."""
    pos, length = ci.chunk_start_offset, ci.chunk_length
    header = f.header_at(pos)
    if header is None or header[0] != Opcode.CHUNK:
        raise MalformedError(f"no Chunk record at offset {pos}")
    if length < HEADER_SIZE or pos + length > f.size:
        raise MalformedError(f"the chunk at offset {pos} runs past the end of the file")
    chunk, _ = parse_record(Opcode.CHUNK, f.buf[pos + HEADER_SIZE : pos + length])
    return chunk


def _check_indexed_chunk(
    f: McapFile, ci: Any, channels: dict[int, ChannelInfo], decoder: MessageDecoder
) -> Damage | None:
    """The damage of one indexed chunk (None: intact); its messages go through ``decoder``."""
    pos = ci.chunk_start_offset
    try:
        chunk = _chunk_by_index(f, ci)
        for r in chunk_records(chunk):
            if type(r) is Message and (channel := channels.get(r.channel_id)) is not None:
                decoder.decode(Msg(channel, r.log_time, r.publish_time, r.sequence, r.data, pos))
        return None
    except (CRCValidationError, MalformedError) as exc:
        crc = isinstance(exc, CRCValidationError)
        lost = _index_counts(f, ci)
        return Damage(
            kind="crc_mismatch" if crc else "unreadable",
            offset=pos,
            length=ci.chunk_length,
            record="Chunk",
            detail=(
                f"the chunk's CRC does not match its content ({exc}): its data is skipped"
                if crc
                else f"the chunk is unreadable ({exc}): its data is skipped"
            ),
            message_start_time=ci.message_start_time,
            message_end_time=ci.message_end_time,
            messages_lost=sum(lost.values()) if lost else None,
            lost_by_topic=lost_by_topic(lost or {}, channels),
        )


def _indexed_clock(
    f: McapFile, chunk_indexes: list[Any], channels: dict[int, ChannelInfo], counts: dict[int, int]
) -> ClockSpan | None:
    """First and last clock message, from the first and last intact chunk that hold some."""
    clock_ids = [cid for cid, c in sorted(channels.items()) if c.schema_name == CLOCK_SCHEMA]
    if not clock_ids:
        return None
    cid = clock_ids[0]
    holding = [ci for ci in chunk_indexes if cid in ci.message_index_offsets]
    if not holding and chunk_indexes and all(not ci.message_index_offsets for ci in chunk_indexes):
        holding = chunk_indexes  # no message indexes: look into every chunk
    tracker = ClockTracker()
    picked = holding if len(holding) <= 2 else [holding[0], holding[-1]]
    for ci in picked:
        try:
            chunk = _chunk_by_index(f, ci)
            records = chunk_records(chunk)
        except (CRCValidationError, MalformedError):
            continue
        for record in records:
            if isinstance(record, Message) and record.channel_id == cid:
                tracker.add(channels[cid].topic, record.data)
    return tracker.span(count=counts.get(cid, 0))
