"""The one walk over an MCAP recording's records, tolerant of damage.

Every reader of recordings goes through :class:`Walker` (swarm/recording/reader.py decodes the
messages it yields; swarm/recording/scan.py and recover.py describe and copy a file): one
linear, streaming pass in file order, one chunk of records decompressed at a time. The policy
for a damaged file is written once, in docs/architecture.md, section "Offline analysis", and in
:mod:`swarm.recording.reader`; this module is its record level.

A recording (swarm/recording/writer.py) is one chunked, zstd-compressed MCAP file: header (profile
``swarm``), the ``config.json`` attachment, the ``run`` metadata, then chunks (each holding
schema, channel and message records, followed by its message indexes), the ``run_end``
metadata, DataEnd, the summary section (schemas, channels, statistics, chunk, attachment and
metadata indexes) and the footer.

Two kinds of damage happen to such a file:

- **truncation**: the recorder was killed (SIGKILL, power loss, disk full). The file ends
  somewhere in the data section: no DataEnd, no summary, no footer, maybe half a record at the
  end. Everything before the cut is read. Of a half chunk, the whole records its compressed
  prefix still decompresses to are read too (the bytes the writer wrote, cut, not changed; its
  CRC covers the whole chunk and cannot be checked) and the damage says how many were read and
  about how many lost; any other half record is reported and dropped.
- **corruption**: bytes changed inside a record. A chunk carries the CRC-32 of its uncompressed
  content and an attachment the CRC-32 of the record, so a changed chunk or attachment is
  *detected*: it is reported (:class:`Damage`, with the chunk's offset, its message time range
  and, from the message indexes that follow it, how many messages on which topics were lost)
  and never returned as data. The rest of the file is still read.

Reading: the walk is one linear pass over the records; a valid summary section (its CRC
checked) only preloads the schemas and channels, so that a lost chunk costs only its own messages
(swarm/recording/scan.py describes a file from its summary without walking it). Records are
parsed by swarm/recording/mcapfile.py (the mcap library's parsers, message records split there).
The library's ``StreamReader`` is not used for the walk because it
stops at the first problem: it raises on a truncated record or a CRC mismatch, a generator that
has raised cannot be resumed, and it does not say where in the file it stopped. So the walk over
the top-level records is written here. Every record is ``opcode (1 byte) + length (uint64 LE) +
body``: a damaged body is stepped over by its length and the next record read as usual. When a
record *header* is implausible (unknown opcode, a length running past the end of the data), the
walk resynchronises: it searches forward for the next offset where a record of a kind that may
appear at the top level of the data section starts, whose content checks out (a chunk's CRC, an
attachment's CRC, a metadata or message index record that parses to exactly its length) and that
is followed by another plausible header or the end of the data. Rules that keep corruption from
passing for data (found by flipping bits at random in real recordings):

- Schema, channel and message records are never accepted outside a chunk in a chunked file
  (there is no CRC to trust them by; a message index's opcode 0x07 with one bit flipped reads
  as a 22-byte Message), nor while resynchronising (inside an uncompressed chunk they would be
  found);
- a chunk or attachment whose length field disagrees with its content is read by its content
  if the content's CRC checks out (a corrupted length costs nothing), and a record whose
  content ends before its length says is followed from where the content ends;
- a DataEnd (or Footer) record ends the walk only where the footer says the data section ends
  (or, without a valid footer, where no intact data record follows);
- a lost-message count from message indexes (which carry no CRC) is given only when every index
  record after the chunk parsed to exactly its length; otherwise it is "unknown".
"""

from __future__ import annotations

import contextlib
import math
import re
import struct
from collections.abc import Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final, NamedTuple

from mcap.opcode import Opcode
from mcap.records import Channel, Header, Message, Schema
from mcap.stream_reader import CRCValidationError

from swarm.recording.damage import Damage, DamageKind, PartialChunk
from swarm.recording.layout import MAGIC
from swarm.recording.mcapfile import (
    FOOTER_RECORD,
    HEADER_SIZE,
    KNOWN_OPCODES,
    MAX_LENGTH,
    RECORD_HEADER,
    AttachmentInfo,
    ChannelInfo,
    MalformedError,
    McapFile,
    MetadataInfo,
    SchemaInfo,
    Tail,
    attachment_crc_ok,
    channel_info,
    chunk_check,
    chunk_records,
    is_chunked,
    lost_by_topic,
    opcode_name,
    parse_record,
    read_tail,
    schema_info,
    summary_problem,
)

__all__ = ["ChunkSeen", "Msg", "WalkEvent", "Walker", "open_walk"]

_RELEASE_BYTES: Final = 1 << 20
"""The walk lets the pages it has read go every this many bytes (about a chunk): resident memory
stays bounded by the chunk being read, not by the file."""
_CHUNK_HEAD: Final = struct.Struct("<QQQI")
"""A chunk body's fixed start: message start and end time, uncompressed size, CRC."""
_RESYNC_CHUNKED: Final = frozenset(
    {Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA, Opcode.DATA_END}
)
_RESYNC_UNCHUNKED: Final = _RESYNC_CHUNKED | {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE}
# A record header whose length has its 4 high bytes zero (lengths < 4 GiB): the candidates of a
# resynchronisation (zero-width, so that overlapping candidates are all tried).
_CANDIDATE: Final = re.compile(rb"(?=[\x01-\x0f][\x00-\xff]{4}\x00\x00\x00\x00)", re.DOTALL)

# -- the linear walk -------------------------------------------------------------------------


class Msg(NamedTuple):
    """One intact message record, with its channel."""

    channel: ChannelInfo
    log_time: int
    """ns, the recorder's clock."""
    publish_time: int
    sequence: int
    data: bytes
    offset: int
    """Byte offset of the record (or of the chunk) that holds it."""


@dataclass(frozen=True)
class ChunkSeen:
    """A chunk met by the walk (intact or not)."""

    offset: int
    compression: str
    intact: bool


WalkEvent = (
    Header | SchemaInfo | ChannelInfo | Msg | AttachmentInfo | MetadataInfo | Damage | ChunkSeen
)


@dataclass
class _PendingLoss:
    """A damaged chunk waiting for the message indexes that follow it (to count the loss)."""

    kind: DamageKind
    offset: int
    length: int
    detail: str
    start: int | None
    end: int | None
    counts: dict[int, int] = field(default_factory=dict)
    indexed: bool = False
    exact: bool = True
    """Every message index after it parsed to exactly its length (no corrupted count)."""


@dataclass
class _Orphans:
    """Messages on a channel id whose channel record was never read."""

    count: int
    offset: int
    start: int
    end: int


class Walker:
    """One linear pass over a file's records, tolerant of damage (see the module docstring).

    ``preload``: schemas and channels from a valid summary section, so that messages whose
    channel record was in a damaged chunk are still attributed (they are announced as
    ``SchemaInfo`` / ``ChannelInfo`` events just before their first message, and any never
    used at the end)."""

    def __init__(self, f: McapFile, *, tail: Tail, preload: Any | None) -> None:
        self.f = f
        self.tail = tail
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self._emitted_schemas: set[int] = set()
        self._emitted_channels: set[int] = set()
        self._lost_schema_reported: set[int] = set()
        self._orphans: dict[int, _Orphans] = {}
        self._pending: _PendingLoss | None = None
        self._intact_messages = 0
        self._intact_bytes = 0
        """Messages and uncompressed bytes of the intact chunks (the mean record size)."""
        self.chunked = is_chunked(f, preload)
        """Messages live in chunks (then a Message record outside one is not trusted)."""
        self.limit = f.size
        """End of the data section: the walk stays before it."""
        if preload is not None:
            for s in preload.schemas.values():
                self.schemas[s.id] = schema_info(s)
            for c in preload.channels.values():
                self.channels[c.id] = channel_info(c, self.schemas)

    # -- emission of schemas and channels --

    def _announce_schema(self, schema_id: int, channel: ChannelInfo, offset: int) -> Iterator[Any]:
        if schema_id == 0 or schema_id in self._emitted_schemas:
            return
        schema = self.schemas.get(schema_id)
        if schema is None:
            if schema_id not in self._lost_schema_reported:
                self._lost_schema_reported.add(schema_id)
                yield Damage(
                    kind="unreadable",
                    offset=offset,
                    record="Schema",
                    detail=f"schema id {schema_id} of channel {channel.topic!r} was lost with a "
                    "damaged record: the channel is kept without a schema",
                )
            return
        self._emitted_schemas.add(schema_id)
        yield schema

    def _announce_channel(self, channel_id: int, offset: int) -> Iterator[Any]:
        if channel_id in self._emitted_channels:
            return
        channel = self.channels[channel_id]
        yield from self._announce_schema(channel.schema_id, channel, offset)
        self._emitted_channels.add(channel_id)
        yield channel

    def _on_schema(self, record: Any) -> Iterator[Any]:
        if record.id not in self.schemas:
            self.schemas[record.id] = schema_info(record)
        return iter(())

    def _on_channel(self, record: Any, offset: int) -> Iterator[Any]:
        if record.id not in self.channels:
            self.channels[record.id] = channel_info(record, self.schemas)
        yield from self._announce_channel(record.id, offset)

    def _on_message(self, record: Any, offset: int) -> Iterator[Any]:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            orphan = self._orphans.get(record.channel_id)
            if orphan is None:
                self._orphans[record.channel_id] = _Orphans(
                    1, offset, record.log_time, record.log_time
                )
            else:
                orphan.count += 1
                orphan.start = min(orphan.start, record.log_time)
                orphan.end = max(orphan.end, record.log_time)
            return
        yield from self._announce_channel(channel.id, offset)
        yield Msg(
            channel, record.log_time, record.publish_time, record.sequence, record.data, offset
        )

    # -- damaged chunks --

    def _flush_pending(self) -> Iterator[Any]:
        pending, self._pending = self._pending, None
        if pending is None:
            return
        yield Damage(
            kind=pending.kind,
            offset=pending.offset,
            record="Chunk",
            length=pending.length,
            detail=pending.detail,
            message_start_time=pending.start,
            message_end_time=pending.end,
            messages_lost=sum(pending.counts.values())
            if pending.indexed and pending.exact
            else None,
            lost_by_topic=lost_by_topic(pending.counts, self.channels),
        )

    # -- the walk --

    def events(self) -> Iterator[WalkEvent]:
        f = self.f
        pos = len(MAGIC)
        data_end = False
        cut = False
        # A valid footer says where the data section ends: the walk stops there even if the
        # DataEnd record itself is damaged.
        limit = self.limit = f.size if self.tail.data_end is None else self.tail.data_end
        released = 0
        while pos < limit:
            if pos - released >= _RELEASE_BYTES:
                f.release(released, pos)
                released = pos
            header = f.header_at(pos)
            if header is None:
                yield from self._flush_pending()
                yield Damage(
                    kind="truncated",
                    offset=pos,
                    length=f.size - pos,
                    detail=f"the file ends {f.size - pos} byte(s) into a record header",
                )
                cut = True
                break
            opcode, length = header
            implied = self._implied_length(opcode, pos, length)
            if implied is not None:
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=HEADER_SIZE + implied,
                    record=opcode_name(opcode),
                    messages_lost=0,
                    detail=f"its length field says {length} bytes, its content (CRC intact) "
                    f"{implied}: read by its content",
                )
                length = implied
            end = pos + HEADER_SIZE + length
            if opcode not in KNOWN_OPCODES or end > limit:
                if self._pending is not None:
                    self._pending.indexed = False  # its message indexes may be in the damage
                yield from self._flush_pending()
                looks_real = opcode in KNOWN_OPCODES and length < MAX_LENGTH and limit == f.size
                nxt = self._resync(pos + 1)
                if nxt is None:
                    yield from self._cut(pos, opcode, length, looks_real)
                    cut = True
                    break
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=nxt - pos,
                    detail=f"no valid record header here ({opcode_name(opcode)}, length "
                    f"{length}): {nxt - pos} byte(s) skipped to the next intact record at "
                    f"offset {nxt}",
                )
                pos = nxt
                continue
            if opcode != Opcode.MESSAGE_INDEX:
                yield from self._flush_pending()
            body = f.body(pos, length)
            try:
                consumed = yield from self._record(opcode, body, pos)
            except MalformedError as exc:
                if self._pending is not None:
                    self._pending.indexed = False
                yield from self._flush_pending()
                nxt = end if self._plausible(end) else self._resync(pos + 1)
                skipped = (f.size if nxt is None else nxt) - pos
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=skipped,
                    record=opcode_name(opcode),
                    detail=f"the record does not parse ({exc}): {skipped} byte(s) skipped",
                )
                if nxt is None:
                    cut = True
                    break
                pos = nxt
                continue
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                if self._ends_data(opcode, pos, length):
                    data_end = opcode == Opcode.DATA_END
                    break
                if self._pending is not None:
                    self._pending.indexed = False
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=HEADER_SIZE + length,
                    record=opcode_name(opcode),
                    detail="a record that would end the data section where the data goes on "
                    "(a corrupted opcode?): skipped",
                )
            nxt = self._advance(pos, length, consumed)
            content_end = pos + HEADER_SIZE + consumed
            if nxt not in (end, content_end):
                if self._pending is not None:
                    self._pending.indexed = False
                start = min(end, content_end)
                yield Damage(
                    kind="unreadable",
                    offset=start,
                    length=nxt - start,
                    detail=f"no valid record after the {opcode_name(opcode)} record at offset "
                    f"{pos}: {nxt - start} byte(s) skipped to the next intact record at "
                    f"offset {nxt}",
                )
            pos = nxt
        if not data_end and not cut and self.tail.data_end is not None and pos >= limit:
            data_end = True  # its DataEnd record was damaged (and reported)
        yield from self._flush_pending()
        for cid, orphan in self._orphans.items():
            yield Damage(
                kind="unreadable",
                offset=orphan.offset,
                record="Message",
                detail=f"{orphan.count} message(s) on channel id {cid}, whose Channel record was "
                "lost with a damaged chunk (no summary to name it)",
                message_start_time=orphan.start,
                message_end_time=orphan.end,
                messages_lost=orphan.count,
                lost_by_topic={f"<channel id {cid}>": orphan.count},
            )
        # Whatever the summary declares but the walk never met (channels without intact messages).
        for cid in sorted(self.channels):
            yield from self._announce_channel(cid, f.size)
        if not data_end and not cut:
            yield Damage(
                kind="truncated",
                offset=f.size,
                detail="the file ends between records, before its DataEnd record, summary and "
                "footer (the writer did not finish)",
            )
        elif data_end and self.tail.damage is not None:
            yield self.tail.damage
        elif data_end and not self.tail.footer:
            yield Damage(
                kind="truncated",
                offset=pos,
                length=f.size - pos,
                messages_lost=0,
                detail="the summary section or the footer is cut short (the data section is "
                "complete: nothing is lost)",
            )

    def _ends_data(self, opcode: int, pos: int, length: int) -> bool:
        """Whether a DataEnd (or Footer) record at ``pos`` really ends the data section."""
        f = self.f
        end = pos + HEADER_SIZE + length
        if opcode == Opcode.FOOTER:
            return pos == f.size - len(MAGIC) - FOOTER_RECORD
        if length != 4:
            return False
        if self.tail.data_end is not None:
            return end == self.tail.data_end
        # No valid footer to say where the summary starts: the data section ends here unless an
        # intact data record follows.
        header = f.header_at(end)
        if header is None or header[0] not in _RESYNC_CHUNKED or header[0] == Opcode.DATA_END:
            return True
        if end + HEADER_SIZE + header[1] > f.size:
            return True
        return not self._intact(header[0], f.body(end, header[1]))

    def _cut(self, pos: int, opcode: int, length: int, looks_real: bool) -> Iterator[Any]:
        """The file ends inside the record at ``pos``: its damage, and for a chunk first the
        whole records its compressed prefix still yields (the policy in the module docstring)."""
        present = self.f.size - pos - HEADER_SIZE
        if not looks_real:
            yield Damage(
                kind="unreadable",
                offset=pos,
                length=self.f.size - pos,
                detail=f"no valid record from here to the end of the file "
                f"({opcode_name(opcode)}, length {length})",
            )
            return
        start = end = None
        partial = None
        if opcode == Opcode.CHUNK and present >= 16:
            start, end = struct.unpack_from("<QQ", self.f.buf, pos + HEADER_SIZE)
            partial = yield from self._salvage(pos)
        yield Damage(
            kind="truncated",
            offset=pos,
            length=self.f.size - pos,
            record=opcode_name(opcode),
            detail=f"the file ends inside this record ({present} of {length} body bytes present)",
            message_start_time=start,
            message_end_time=end,
            partial=partial,
        )

    def _salvage(self, pos: int) -> Generator[Any, None, PartialChunk | None]:
        """The whole records of the cut chunk at ``pos`` that its compressed prefix yields."""
        body = bytes(self.f.buf[pos + HEADER_SIZE : self.f.size])
        fixed = _CHUNK_HEAD.size + 4
        if len(body) < fixed:
            return None
        _start, _end, uncompressed_size, _crc = _CHUNK_HEAD.unpack_from(body)
        (name_len,) = struct.unpack_from("<I", body, _CHUNK_HEAD.size)
        if len(body) < fixed + name_len + 8:
            return None
        compression = body[fixed : fixed + name_len].decode("utf-8", "replace")
        (data_len,) = struct.unpack_from("<Q", body, fixed + name_len)
        compressed = body[fixed + name_len + 8 :]
        data = _decompress_prefix(compression, compressed)
        at = messages = sizes = 0
        while at + HEADER_SIZE <= len(data):
            op, size = RECORD_HEADER.unpack_from(data, at)
            if at + HEADER_SIZE + size > len(data):
                break
            try:
                record, _used = parse_record(op, data[at + HEADER_SIZE : at + HEADER_SIZE + size])
            except MalformedError:
                break  # not a record the writer wrote: nothing after it is trusted
            if op == Opcode.MESSAGE:
                messages += 1
                sizes += HEADER_SIZE + size
                yield from self._on_message(record, pos)
            elif op == Opcode.SCHEMA:
                yield from self._on_schema(record)
            elif op == Opcode.CHANNEL:
                yield from self._on_channel(record, pos)
            at += HEADER_SIZE + size
        unread = max(uncompressed_size - at, 0)
        if messages:
            mean = sizes / messages
        elif self._intact_messages:
            mean = self._intact_bytes / self._intact_messages
        else:
            mean = 0.0
        return PartialChunk(
            compressed_present=len(compressed),
            compressed_size=data_len,
            uncompressed_size=uncompressed_size,
            recovered_bytes=at,
            recovered_messages=messages,
            lost_messages_estimate=math.ceil(unread / mean) if mean and unread else 0,
        )

    def _record(self, opcode: int, body: bytes, pos: int) -> Generator[Any, None, int]:
        """Handle one record whose body is all there; returns the bytes its content used."""
        if (opcode == Opcode.HEADER) != (pos == len(MAGIC)):
            raise MalformedError("the first record must be the Header, and only it")
        if opcode == Opcode.CHUNK:
            self.chunked = True
            chunk, used = parse_record(opcode, body)
            start, end = chunk.message_start_time, chunk.message_end_time
            try:
                records = chunk_records(chunk)
            except (CRCValidationError, MalformedError) as exc:
                crc = isinstance(exc, CRCValidationError)
                self._pending = _PendingLoss(
                    kind="crc_mismatch" if crc else "unreadable",
                    offset=pos,
                    length=HEADER_SIZE + len(body),
                    detail=(
                        f"the chunk's CRC does not match its content ({exc}): its data is skipped"
                        if crc
                        else f"the chunk {exc}: its data is skipped"
                    ),
                    start=start,
                    end=end,
                )
                yield ChunkSeen(pos, chunk.compression, intact=False)
                return used
            yield ChunkSeen(pos, chunk.compression, intact=True)
            channels, announced = self.channels, self._emitted_channels
            messages = 0
            for record in records:
                if type(record) is Message:
                    messages += 1
                    channel = channels.get(record.channel_id)
                    if channel is not None and channel.id in announced:  # the common case
                        yield Msg(
                            channel,
                            record.log_time,
                            record.publish_time,
                            record.sequence,
                            record.data,
                            pos,
                        )
                    else:
                        yield from self._on_message(record, pos)
                elif isinstance(record, Schema):
                    yield from self._on_schema(record)
                elif isinstance(record, Channel):
                    yield from self._on_channel(record, pos)
            if messages:
                self._intact_messages += messages
                self._intact_bytes += chunk.uncompressed_size
            return used
        if opcode == Opcode.MESSAGE_INDEX:
            index, used = parse_record(opcode, body)
            if self._pending is not None:
                self._pending.indexed = True
                self._pending.exact = self._pending.exact and used == len(body)
                self._pending.counts[index.channel_id] = len(index.records)
            return used
        if opcode == Opcode.ATTACHMENT:
            if len(body) < 4 or not attachment_crc_ok(body):
                name = ""
                with contextlib.suppress(MalformedError):
                    name = f" {parse_record(opcode, body)[0].name!r}"
                yield Damage(
                    kind="crc_mismatch",
                    offset=pos,
                    length=HEADER_SIZE + len(body),
                    record="Attachment",
                    detail=f"the attachment{name}'s CRC does not match its content: skipped",
                )
                return len(body)
            attachment, used = parse_record(opcode, body)
            yield AttachmentInfo(
                name=attachment.name,
                media_type=attachment.media_type,
                log_time=attachment.log_time,
                create_time=attachment.create_time,
                data=bytes(attachment.data),
                offset=pos,
            )
            return used
        if opcode == Opcode.METADATA:
            metadata, used = parse_record(opcode, body)
            yield MetadataInfo(metadata.name, dict(metadata.metadata), pos)
            return used
        if opcode == Opcode.HEADER:
            header, used = parse_record(opcode, body)
            yield header
            return used
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) and self.chunked:
            # The writer puts these inside chunks; outside one, in a chunked file, there is no
            # CRC to trust them by: most likely a corrupted opcode (a message index's 0x07 with
            # one bit flipped reads as a 22-byte Message).
            raise MalformedError(f"a {opcode_name(opcode)} record outside any chunk")
        if opcode == Opcode.SCHEMA:
            schema, used = parse_record(opcode, body)
            yield from self._on_schema(schema)
            return used
        if opcode == Opcode.CHANNEL:
            channel, used = parse_record(opcode, body)
            yield from self._on_channel(channel, pos)
            return used
        if opcode == Opcode.MESSAGE:
            message, used = parse_record(opcode, body)
            yield from self._on_message(message, pos)
            return used
        # DataEnd, Footer and summary records: nothing to take from them here.
        return len(body)

    def _implied_length(self, opcode: int, pos: int, length: int) -> int | None:
        """The body length a chunk's or attachment's content implies, when it differs from its
        length field and the content checks out against its CRC (None otherwise): a corrupted
        length field then costs nothing."""
        if opcode not in (Opcode.CHUNK, Opcode.ATTACHMENT):
            return None
        buf, base = self.f.buf, pos + HEADER_SIZE
        try:
            if opcode == Opcode.CHUNK:
                (n,) = struct.unpack_from("<I", buf, base + 28)
                (data_len,) = struct.unpack_from("<Q", buf, base + 32 + n)
                implied = 32 + n + 8 + data_len
            else:
                at = base + 16
                (n,) = struct.unpack_from("<I", buf, at)
                at += 4 + n
                (n,) = struct.unpack_from("<I", buf, at)
                at += 4 + n
                (data_len,) = struct.unpack_from("<Q", buf, at)
                implied = at + 8 + data_len + 4 - base
        except struct.error:  # the fields run past the end of the file
            return None
        if implied == length or base + implied > self.limit:
            return None
        return implied if self._intact(opcode, self.f.body(pos, implied)) else None

    def _advance(self, pos: int, length: int, consumed: int) -> int:
        """Where the record after the one at ``pos`` starts.

        Normally at its declared end. A record whose content ends before its declared length
        (the writer never pads) may have a length grown by corruption: then the next record is
        looked for where its content ends, and if neither place holds a plausible record
        header, the walk resynchronises from there."""
        end = pos + HEADER_SIZE + length
        content_end = pos + HEADER_SIZE + consumed
        if consumed < length and self._plausible(content_end):
            return content_end
        if self._plausible(end):
            return end
        nxt = self._resync(min(content_end, end))
        return end if nxt is None else nxt  # None: let the main loop report what is at ``end``

    def _plausible(self, pos: int) -> bool:
        """A plausible record header at ``pos`` within the data section, or its end."""
        if pos == self.limit:
            return True
        header = self.f.header_at(pos)
        if header is None:
            return False
        opcode, length = header
        if opcode not in KNOWN_OPCODES:
            return False
        if length < MAX_LENGTH and pos + HEADER_SIZE + length <= self.limit:
            return True
        return self._implied_length(opcode, pos, length) is not None

    def _resync(self, start: int) -> int | None:
        """The next offset >= ``start`` where an intact record starts (see the module doc)."""
        f = self.f
        allowed = _RESYNC_CHUNKED if self.chunked else _RESYNC_UNCHUNKED
        for match in _CANDIDATE.finditer(f.buf, start, self.limit):
            p = match.start()
            header = f.header_at(p)
            if header is None:
                return None
            opcode, length = header
            end = p + HEADER_SIZE + length
            if opcode not in allowed or end > self.limit:
                continue
            if self._intact(opcode, f.body(p, length)) and self._plausible(end):
                return p
        return None

    @staticmethod
    def _intact(opcode: int, body: bytes) -> bool:
        """A record whose content checks out (stricter than ``_record``: used to resync)."""
        try:
            record, used = parse_record(opcode, body)
            if opcode == Opcode.CHUNK:
                if record.uncompressed_crc == 0:
                    return False
                chunk_check(record)
                return True
            if opcode == Opcode.ATTACHMENT:
                stored = struct.unpack_from("<I", body, len(body) - 4)[0]
                return bool(stored) and attachment_crc_ok(body)
            return bool(used == len(body))
        except (MalformedError, CRCValidationError, struct.error):
            return False


def _decompress_prefix(compression: str, data: bytes) -> bytes:
    """As much of a cut chunk's records as its compressed prefix yields (whole zstd blocks)."""
    try:
        if compression == "zstd":
            import zstandard

            out: bytes = zstandard.ZstdDecompressor().decompressobj().decompress(data)
            return out
        if compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            out = lz4.frame.LZ4FrameDecompressor().decompress(data)
            return out
        if compression == "":
            return data
    except Exception:  # zstd/lz4 errors: data-dependent, nothing of it is used
        return b""
    return b""


def open_walk(source: str | Path | IO[bytes]) -> tuple[McapFile, Walker]:
    """Open a file and the walk over it (its summary preloaded when usable). Raises OSError if
    it cannot be read, NotMcapError if it is not MCAP; the caller closes the file."""
    f = McapFile.open(source)
    try:
        tail = read_tail(f)
        usable = tail.summary is not None and summary_problem(f, tail.summary) is None
        return f, Walker(f, tail=tail, preload=tail.summary if usable else None)
    except BaseException:
        f.close()
        raise
