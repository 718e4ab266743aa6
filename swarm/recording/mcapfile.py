"""The bytes of an MCAP file: record headers, record parsing, CRC checks, footer and summary.

The low level of the one reader of recordings (swarm/recording/walk.py walks the records,
swarm/recording/reader.py decodes the messages; docs/architecture.md, section "Offline
analysis"). The mcap library does the record parsing, the chunk decompression and the chunk CRC
check (``Chunk.read`` and the other records' ``read``, ``get_chunk_data_stream(...,
validate_crc=True)``, ``SeekingReader.get_summary``), except for the message records inside a
chunk, split here with one ``struct`` unpack each (:func:`chunk_records`: the hot path); the
summary's CRC and the attachments' CRCs, which the library does not check, are checked here.
"""

from __future__ import annotations

import io
import mmap
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

from mcap.data_stream import ReadDataStream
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
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

from swarm.recording.damage import Damage, DamageKind, NotMcapError
from swarm.recording.layout import MAGIC

RECORD_HEADER: Final = struct.Struct("<BQ")
HEADER_SIZE: Final = RECORD_HEADER.size  # 9
FOOTER_BODY: Final = 8 + 8 + 4
FOOTER_RECORD: Final = HEADER_SIZE + FOOTER_BODY
MAX_LENGTH: Final = 1 << 32
"""A record length above this is taken as corruption (the recorder's chunks are ~1 MiB)."""
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
"""A message record's fixed start: channel id, sequence, log time, publish time."""
KNOWN_OPCODES: Final = frozenset(int(op) for op in Opcode)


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


# -- low-level reading -----------------------------------------------------------------------


class MalformedError(Exception):
    """A record body that does not parse."""


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def parse_record(opcode: int, body: bytes) -> tuple[Any, int]:
    """Parse a record body with the mcap library's record classes: (record, bytes consumed)."""
    stream = _stream(body)
    try:
        if opcode == Opcode.MESSAGE:
            record: Any = Message.read(stream, len(body))
        else:
            reader = _READERS.get(opcode)
            if reader is None:
                raise MalformedError(f"no parser for opcode 0x{opcode:02x}")
            record = reader(stream)
    except MalformedError:
        raise
    except Exception as exc:  # EndOfFile, struct.error, UnicodeDecodeError from the library
        raise MalformedError(f"{type(exc).__name__}: {exc}") from None
    if stream.count > len(body):  # pragma: no cover - ReadDataStream stops at the end
        raise MalformedError("record overruns its length")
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


def opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.title().replace("_", "")
    except ValueError:
        return f"opcode 0x{opcode:02x}"


def attachment_crc_ok(body: bytes) -> bool:
    """An attachment's CRC-32 (over the record body but the CRC itself; 0: not written).

    The mcap library reads attachments without checking it."""
    stored: int = struct.unpack_from("<I", body, len(body) - 4)[0]
    return stored == 0 or stored == zlib.crc32(body[:-4])


def chunk_records(chunk: Chunk) -> list[Any]:
    """The schema, channel and message records of a chunk, its CRC checked (raises
    CRCValidationError or MalformedError).

    The library decompresses the chunk and checks its CRC (``get_chunk_data_stream``); the
    records are split here, message records with one ``struct`` unpack each (the hot path of
    every reader: the library's record parser costs several times more per message), schema
    and channel records by the library's parsers. Unknown records are skipped, as the library
    does."""
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        data: bytes = stream.read(size)
    except CRCValidationError:
        raise
    except Exception as exc:  # zstd/lz4 errors, EndOfFile: data-dependent
        raise MalformedError(
            f"cannot decompress or parse its content: {type(exc).__name__}: {exc}"
        ) from None
    out: list[Any] = []
    pos = 0
    unpack_header, unpack_message = RECORD_HEADER.unpack_from, _MESSAGE_HEAD.unpack_from
    message_op = Opcode.MESSAGE
    while pos < size:
        if pos + HEADER_SIZE > size:
            raise MalformedError("cannot decompress or parse its content: a cut record header")
        opcode, length = unpack_header(data, pos)
        body = pos + HEADER_SIZE
        end = body + length
        if end > size:
            raise MalformedError("cannot decompress or parse its content: a record overruns it")
        if opcode == message_op:
            if length < _MESSAGE_HEAD.size:
                raise MalformedError("cannot decompress or parse its content: a short message")
            channel_id, sequence, log_time, publish_time = unpack_message(data, body)
            out.append(
                Message(
                    channel_id=channel_id,
                    sequence=sequence,
                    log_time=log_time,
                    publish_time=publish_time,
                    data=data[body + _MESSAGE_HEAD.size : end],
                )
            )
        elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
            try:
                record, _used = parse_record(opcode, data[body:end])
            except MalformedError as exc:
                raise MalformedError(f"cannot decompress or parse its content: {exc}") from None
            out.append(record)
        pos = end
    return out


def chunk_check(chunk: Chunk) -> None:
    """Decompress a chunk and check its CRC without parsing its records."""
    try:
        get_chunk_data_stream(chunk, validate_crc=True)
    except CRCValidationError:
        raise
    except Exception as exc:
        detail = f"cannot decompress its content: {type(exc).__name__}: {exc}"
        raise MalformedError(detail) from None


def schema_info(s: Any) -> SchemaInfo:
    """A schema record of the mcap library (from a chunk or the summary) as a SchemaInfo."""
    return SchemaInfo(s.id, s.name, s.encoding, bytes(s.data))


def channel_info(c: Any, schemas: dict[int, SchemaInfo]) -> ChannelInfo:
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


def lost_by_topic(counts: dict[int, int], channels: dict[int, ChannelInfo]) -> dict[str, int]:
    """Messages per channel id summed per topic (``<channel id N>`` for an unknown channel)."""
    by_topic: dict[str, int] = {}
    for cid, n in counts.items():
        channel = channels.get(cid)
        topic = channel.topic if channel is not None else f"<channel id {cid}>"
        by_topic[topic] = by_topic.get(topic, 0) + n
    return by_topic


class McapFile:
    """A file open for reading: ``buf`` (a read-only memory map of it, or the bytes of a stream)
    and ``file`` (a seekable binary stream over the same bytes, for the mcap library)."""

    def __init__(self, name: str, file: IO[bytes], buf: mmap.mmap | bytes, size: int) -> None:
        self.path = Path(name)
        self.file = file
        self.buf = buf
        self.size = size
        if size < len(MAGIC):
            self.close()
            raise NotMcapError(f"{name}: not an MCAP file ({size} bytes, too short for the magic)")
        if self.buf[: len(MAGIC)] != MAGIC:
            self.close()
            raise NotMcapError(f"{name}: not an MCAP file (no MCAP magic at its start)")

    @classmethod
    def open(cls, source: str | Path | IO[bytes]) -> McapFile:
        """Open a path (memory-mapped) or take a binary stream (read into memory from where it
        is). Raises OSError if the file cannot be read, NotMcapError if it is not MCAP."""
        if not isinstance(source, str | Path):
            data = source.read()
            return cls(getattr(source, "name", "<stream>"), io.BytesIO(data), data, len(data))
        file: IO[bytes] = open(source, "rb")  # noqa: SIM115 - closed by close()
        try:
            size = os.fstat(file.fileno()).st_size
            buf: mmap.mmap | bytes = (
                mmap.mmap(file.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
            )
        except BaseException:
            file.close()
            raise
        return cls(str(source), file, buf, size)

    def close(self) -> None:
        if isinstance(self.buf, mmap.mmap):
            self.buf.close()
        self.file.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def header_at(self, pos: int) -> tuple[int, int] | None:
        """(opcode, length) of the record header at ``pos``, None past the end."""
        if pos + HEADER_SIZE > self.size:
            return None
        opcode, length = RECORD_HEADER.unpack_from(self.buf, pos)
        return int(opcode), int(length)

    def plausible(self, pos: int) -> bool:
        """A known opcode with a length that fits in the file at ``pos`` (or the end of file)."""
        if pos == self.size:
            return True
        header = self.header_at(pos)
        if header is None:
            return False
        opcode, length = header
        return opcode in KNOWN_OPCODES and pos + HEADER_SIZE + length <= self.size

    def release(self, start: int, end: int) -> None:
        """Let the kernel drop the mapped pages of ``[start, end)`` from this process (a read
        behind the walk: pages read again are faulted back in), so that resident memory stays
        bounded by what is being read, not by the file's size."""
        if isinstance(self.buf, mmap.mmap) and hasattr(mmap, "MADV_DONTNEED"):
            first = -(-start // mmap.PAGESIZE) * mmap.PAGESIZE
            last = end // mmap.PAGESIZE * mmap.PAGESIZE
            if last > first:
                self.buf.madvise(mmap.MADV_DONTNEED, first, last - first)

    def body(self, pos: int, length: int) -> bytes:
        return self.buf[pos + HEADER_SIZE : pos + HEADER_SIZE + length]

    def record_at(self, pos: int, expected: int, *, exact: bool = False) -> tuple[Any, bytes]:
        """Parse the record at ``pos``, of opcode ``expected`` (else MalformedError)."""
        header = self.header_at(pos)
        if header is None or header[0] != expected:
            raise MalformedError(f"no {opcode_name(expected)} record at offset {pos}")
        if pos + HEADER_SIZE + header[1] > self.size:
            raise MalformedError(f"the record at offset {pos} runs past the end of the file")
        body = self.body(pos, header[1])
        record, used = parse_record(expected, body)
        if exact and used != len(body):
            raise MalformedError(f"the record at offset {pos} does not fill its length")
        return record, body


# -- the summary -----------------------------------------------------------------------------


@dataclass
class Tail:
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


def read_tail(f: McapFile) -> Tail:
    """Footer and summary section, the summary CRC checked (the mcap library does not)."""
    footer_pos = f.size - len(MAGIC) - FOOTER_RECORD
    if footer_pos < len(MAGIC) or f.buf[f.size - len(MAGIC) :] != MAGIC:
        return Tail(False, None, _NO_FOOTER)
    if f.header_at(footer_pos) != (Opcode.FOOTER, FOOTER_BODY):
        return Tail(False, None, _NO_FOOTER)
    footer, _ = parse_record(Opcode.FOOTER, f.body(footer_pos, FOOTER_BODY))
    if footer.summary_start == 0:
        return Tail(True, None, "the file has no summary section", data_end=footer_pos)
    problem: str | None = None
    kind: DamageKind = "unreadable"
    if not len(MAGIC) <= footer.summary_start <= footer_pos:
        problem = f"the footer's summary offset {footer.summary_start} is outside the file"
    elif footer.summary_crc != 0:
        crc = zlib.crc32(f.buf[footer.summary_start : footer_pos + HEADER_SIZE + 16])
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
        return Tail(True, None, problem, damage)
    if summary is None:
        return Tail(True, None, "the file has no summary section", data_end=footer_pos)
    return Tail(True, summary, None, data_end=footer.summary_start)


def summary_problem(f: McapFile, summary: Any) -> str | None:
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


def stepped_records(f: McapFile) -> Iterator[tuple[int, int, int]]:
    """(offset, opcode, length) of the records from the start, stepped over by their lengths
    (nothing parsed), up to the end of the file or an unknown opcode."""
    pos = len(MAGIC)
    while (header := f.header_at(pos)) is not None and header[0] in KNOWN_OPCODES:
        opcode, length = header
        yield pos, opcode, length
        pos += HEADER_SIZE + length


def is_chunked(f: McapFile, summary: Any | None) -> bool:
    """Whether the file keeps its messages in chunks: the summary says, or else the first
    records (stepped over by their lengths) do; True when in doubt (the recorder chunks)."""
    if summary is not None:
        stats = summary.statistics
        return bool(summary.chunk_indexes) or bool(stats is not None and stats.chunk_count)
    for pos, opcode, length in stepped_records(f):
        if opcode == Opcode.CHUNK:
            return True
        if opcode == Opcode.MESSAGE:
            return False
        if opcode == Opcode.DATA_END or pos + HEADER_SIZE + length > f.size:
            return True
    return True
