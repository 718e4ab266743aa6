"""Inspect and repair MCAP recordings, damaged ones included (``swarm log info``, ``log recover``).

A recording (swarm/recording/writer.py) is one chunked, zstd-compressed MCAP file: header (profile
``swarm``), the ``config.json`` attachment, the ``run`` metadata, then chunks (each holding
schema, channel and message records, followed by its message indexes), the ``run_end``
metadata, DataEnd, the summary section (schemas, channels, statistics, chunk, attachment and
metadata indexes) and the footer. Channels of other schemas (``foxglove.*``, anything) are
handled generically: listed, counted and copied, never decoded (except ``swarm.Clock``, read to
say which steps a recording covers).

Two kinds of damage happen to such a file:

- **truncation**: the recorder was killed (SIGKILL, power loss). The file ends somewhere in the
  data section: no DataEnd, no summary, no footer, maybe half a record at the end. Everything
  before the cut is read; the half record is reported and dropped (a half chunk cannot be
  checked against its CRC, so none of it is trusted).
- **corruption**: bytes changed inside a record. A chunk carries the CRC-32 of its uncompressed
  content and an attachment the CRC-32 of the record, so a changed chunk or attachment is
  *detected*: it is reported (:class:`Damage`, with the chunk's offset, its message time range
  and, from the message indexes that follow it, how many messages on which topics were lost)
  and never returned as data. The rest of the file is still read.

Public API: :func:`scan` (what a file holds and what is wrong with it, as a
:class:`ScanResult`), :func:`iter_messages` (every intact message, in file order),
:func:`recover` (a complete, indexed copy of whatever is intact), and the reports of
``swarm log info`` / ``recover``: :func:`format_info`, :func:`info_dict`,
:func:`format_recover`, :func:`recover_dict`, :func:`config_summary`.

Reading: a file with a valid footer and summary (summary CRC checked) is described from its
summary and indexes without parsing its messages (:func:`scan` still decompresses every chunk to
check its CRC unless ``verify=False``). Anything else is read by a linear pass over its records.
The mcap library does the record parsing, the chunk decompression and the chunk CRC check
(``Chunk.read`` and the other records' ``read``, ``breakup_chunk(..., validate_crc=True)``,
``SeekingReader.get_summary``). Its ``StreamReader`` is not used for the linear pass because it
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
import datetime as _dt
import io
import json
import logging
import mmap
import os
import re
import struct
import tempfile
import zlib
from collections.abc import Callable, Generator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final, Literal, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    Schema,
)
from mcap.stream_reader import CRCValidationError, breakup_chunk, get_chunk_data_stream
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from swarm.core.messages import Clock, MessageError, decode
from swarm.recording.writer import CONFIG_ATTACHMENT, RUN_END_METADATA, RUN_METADATA, schema_name

__all__ = [
    "RECOVERED_METADATA",
    "AttachmentInfo",
    "ChannelInfo",
    "ClockSpan",
    "Damage",
    "DamageKind",
    "LoggedMessage",
    "MetadataInfo",
    "NotMcapError",
    "RecoverResult",
    "ScanResult",
    "SchemaInfo",
    "config_summary",
    "format_info",
    "format_recover",
    "info_dict",
    "iter_messages",
    "recover",
    "recover_dict",
    "scan",
]

_log = logging.getLogger(__name__)

MAGIC: Final = b"\x89MCAP0\r\n"
RECOVERED_METADATA: Final = "recovered"
"""Name of the metadata record :func:`recover` adds to its output."""

_RECORD_HEADER: Final = struct.Struct("<BQ")
_HEADER_SIZE: Final = _RECORD_HEADER.size  # 9
_FOOTER_BODY: Final = 8 + 8 + 4
_FOOTER_RECORD: Final = _HEADER_SIZE + _FOOTER_BODY
_MAX_LENGTH: Final = 1 << 32
"""A record length above this is taken as corruption (the recorder's chunks are ~1 MiB)."""
_KNOWN_OPCODES: Final = frozenset(int(op) for op in Opcode)
_RESYNC_CHUNKED: Final = frozenset(
    {Opcode.CHUNK, Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT, Opcode.METADATA, Opcode.DATA_END}
)
_RESYNC_UNCHUNKED: Final = _RESYNC_CHUNKED | {Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE}
# A record header whose length has its 4 high bytes zero (lengths < 4 GiB): the candidates of a
# resynchronisation (zero-width, so that overlapping candidates are all tried).
_CANDIDATE: Final = re.compile(rb"(?=[\x01-\x0f][\x00-\xff]{4}\x00\x00\x00\x00)", re.DOTALL)
_CLOCK_SCHEMA: Final = schema_name(Clock)
_EPOCH_NS: Final = 100_000_000 * 1_000_000_000
"""Log times above this (1973) are taken as wall-clock ns since the Unix epoch."""
_DETAIL_LIMIT: Final = 20
"""Damage entries spelled out in the ``recovered`` metadata record."""


class NotMcapError(ValueError):
    """The file is not an MCAP file at all (no MCAP magic at its start)."""


DamageKind = Literal["truncated", "crc_mismatch", "unreadable"]


@dataclass(frozen=True)
class Damage:
    """One thing wrong with a file.

    ``kind``: ``truncated`` (the file ends inside a record, or before its summary and footer),
    ``crc_mismatch`` (a chunk or attachment whose CRC does not match its content) or
    ``unreadable`` (bytes that are not a valid record, messages whose channel record was lost).
    """

    kind: DamageKind
    offset: int
    """Byte offset in the file where the damaged record (or region) starts."""
    detail: str
    """What was found, in words."""
    record: str = ""
    """Kind of the damaged record (``Chunk``, ``Attachment``, ...), "" if not known."""
    length: int | None = None
    """Bytes of the file affected, if known."""
    message_start_time: int | None = None
    """Earliest log time (ns) of the messages lost, if known (a chunk's header says)."""
    message_end_time: int | None = None
    """Latest log time (ns) of the messages lost, if known."""
    messages_lost: int | None = None
    """Messages lost, if known (from the message indexes after a chunk); None: unknown."""
    lost_by_topic: dict[str, int] = field(default_factory=dict)
    """Messages lost per topic, when ``messages_lost`` is known."""

    @property
    def loss_unknown(self) -> bool:
        """Messages were lost here, how many is not known (a cut file, an unreadable chunk)."""
        return self.messages_lost is None and (
            self.kind == "truncated" or self.record in ("Chunk", "")
        )

    def describe(self) -> str:
        """One line: kind, offset, detail, time range and losses."""
        text = f"{self.kind} at offset {self.offset}"
        if self.record:
            text += f" ({self.record})"
        text += f": {self.detail}"
        if self.message_start_time is not None and self.message_end_time is not None:
            text += (
                f"; messages logged {_format_time(self.message_start_time)} .. "
                f"{_format_time(self.message_end_time)}"
            )
        if self.messages_lost is not None:
            text += f"; {self.messages_lost} message(s) lost"
        elif self.loss_unknown:
            text += "; number of messages lost unknown"
        return text


def _messages_lost(damage: list[Damage]) -> int:
    """Messages known to be lost (damaged chunks whose message indexes survived)."""
    return sum(d.messages_lost or 0 for d in damage)


def _losses_unknown(damage: list[Damage]) -> bool:
    """Some damage lost an unknown number of messages (a cut or unreadable chunk)."""
    return any(d.loss_unknown for d in damage)


@dataclass(frozen=True)
class SchemaInfo:
    """A schema record: ``id`` (in the file), ``name`` (``swarm.Clock``, ``foxglove.*``, ...),
    ``encoding`` (``jsonschema``, ...) and its ``data``."""

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelInfo:
    """A channel record, with the name of its schema ("" for none, ``?`` if it was lost)."""

    id: int
    topic: str
    schema_id: int
    schema_name: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class AttachmentInfo:
    """An attachment (``config.json``...): times in ns, ``offset`` of its record in the file."""

    name: str
    media_type: str
    log_time: int
    create_time: int
    data: bytes
    offset: int


@dataclass(frozen=True)
class MetadataInfo:
    """A metadata record (``run``, ``run_end``, ``recovered``), ``offset`` of it in the file."""

    name: str
    values: dict[str, str]
    offset: int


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


class LoggedMessage(NamedTuple):
    """One intact message, as :func:`iter_messages` yields it."""

    topic: str
    schema: str
    """Schema name ("" for a channel without schema)."""
    log_time: int
    """ns, the recorder's clock."""
    data: bytes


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
        return _messages_lost(self.damage)

    @property
    def losses_unknown(self) -> bool:
        """Some damage lost an unknown number of messages (a cut or unreadable chunk)."""
        return _losses_unknown(self.damage)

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


# -- low-level reading -----------------------------------------------------------------------


class _MalformedError(Exception):
    """A record body that does not parse."""


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _parse(opcode: int, body: bytes) -> tuple[Any, int]:
    """Parse a record body with the mcap library's record classes: (record, bytes consumed)."""
    stream = _stream(body)
    try:
        if opcode == Opcode.MESSAGE:
            record: Any = Message.read(stream, len(body))
        else:
            reader = _READERS.get(opcode)
            if reader is None:
                raise _MalformedError(f"no parser for opcode 0x{opcode:02x}")
            record = reader(stream)
    except _MalformedError:
        raise
    except Exception as exc:  # EndOfFile, struct.error, UnicodeDecodeError from the library
        raise _MalformedError(f"{type(exc).__name__}: {exc}") from None
    if stream.count > len(body):  # pragma: no cover - ReadDataStream stops at the end
        raise _MalformedError("record overruns its length")
    return record, stream.count


_READERS: Final[dict[int, Callable[[ReadDataStream], Any]]] = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.CHUNK: Chunk.read,
    Opcode.MESSAGE_INDEX: MessageIndex.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.METADATA: Metadata.read,
    Opcode.DATA_END: DataEnd.read,
}


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.title().replace("_", "")
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def _attachment_crc_ok(body: bytes) -> bool:
    """An attachment's CRC-32 (over the record body but the CRC itself; 0: not written).

    The mcap library reads attachments without checking it."""
    stored: int = struct.unpack_from("<I", body, len(body) - 4)[0]
    return stored == 0 or stored == zlib.crc32(body[:-4])


def _chunk_records(chunk: Chunk) -> list[Any]:
    """The records of a chunk, its CRC checked (raises CRCValidationError or _MalformedError)."""
    try:
        return list(breakup_chunk(chunk, validate_crc=True))
    except CRCValidationError:
        raise
    except Exception as exc:  # zstd/lz4 errors, EndOfFile, struct.error: data-dependent
        raise _MalformedError(
            f"cannot decompress or parse its content: {type(exc).__name__}: {exc}"
        ) from None


def _chunk_check(chunk: Chunk) -> None:
    """Decompress a chunk and check its CRC without parsing its records."""
    try:
        get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError:
        raise
    except Exception as exc:
        detail = f"cannot decompress its content: {type(exc).__name__}: {exc}"
        raise _MalformedError(detail) from None


def _schema_info(s: Any) -> SchemaInfo:
    """A schema record of the mcap library (from a chunk or the summary) as a SchemaInfo."""
    return SchemaInfo(s.id, s.name, s.encoding, bytes(s.data))


def _channel_info(c: Any, schemas: dict[int, SchemaInfo]) -> ChannelInfo:
    """A channel record as a ChannelInfo, its schema named from ``schemas`` ("" for none,
    ``?`` for one not among them)."""
    if c.schema_id == 0:
        name = ""
    elif c.schema_id in schemas:
        name = schemas[c.schema_id].name
    else:
        name = "?"
    return ChannelInfo(
        id=c.id,
        topic=c.topic,
        schema_id=c.schema_id,
        schema_name=name,
        message_encoding=c.message_encoding,
        metadata=dict(c.metadata),
    )


def _lost_by_topic(counts: dict[int, int], channels: dict[int, ChannelInfo]) -> dict[str, int]:
    """Messages per channel id summed per topic (``<channel id N>`` for an unknown channel)."""
    by_topic: dict[str, int] = {}
    for cid, n in counts.items():
        channel = channels.get(cid)
        topic = channel.topic if channel is not None else f"<channel id {cid}>"
        by_topic[topic] = by_topic.get(topic, 0) + n
    return by_topic


class _File:
    """A file opened for reading, with a read-only memory map of it (``buf``)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.file: IO[bytes] = open(path, "rb")  # noqa: SIM115 - closed by close()
        try:
            self.size = os.fstat(self.file.fileno()).st_size
            if self.size < len(MAGIC):
                raise NotMcapError(
                    f"{path}: not an MCAP file ({self.size} bytes, too short for the magic)"
                )
            self.buf = mmap.mmap(self.file.fileno(), 0, access=mmap.ACCESS_READ)
            if self.buf[: len(MAGIC)] != MAGIC:
                self.buf.close()
                raise NotMcapError(f"{path}: not an MCAP file (no MCAP magic at its start)")
        except BaseException:
            self.file.close()
            raise

    def close(self) -> None:
        self.buf.close()
        self.file.close()

    def __enter__(self) -> _File:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def header_at(self, pos: int) -> tuple[int, int] | None:
        """(opcode, length) of the record header at ``pos``, None past the end."""
        if pos + _HEADER_SIZE > self.size:
            return None
        opcode, length = _RECORD_HEADER.unpack_from(self.buf, pos)
        return int(opcode), int(length)

    def plausible(self, pos: int) -> bool:
        """A known opcode with a length that fits in the file at ``pos`` (or the end of file)."""
        if pos == self.size:
            return True
        header = self.header_at(pos)
        if header is None:
            return False
        opcode, length = header
        return opcode in _KNOWN_OPCODES and pos + _HEADER_SIZE + length <= self.size

    def body(self, pos: int, length: int) -> bytes:
        return self.buf[pos + _HEADER_SIZE : pos + _HEADER_SIZE + length]

    def record_at(self, pos: int, expected: int, *, exact: bool = False) -> tuple[Any, bytes]:
        """Parse the record at ``pos``, of opcode ``expected`` (else _MalformedError)."""
        header = self.header_at(pos)
        if header is None or header[0] != expected:
            raise _MalformedError(f"no {_opcode_name(expected)} record at offset {pos}")
        if pos + _HEADER_SIZE + header[1] > self.size:
            raise _MalformedError(f"the record at offset {pos} runs past the end of the file")
        body = self.body(pos, header[1])
        record, used = _parse(expected, body)
        if exact and used != len(body):
            raise _MalformedError(f"the record at offset {pos} does not fill its length")
        return record, body


# -- the summary -----------------------------------------------------------------------------


@dataclass
class _Tail:
    """What the end of the file says: footer and summary (None when not usable, and why)."""

    footer: bool
    summary: Any | None  # mcap.summary.Summary
    problem: str | None
    damage: Damage | None = None
    """A damaged summary section (the data section may be intact)."""
    data_end: int | None = None
    """Where the data section ends (the summary, or else the footer, starts), if a valid footer
    says so."""


_NO_FOOTER: Final = "no footer: the writer never finished the file, e.g. it was killed"


def _read_tail(f: _File) -> _Tail:
    """Footer and summary section, the summary CRC checked (the mcap library does not)."""
    footer_pos = f.size - len(MAGIC) - _FOOTER_RECORD
    if footer_pos < len(MAGIC) or f.buf[f.size - len(MAGIC) :] != MAGIC:
        return _Tail(False, None, _NO_FOOTER)
    if f.header_at(footer_pos) != (Opcode.FOOTER, _FOOTER_BODY):
        return _Tail(False, None, _NO_FOOTER)
    footer, _ = _parse(Opcode.FOOTER, f.body(footer_pos, _FOOTER_BODY))
    if footer.summary_start == 0:
        return _Tail(True, None, "the file has no summary section", data_end=footer_pos)
    problem: str | None = None
    kind: DamageKind = "unreadable"
    if not len(MAGIC) <= footer.summary_start <= footer_pos:
        problem = f"the footer's summary offset {footer.summary_start} is outside the file"
    elif footer.summary_crc != 0:
        crc = zlib.crc32(f.buf[footer.summary_start : footer_pos + _HEADER_SIZE + 16])
        if crc != footer.summary_crc:
            problem, kind = "the summary section's CRC does not match its content", "crc_mismatch"
    summary = None
    if problem is None:
        try:
            f.file.seek(0)
            summary = SeekingReader(f.file).get_summary()
        except Exception as exc:  # McapError, EndOfFile, struct.error: a malformed summary
            problem = f"the summary section does not parse ({type(exc).__name__}: {exc})"
    if problem is not None:
        offset = footer.summary_start if footer.summary_start <= footer_pos else footer_pos
        damage = Damage(
            kind=kind,
            offset=offset,
            record="Summary",
            length=footer_pos - offset,
            messages_lost=0,
            detail=f"{problem}: the summary is not used (the data section is read instead)",
        )
        return _Tail(True, None, problem, damage)
    if summary is None:
        return _Tail(True, None, "the file has no summary section", data_end=footer_pos)
    return _Tail(True, summary, None, data_end=footer.summary_start)


def _summary_problem(f: _File, summary: Any) -> str | None:
    """Why the summary cannot stand for the file (None: it can)."""
    stats = summary.statistics
    if stats is None:
        return "the summary has no statistics"
    if stats.message_count and not summary.chunk_indexes:
        return "the summary has no chunk indexes"
    if stats.chunk_count != len(summary.chunk_indexes):
        return "the summary's chunk indexes do not match its statistics"
    for ci in summary.chunk_indexes:
        if f.header_at(ci.chunk_start_offset) is None or ci.chunk_start_offset < len(MAGIC):
            return f"a chunk index points outside the file ({ci.chunk_start_offset})"
    return None


# -- the linear walk -------------------------------------------------------------------------


@dataclass(frozen=True)
class _Msg:
    channel: ChannelInfo
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass(frozen=True)
class _ChunkSeen:
    offset: int
    compression: str
    intact: bool


_Event = (
    Header | SchemaInfo | ChannelInfo | _Msg | AttachmentInfo | MetadataInfo | Damage | _ChunkSeen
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


class _Walker:
    """One linear pass over a file's records, tolerant of damage (see the module docstring).

    ``preload``: schemas and channels from a valid summary section, so that messages whose
    channel record was in a damaged chunk are still attributed (they are announced as
    ``SchemaInfo`` / ``ChannelInfo`` events just before their first message, and any never
    used at the end)."""

    def __init__(self, f: _File, *, tail: _Tail, preload: Any | None) -> None:
        self.f = f
        self.tail = tail
        self.schemas: dict[int, SchemaInfo] = {}
        self.channels: dict[int, ChannelInfo] = {}
        self._emitted_schemas: set[int] = set()
        self._emitted_channels: set[int] = set()
        self._lost_schema_reported: set[int] = set()
        self._orphans: dict[int, _Orphans] = {}
        self._pending: _PendingLoss | None = None
        self.chunked = _is_chunked(f, preload)
        """Messages live in chunks (then a Message record outside one is not trusted)."""
        self.limit = f.size
        """End of the data section: the walk stays before it."""
        if preload is not None:
            for s in preload.schemas.values():
                self.schemas[s.id] = _schema_info(s)
            for c in preload.channels.values():
                self.channels[c.id] = _channel_info(c, self.schemas)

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
            self.schemas[record.id] = _schema_info(record)
        return iter(())

    def _on_channel(self, record: Any, offset: int) -> Iterator[Any]:
        if record.id not in self.channels:
            self.channels[record.id] = _channel_info(record, self.schemas)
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
        yield _Msg(channel, record.log_time, record.publish_time, record.sequence, record.data)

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
            lost_by_topic=_lost_by_topic(pending.counts, self.channels),
        )

    # -- the walk --

    def events(self) -> Iterator[_Event]:
        f = self.f
        pos = len(MAGIC)
        data_end = False
        cut = False
        # A valid footer says where the data section ends: the walk stops there even if the
        # DataEnd record itself is damaged.
        limit = self.limit = f.size if self.tail.data_end is None else self.tail.data_end
        while pos < limit:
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
                    length=_HEADER_SIZE + implied,
                    record=_opcode_name(opcode),
                    messages_lost=0,
                    detail=f"its length field says {length} bytes, its content (CRC intact) "
                    f"{implied}: read by its content",
                )
                length = implied
            end = pos + _HEADER_SIZE + length
            if opcode not in _KNOWN_OPCODES or end > limit:
                if self._pending is not None:
                    self._pending.indexed = False  # its message indexes may be in the damage
                yield from self._flush_pending()
                looks_real = opcode in _KNOWN_OPCODES and length < _MAX_LENGTH and limit == f.size
                nxt = self._resync(pos + 1)
                if nxt is None:
                    yield self._cut_damage(pos, opcode, length, looks_real)
                    cut = True
                    break
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=nxt - pos,
                    detail=f"no valid record header here ({_opcode_name(opcode)}, length "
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
            except _MalformedError as exc:
                if self._pending is not None:
                    self._pending.indexed = False
                yield from self._flush_pending()
                nxt = end if self._plausible(end) else self._resync(pos + 1)
                skipped = (f.size if nxt is None else nxt) - pos
                yield Damage(
                    kind="unreadable",
                    offset=pos,
                    length=skipped,
                    record=_opcode_name(opcode),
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
                    length=_HEADER_SIZE + length,
                    record=_opcode_name(opcode),
                    detail="a record that would end the data section where the data goes on "
                    "(a corrupted opcode?): skipped",
                )
            nxt = self._advance(pos, length, consumed)
            content_end = pos + _HEADER_SIZE + consumed
            if nxt not in (end, content_end):
                if self._pending is not None:
                    self._pending.indexed = False
                start = min(end, content_end)
                yield Damage(
                    kind="unreadable",
                    offset=start,
                    length=nxt - start,
                    detail=f"no valid record after the {_opcode_name(opcode)} record at offset "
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
        end = pos + _HEADER_SIZE + length
        if opcode == Opcode.FOOTER:
            return pos == f.size - len(MAGIC) - _FOOTER_RECORD
        if length != 4:
            return False
        if self.tail.data_end is not None:
            return end == self.tail.data_end
        # No valid footer to say where the summary starts: the data section ends here unless an
        # intact data record follows.
        header = f.header_at(end)
        if header is None or header[0] not in _RESYNC_CHUNKED or header[0] == Opcode.DATA_END:
            return True
        if end + _HEADER_SIZE + header[1] > f.size:
            return True
        return not self._intact(header[0], f.body(end, header[1]))

    def _cut_damage(self, pos: int, opcode: int, length: int, looks_real: bool) -> Damage:
        present = self.f.size - pos - _HEADER_SIZE
        if not looks_real:
            return Damage(
                kind="unreadable",
                offset=pos,
                length=self.f.size - pos,
                detail=f"no valid record from here to the end of the file "
                f"({_opcode_name(opcode)}, length {length})",
            )
        start = end = None
        name = _opcode_name(opcode)
        if opcode == Opcode.CHUNK and present >= 16:
            start, end = struct.unpack_from("<QQ", self.f.buf, pos + _HEADER_SIZE)
        return Damage(
            kind="truncated",
            offset=pos,
            length=self.f.size - pos,
            record=name,
            detail=f"the file ends inside this record ({present} of {length} body bytes present)",
            message_start_time=start,
            message_end_time=end,
        )

    def _record(self, opcode: int, body: bytes, pos: int) -> Generator[Any, None, int]:
        """Handle one record whose body is all there; returns the bytes its content used."""
        if (opcode == Opcode.HEADER) != (pos == len(MAGIC)):
            raise _MalformedError("the first record must be the Header, and only it")
        if opcode == Opcode.CHUNK:
            self.chunked = True
            chunk, used = _parse(opcode, body)
            start, end = chunk.message_start_time, chunk.message_end_time
            try:
                records = _chunk_records(chunk)
            except (CRCValidationError, _MalformedError) as exc:
                crc = isinstance(exc, CRCValidationError)
                self._pending = _PendingLoss(
                    kind="crc_mismatch" if crc else "unreadable",
                    offset=pos,
                    length=_HEADER_SIZE + len(body),
                    detail=(
                        f"the chunk's CRC does not match its content ({exc}): its data is skipped"
                        if crc
                        else f"the chunk {exc}: its data is skipped"
                    ),
                    start=start,
                    end=end,
                )
                yield _ChunkSeen(pos, chunk.compression, intact=False)
                return used
            yield _ChunkSeen(pos, chunk.compression, intact=True)
            for record in records:
                if isinstance(record, Schema):
                    yield from self._on_schema(record)
                elif isinstance(record, Channel):
                    yield from self._on_channel(record, pos)
                elif isinstance(record, Message):
                    yield from self._on_message(record, pos)
            return used
        if opcode == Opcode.MESSAGE_INDEX:
            index, used = _parse(opcode, body)
            if self._pending is not None:
                self._pending.indexed = True
                self._pending.exact = self._pending.exact and used == len(body)
                self._pending.counts[index.channel_id] = len(index.records)
            return used
        if opcode == Opcode.ATTACHMENT:
            if len(body) < 4 or not _attachment_crc_ok(body):
                name = ""
                with contextlib.suppress(_MalformedError):
                    name = f" {_parse(opcode, body)[0].name!r}"
                yield Damage(
                    kind="crc_mismatch",
                    offset=pos,
                    length=_HEADER_SIZE + len(body),
                    record="Attachment",
                    detail=f"the attachment{name}'s CRC does not match its content: skipped",
                )
                return len(body)
            attachment, used = _parse(opcode, body)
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
            metadata, used = _parse(opcode, body)
            yield MetadataInfo(metadata.name, dict(metadata.metadata), pos)
            return used
        if opcode == Opcode.HEADER:
            header, used = _parse(opcode, body)
            yield header
            return used
        if opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE) and self.chunked:
            # The writer puts these inside chunks; outside one, in a chunked file, there is no
            # CRC to trust them by: most likely a corrupted opcode (a message index's 0x07 with
            # one bit flipped reads as a 22-byte Message).
            raise _MalformedError(f"a {_opcode_name(opcode)} record outside any chunk")
        if opcode == Opcode.SCHEMA:
            schema, used = _parse(opcode, body)
            yield from self._on_schema(schema)
            return used
        if opcode == Opcode.CHANNEL:
            channel, used = _parse(opcode, body)
            yield from self._on_channel(channel, pos)
            return used
        if opcode == Opcode.MESSAGE:
            message, used = _parse(opcode, body)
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
        buf, base = self.f.buf, pos + _HEADER_SIZE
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
        end = pos + _HEADER_SIZE + length
        content_end = pos + _HEADER_SIZE + consumed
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
        if opcode not in _KNOWN_OPCODES:
            return False
        if length < _MAX_LENGTH and pos + _HEADER_SIZE + length <= self.limit:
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
            end = p + _HEADER_SIZE + length
            if opcode not in allowed or end > self.limit:
                continue
            if self._intact(opcode, f.body(p, length)) and self._plausible(end):
                return p
        return None

    @staticmethod
    def _intact(opcode: int, body: bytes) -> bool:
        """A record whose content checks out (stricter than ``_record``: used to resync)."""
        try:
            record, used = _parse(opcode, body)
            if opcode == Opcode.CHUNK:
                if record.uncompressed_crc == 0:
                    return False
                _chunk_check(record)
                return True
            if opcode == Opcode.ATTACHMENT:
                stored = struct.unpack_from("<I", body, len(body) - 4)[0]
                return bool(stored) and _attachment_crc_ok(body)
            return bool(used == len(body))
        except (_MalformedError, CRCValidationError, struct.error):
            return False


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
    with _File(path) as f:
        tail = _read_tail(f)
        problem = tail.problem if tail.summary is None else _summary_problem(f, tail.summary)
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


class _ClockTracker:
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
    f: _File, tail: _Tail, *, preload: Any | None, notes: list[str], indexed: bool
) -> ScanResult:
    walker = _Walker(f, tail=tail, preload=preload)
    profile = library = None
    counts: dict[int, int] = {}
    first = last = None
    chunks = 0
    attachments: list[AttachmentInfo] = []
    metadata: list[MetadataInfo] = []
    damage: list[Damage] = []
    clock = _ClockTracker()
    for event in walker.events():
        if isinstance(event, _Msg):
            cid = event.channel.id
            counts[cid] = counts.get(cid, 0) + 1
            first = event.log_time if first is None else min(first, event.log_time)
            last = event.log_time if last is None else max(last, event.log_time)
            if event.channel.schema_name == _CLOCK_SCHEMA:
                clock.add(event.channel.topic, event.data)
        elif isinstance(event, _ChunkSeen):
            chunks += 1
        elif isinstance(event, Header):
            profile, library = event.profile, event.library
        elif isinstance(event, AttachmentInfo):
            attachments.append(event)
        elif isinstance(event, MetadataInfo):
            metadata.append(event)
        elif isinstance(event, Damage):
            damage.append(event)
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


def _scan_indexed(f: _File, summary: Any, *, verify: bool) -> ScanResult | None:
    """The scan from the summary (None: a damaged chunk's loss cannot be counted from it)."""
    notes = ["from the summary section and indexes (fast)"]
    damage: list[Damage] = []
    profile = library = None
    try:
        header, _ = f.record_at(len(MAGIC), Opcode.HEADER)
        profile, library = header.profile, header.library
    except _MalformedError as exc:
        damage.append(
            Damage(kind="unreadable", offset=len(MAGIC), record="Header", detail=str(exc))
        )
    schemas = {s.id: _schema_info(s) for s in summary.schemas.values()}
    channels = {c.id: _channel_info(c, schemas) for c in summary.channels.values()}
    metadata: list[MetadataInfo] = []
    for mi in summary.metadata_indexes:
        try:
            record, _ = f.record_at(mi.offset, Opcode.METADATA)
            metadata.append(MetadataInfo(record.name, dict(record.metadata), mi.offset))
        except _MalformedError as exc:
            damage.append(
                Damage(kind="unreadable", offset=mi.offset, record="Metadata", detail=str(exc))
            )
    attachments: list[AttachmentInfo] = []
    for ai in summary.attachment_indexes:
        try:
            record, body = f.record_at(ai.offset, Opcode.ATTACHMENT)
        except _MalformedError as exc:
            damage.append(
                Damage(kind="unreadable", offset=ai.offset, record="Attachment", detail=str(exc))
            )
            continue
        if not _attachment_crc_ok(body):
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
        notes.append(f"{len(chunk_indexes)} chunk(s) decompressed and their CRC checked")
        for ci in chunk_indexes:
            loss = _check_indexed_chunk(f, ci, channels)
            if loss is not None and loss.messages_lost is None:
                return None
            if loss is not None:
                damage.append(loss)
                bad.add(ci.chunk_start_offset)
                for cid, n in (_index_counts(f, ci) or {}).items():
                    counts[cid] = counts.get(cid, 0) - n
    else:
        notes.append("chunk CRCs not checked")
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
        damage=damage,
        clock=_indexed_clock(f, intact, channels, counts),
        notes=notes,
    )


def _index_counts(f: _File, ci: Any) -> dict[int, int] | None:
    """Messages per channel id in a chunk, from its message index records (None: there are
    none, or one is damaged: message indexes carry no CRC, so a count is trusted only when every
    index record parses to exactly its length and they tile the indexed range)."""
    counts: dict[int, int] = {}
    pos = ci.chunk_start_offset + ci.chunk_length
    end = pos + ci.message_index_length
    while pos < end:
        try:
            index, body = f.record_at(pos, Opcode.MESSAGE_INDEX, exact=True)
        except _MalformedError:
            return None
        counts[index.channel_id] = len(index.records)
        pos += _HEADER_SIZE + len(body)
    if pos != end or not counts:
        return None
    return counts


def _chunk_by_index(f: _File, ci: Any) -> Any:
    """The chunk a chunk index points at, read by the index's length (the summary's CRC vouches
    for it), not by the record's own length field; the opcode must still say Chunk."""
    pos, length = ci.chunk_start_offset, ci.chunk_length
    header = f.header_at(pos)
    if header is None or header[0] != Opcode.CHUNK:
        raise _MalformedError(f"no Chunk record at offset {pos}")
    if length < _HEADER_SIZE or pos + length > f.size:
        raise _MalformedError(f"the chunk at offset {pos} runs past the end of the file")
    chunk, _ = _parse(Opcode.CHUNK, f.buf[pos + _HEADER_SIZE : pos + length])
    return chunk


def _check_indexed_chunk(f: _File, ci: Any, channels: dict[int, ChannelInfo]) -> Damage | None:
    pos = ci.chunk_start_offset
    try:
        chunk = _chunk_by_index(f, ci)
        _chunk_check(chunk)
        return None
    except (CRCValidationError, _MalformedError) as exc:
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
            lost_by_topic=_lost_by_topic(lost or {}, channels),
        )


def _indexed_clock(
    f: _File, chunk_indexes: list[Any], channels: dict[int, ChannelInfo], counts: dict[int, int]
) -> ClockSpan | None:
    """First and last clock message, from the first and last intact chunk that hold some."""
    clock_ids = [cid for cid, c in sorted(channels.items()) if c.schema_name == _CLOCK_SCHEMA]
    if not clock_ids:
        return None
    cid = clock_ids[0]
    holding = [ci for ci in chunk_indexes if cid in ci.message_index_offsets]
    if not holding and chunk_indexes and all(not ci.message_index_offsets for ci in chunk_indexes):
        holding = chunk_indexes  # no message indexes: look into every chunk
    tracker = _ClockTracker()
    picked = holding if len(holding) <= 2 else [holding[0], holding[-1]]
    for ci in picked:
        try:
            chunk = _chunk_by_index(f, ci)
            records = _chunk_records(chunk)
        except (CRCValidationError, _MalformedError):
            continue
        for record in records:
            if isinstance(record, Message) and record.channel_id == cid:
                tracker.add(channels[cid].topic, record.data)
    return tracker.span(count=counts.get(cid, 0))


# -- messages --------------------------------------------------------------------------------


def _log_damage(damage: Damage) -> None:
    _log.warning("damaged recording: %s", damage.describe())


def _walk_file(path: Path) -> tuple[_File, _Walker]:
    f = _File(path)
    try:
        tail = _read_tail(f)
        usable = tail.summary is not None and _summary_problem(f, tail.summary) is None
        return f, _Walker(f, tail=tail, preload=tail.summary if usable else None)
    except BaseException:
        f.close()
        raise


def iter_messages(
    path: str | Path, *, on_damage: Callable[[Damage], None] | None = None
) -> Iterator[LoggedMessage]:
    """Every intact message of a recording, in file order: (topic, schema name, log_time ns,
    data bytes).

    Messages of a damaged chunk are never yielded; each damage is passed to ``on_damage`` when
    the walk meets it (default: logged as a warning). Works on a truncated file (it yields what
    is there). Raises :class:`NotMcapError` at once for a file that is not MCAP.
    """
    f, walker = _walk_file(Path(path))
    report = on_damage or _log_damage

    def generate() -> Iterator[LoggedMessage]:
        with f:
            for event in walker.events():
                if isinstance(event, _Msg):
                    yield LoggedMessage(
                        event.channel.topic, event.channel.schema_name, event.log_time, event.data
                    )
                elif isinstance(event, Damage):
                    report(event)

    return generate()


# -- recover ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecoverResult:
    """What :func:`recover` wrote."""

    source: Path
    output: Path
    messages: int
    """Messages copied."""
    channels: int
    schemas: int
    attachments: int
    metadata: int
    """Metadata records copied (the added ``recovered`` record not counted)."""
    damage: list[Damage]
    """What was wrong with the source (and so is missing from the output)."""
    finalised: bool
    """The source had its ``run_end`` metadata."""
    check: ScanResult
    """A scan of the output (complete and indexed)."""

    @property
    def messages_lost(self) -> int:
        return _messages_lost(self.damage)

    @property
    def losses_unknown(self) -> bool:
        return _losses_unknown(self.damage)


_COMPRESSION: Final = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


def _stepped_records(f: _File) -> Iterator[tuple[int, int, int]]:
    """(offset, opcode, length) of the records from the start, stepped over by their lengths
    (nothing parsed), up to the end of the file or an unknown opcode."""
    pos = len(MAGIC)
    while (header := f.header_at(pos)) is not None and header[0] in _KNOWN_OPCODES:
        opcode, length = header
        yield pos, opcode, length
        pos += _HEADER_SIZE + length


def _is_chunked(f: _File, summary: Any | None) -> bool:
    """Whether the file keeps its messages in chunks: the summary says, or else the first
    records (stepped over by their lengths) do; True when in doubt (the recorder chunks)."""
    if summary is not None:
        stats = summary.statistics
        return bool(summary.chunk_indexes) or bool(stats is not None and stats.chunk_count)
    for pos, opcode, length in _stepped_records(f):
        if opcode == Opcode.CHUNK:
            return True
        if opcode == Opcode.MESSAGE:
            return False
        if opcode == Opcode.DATA_END or pos + _HEADER_SIZE + length > f.size:
            return True
    return True


def _first_compression(f: _File) -> str:
    """Compression of the first chunk header found by stepping over records (zstd if none)."""
    for pos, opcode, _length in _stepped_records(f):
        if opcode == Opcode.CHUNK:
            at = pos + _HEADER_SIZE + 28
            if at + 4 > f.size:
                return "zstd"
            (n,) = struct.unpack_from("<I", f.buf, at)
            name = bytes(f.buf[at + 4 : at + 4 + n]).decode("ascii", "replace")
            return name if name in _COMPRESSION else "zstd"
    return "zstd"


def _make_writer(stream: IO[bytes], compression: str) -> Writer:
    try:
        return Writer(stream, chunk_size=1 << 20, compression=_COMPRESSION[compression])
    except UnsupportedCompressionError:
        return Writer(stream, chunk_size=1 << 20, compression=CompressionType.NONE)


def recover(source: str | Path, output: str | Path) -> RecoverResult:
    """Write a complete, indexed MCAP file holding everything intact in ``source``.

    Header (profile, library), schemas, channels, attachments and metadata records are copied,
    and every intact message, in file order, with its log and publish times and sequence; the
    output gets a summary, chunk and message indexes, statistics and a footer, and a metadata
    record ``recovered`` that says what was lost. The output is written to a temporary file next
    to it and renamed at the end (no half-written output). Raises ValueError if ``output`` is
    ``source``, :class:`NotMcapError` if ``source`` is not MCAP.
    """
    source, output = Path(source), Path(output)
    if output.resolve() == source.resolve() or (
        output.exists() and os.path.samefile(source, output)
    ):
        raise ValueError(f"refusing to overwrite the input {source}: give another output path")
    f, walker = _walk_file(source)
    with f:
        output.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=output.parent, prefix=f".{output.name}.", suffix=".tmp")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "wb") as stream:
                copied = _copy(f, walker, stream, source=source)
            os.replace(tmp, output)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
    check = scan(output)
    if check.damaged or not check.indexed:  # pragma: no cover - a bug in the writer or here
        raise RuntimeError(f"the recovered file {output} is not sound: {check.notes}")
    return RecoverResult(
        source=source,
        output=output,
        messages=copied.messages,
        channels=copied.channels,
        schemas=copied.schemas,
        attachments=copied.attachments,
        metadata=copied.metadata,
        damage=copied.damage,
        finalised=copied.finalised,
        check=check,
    )


@dataclass
class _Copied:
    messages: int = 0
    channels: int = 0
    schemas: int = 0
    attachments: int = 0
    metadata: int = 0
    damage: list[Damage] = field(default_factory=list)
    finalised: bool = False


def _copy(f: _File, walker: _Walker, stream: IO[bytes], *, source: Path) -> _Copied:
    writer = _make_writer(stream, _first_compression(f))
    started = False
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    out = _Copied()

    def start(profile: str = "", library: str = LIBRARY_IDENTIFIER) -> None:
        nonlocal started
        if not started:
            writer.start(profile=profile, library=library)
            started = True

    for event in walker.events():
        if isinstance(event, _Msg):
            start()
            new_id = channel_ids.get(event.channel.id)
            if new_id is None:  # pragma: no cover - the walker announces channels first
                continue
            writer.add_message(
                channel_id=new_id,
                log_time=event.log_time,
                data=event.data,
                publish_time=event.publish_time,
                sequence=event.sequence,
            )
            out.messages += 1
        elif isinstance(event, Header):
            start(event.profile, event.library)
        elif isinstance(event, SchemaInfo):
            start()
            schema_ids[event.id] = writer.register_schema(
                name=event.name, encoding=event.encoding, data=event.data
            )
        elif isinstance(event, ChannelInfo):
            start()
            channel_ids[event.id] = writer.register_channel(
                topic=event.topic,
                message_encoding=event.message_encoding,
                schema_id=schema_ids.get(event.schema_id, 0),
                metadata=event.metadata,
            )
        elif isinstance(event, AttachmentInfo):
            start()
            writer.add_attachment(
                create_time=event.create_time,
                log_time=event.log_time,
                name=event.name,
                media_type=event.media_type,
                data=event.data,
            )
            out.attachments += 1
        elif isinstance(event, MetadataInfo):
            start()
            writer.add_metadata(event.name, event.values)
            out.metadata += 1
            out.finalised = out.finalised or event.name == RUN_END_METADATA
        elif isinstance(event, Damage):
            out.damage.append(event)
    start()
    writer.add_metadata(
        RECOVERED_METADATA,
        _recovered_record(
            source, f.size, out.damage, messages=out.messages, finalised=out.finalised
        ),
    )
    writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
    stream.flush()
    out.channels, out.schemas = len(channel_ids), len(schema_ids)
    return out


def _recovered_record(
    source: Path, size: int, damage: list[Damage], *, messages: int, finalised: bool
) -> dict[str, str]:
    lost = _messages_lost(damage)
    unknown = _losses_unknown(damage)
    details = [d.describe() for d in damage[:_DETAIL_LIMIT]]
    if len(damage) > _DETAIL_LIMIT:
        details.append(f"... and {len(damage) - _DETAIL_LIMIT} more")
    return {
        "source": str(source),
        "source_bytes": str(size),
        "messages": str(messages),
        "messages_lost": str(lost) + (" or more (some unknown)" if unknown else ""),
        "damage": str(len(damage)),
        "truncated": "yes" if any(d.kind == "truncated" for d in damage) else "no",
        "crc_mismatches": str(sum(1 for d in damage if d.kind == "crc_mismatch")),
        "run_end": "present" if finalised else "missing: the recording was not finalised",
        "detail": " | ".join(details) if details else "nothing was lost",
        "recovered_by": f"uav-swarm-sil logtools ({LIBRARY_IDENTIFIER})",
        "recovered_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }


# -- the report of `swarm log info` ----------------------------------------------------------


def _format_time(t_ns: int) -> str:
    """A log time: seconds, with the UTC date for wall-clock times."""
    if t_ns >= _EPOCH_NS:
        stamp = _dt.datetime.fromtimestamp(t_ns / 1e9, _dt.UTC)
        return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")
    return f"{t_ns / 1e9:.3f} s"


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


def _damage_dict(d: Damage) -> dict[str, Any]:
    return {
        "kind": d.kind,
        "offset": d.offset,
        "record": d.record,
        "length": d.length,
        "detail": d.detail,
        "message_start_time_ns": d.message_start_time,
        "message_end_time_ns": d.message_end_time,
        "messages_lost": d.messages_lost,
        "lost_by_topic": d.lost_by_topic,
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
        "damage": [_damage_dict(d) for d in result.damage],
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
            f"; log time {_format_time(result.first_log_time)} .. "
            f"{_format_time(result.last_log_time)} ({result.duration_s:.3f} s)"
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
        "damage": [_damage_dict(d) for d in result.damage],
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
