"""A complete, indexed copy of whatever is intact in a recording (``swarm log recover``).

The copy is made from the one walk of swarm/recording/walk.py (its policy for damage is
docs/architecture.md's, section "Offline analysis"): every record the walk yields is copied as it
is (messages are not decoded: a message that does not decode is copied, and the reader will skip
it again), and a metadata record ``recovered`` says what was lost.
"""

from __future__ import annotations

import datetime as _dt
import os
import struct
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final

from mcap.exceptions import UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.records import Header
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from swarm.recording.damage import Damage, losses_unknown, messages_lost
from swarm.recording.layout import RUN_END_METADATA
from swarm.recording.mcapfile import (
    HEADER_SIZE,
    AttachmentInfo,
    ChannelInfo,
    McapFile,
    MetadataInfo,
    SchemaInfo,
    stepped_records,
)
from swarm.recording.scan import ScanResult, scan
from swarm.recording.walk import Msg, Walker, open_walk

__all__ = ["RECOVERED_METADATA", "RecoverResult", "recover"]

RECOVERED_METADATA: Final = "recovered"
"""Name of the metadata record :func:`recover` adds to its output."""
_DETAIL_LIMIT: Final = 20
"""Damage entries spelled out in the ``recovered`` metadata record."""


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
        return messages_lost(self.damage)

    @property
    def losses_unknown(self) -> bool:
        return losses_unknown(self.damage)


_COMPRESSION: Final = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "": CompressionType.NONE,
}


def _first_compression(f: McapFile) -> str:
    """Compression of the first chunk header found by stepping over records (zstd if none)."""
    for pos, opcode, _length in stepped_records(f):
        if opcode == Opcode.CHUNK:
            at = pos + HEADER_SIZE + 28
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
    f, walker = open_walk(source)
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


def _copy(f: McapFile, walker: Walker, stream: IO[bytes], *, source: Path) -> _Copied:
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
        if isinstance(event, Msg):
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
    lost = messages_lost(damage)
    unknown = losses_unknown(damage)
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
        "recovered_by": f"uav-swarm-sil swarm log recover ({LIBRARY_IDENTIFIER})",
        "recovered_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
