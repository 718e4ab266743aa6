"""Offline analysis of a recording, in one streaming pass (``swarm analyze``, ``swarm compare``).

Everything comes from the MCAP file alone (swarm/recording/writer.py describes its layout): the
resolved
scenario is its ``config.json`` attachment, the run's outcome its ``run_end`` metadata. The file
is read once, front to back, with the mcap library's :class:`~mcap.stream_reader.StreamReader`;
one chunk of decoded records is alive at a time. What is kept is small and numeric: per step
and UAV the true state, applied and commanded input (O(steps x agents) floats), per agent its
solve times, per publisher a byte per sequence number, per link a count and its delays, and the
events. Nothing else of a message outlives its handling.

A recording cut short (recorder killed, disk full) is analysed as far as it goes: the complete
records before the cut are read, the chunk the cut falls in is decompressed as far as its bytes
allow and its whole records are used, and :attr:`RecordingReader.damage` says what is missing;
:func:`analyze_recording` turns that into warnings such as ``recording ends at step 73 of 150:
no final clock, no run_end metadata; file truncated at byte 812345 inside a chunk: 212 messages
recovered from it, about 310 lost``. A chunk that fails its CRC or does not decompress is
skipped and reported, never returned as data.

Units: m, m/s, m/s^2, rad, s; solve times in ms; log times in ns.
"""

from __future__ import annotations

import io
import math
import os
import re
import struct
from array import array
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
from mcap import records as mr
from mcap.data_stream import ReadDataStream
from mcap.exceptions import InvalidMagic
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader, breakup_chunk
from scipy.spatial import cKDTree

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.messages import (
    MESSAGE_TYPES,
    Clock,
    Command,
    Event,
    Faults,
    Message,
    MessageError,
    Plan,
    Sensors,
    Telemetry,
    Truth,
    decode,
)
from swarm.core.metrics import compute_metrics, formation_errors, settling_time
from swarm.recording.writer import (
    CONFIG_ATTACHMENT,
    RECORDER_PUBLISHER,
    RUN_END_METADATA,
    RUN_METADATA,
    SCHEMA_PREFIX,
    schema_name,
)

__all__ = [
    "KINDS",
    "SEPARATION_THRESHOLD_M",
    "AnalysisError",
    "CorruptChunk",
    "Damage",
    "PartialChunk",
    "RecordingReader",
    "RunAnalysis",
    "Series",
    "analyze_recording",
    "compare_recordings",
    "damage_warnings",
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
_TYPES_BY_SCHEMA: Final = {schema_name(t): t for t in MESSAGE_TYPES}
_SEQ_CAP: Final = 1 << 26
"""Sequence numbers up to this are tracked in a byte array per publisher; beyond, in a dict."""
_CHUNK_HEAD: Final = struct.Struct("<QQQI")
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")
_RECORD_HEAD: Final = struct.Struct("<BQ")
_AGENT_IN: Final = re.compile(r"agent/([0-9]+)")
"""The agent of an ``agent_lost`` event's source (its liveliness key)."""

Entry = tuple[str, int, Message, int]
"""(key, log time ns, decoded message, payload size in bytes)."""


class AnalysisError(Exception):
    """A file that cannot be analysed at all (missing, not an MCAP, no configuration)."""


# -- reading ---------------------------------------------------------------------------------


@dataclass
class PartialChunk:
    """The chunk a truncated file ends in."""

    offset: int
    """Byte offset of the chunk record in the file."""
    compressed_present: int
    """Bytes of its compressed data present in the file."""
    compressed_size: int
    """Bytes its compressed data should have."""
    uncompressed_size: int
    """Bytes of records it held."""
    recovered_bytes: int = 0
    """Bytes of whole records decompressed and read from it."""
    recovered_messages: int = 0
    lost_messages_estimate: int = 0
    """The unread bytes divided by the mean message record size (an estimate: which messages
    were there is not known)."""


@dataclass
class CorruptChunk:
    """A complete chunk whose data could not be trusted; its records were skipped."""

    offset: int
    reason: str
    messages: int | None
    """Messages in it, from the message indexes that follow it (None without them)."""


@dataclass
class Damage:
    """What the reader could not read."""

    file_size: int = 0
    """Bytes."""
    footer: bool = False
    """The footer was read: the file was finished."""
    data_end: bool = False
    """The data section's end record was read: every message of the file is there."""
    truncated: bool = False
    """The file ends inside a record."""
    cut_offset: int | None = None
    """Byte offset of the first record that is not whole (truncated) or not readable."""
    cut_record: str | None = None
    """Type of that record (``chunk``, ``message_index``, ...; "" when the file ends between
    two records)."""
    error: str | None = None
    """What the mcap reader raised there."""
    partial_chunk: PartialChunk | None = None
    corrupt_chunks: list[CorruptChunk] = field(default_factory=list)
    undecodable: int = 0
    """Messages that did not decode against their channel's schema (skipped)."""
    unknown_schema: int = 0
    """Messages on a ``swarm.*`` channel of a type this version does not know (skipped)."""
    unknown_channel: int = 0
    """Messages on a channel never defined in the readable part of the file, e.g. one first
    registered in a skipped chunk of a file without its summary (skipped)."""

    def as_dict(self) -> dict[str, Any]:
        return {
            "file_size": self.file_size,
            "footer": self.footer,
            "data_end": self.data_end,
            "truncated": self.truncated,
            "cut_offset": self.cut_offset,
            "cut_record": self.cut_record,
            "error": self.error,
            "partial_chunk": None if self.partial_chunk is None else vars(self.partial_chunk),
            "corrupt_chunks": [vars(c) for c in self.corrupt_chunks],
            "undecodable": self.undecodable,
            "unknown_schema": self.unknown_schema,
            "unknown_channel": self.unknown_channel,
        }


def _record_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"unknown (opcode {opcode:#x})"


class RecordingReader:
    """One pass over a recording: :meth:`entries` yields its messages in file order.

    The ``config.json`` attachment and the metadata records are kept as they are met
    (:attr:`config_json`, :attr:`metadata`; in our files the attachment and ``run`` come before
    the first message, ``run_end`` before the last chunk, which the writer holds until it
    finishes); :attr:`damage` is complete once the iteration ends. Schemas and channels are
    taken from the summary section first when the file has one. Raises
    :class:`AnalysisError` if the file cannot be opened or is not an MCAP file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.config_json: bytes | None = None
        self.metadata: dict[str, dict[str, str]] = {}
        self.damage = Damage()
        self.messages = 0
        """Messages returned so far."""
        self.message_bytes = 0
        """Their payload bytes."""
        self.other_channels: dict[str, int] = {}
        """Messages per topic of the channels that are not the project's messages (schema not
        ``swarm.*``: the derived ``/foxglove/*`` views, anything foreign); never decoded."""
        self._types: dict[int, type[Message] | None] = {}
        self._schema_names: dict[int, str] = {}
        self._topics: dict[int, str] = {}
        self._other: set[int] = set()
        self._counting: CorruptChunk | None = None

    # Records, whether met at top level or inside a chunk.
    def _schema(self, record: mr.Schema) -> None:
        self._schema_names[record.id] = record.name

    def _channel(self, record: mr.Channel) -> None:
        self._topics[record.id] = record.topic
        name = self._schema_names.get(record.schema_id, "")
        self._types[record.id] = _TYPES_BY_SCHEMA.get(name)
        if not name.startswith(SCHEMA_PREFIX):
            self._other.add(record.id)
            self.other_channels.setdefault(record.topic, 0)

    def _message(self, channel_id: int, log_time: int, data: bytes) -> Entry | None:
        message_type = self._types.get(channel_id)
        if message_type is None:
            if channel_id in self._other:
                topic = self._topics[channel_id]
                self.other_channels[topic] = self.other_channels.get(topic, 0) + 1
            elif channel_id in self._topics:
                self.damage.unknown_schema += 1
            else:
                self.damage.unknown_channel += 1
            return None
        try:
            message = decode(data, message_type)
        except MessageError:
            self.damage.undecodable += 1
            return None
        self.messages += 1
        self.message_bytes += len(data)
        return self._topics[channel_id], log_time, message, len(data)

    def _data_record(self, record: Any) -> Entry | None:
        """A message (its entry, None if skipped), schema or channel record (None)."""
        if isinstance(record, mr.Message):
            return self._message(record.channel_id, record.log_time, record.data)
        if isinstance(record, mr.Schema):
            self._schema(record)
        elif isinstance(record, mr.Channel):
            self._channel(record)
        return None

    def entries(self) -> Iterator[Entry]:
        """Every message that can be read, in file order."""
        try:
            f = open(self.path, "rb")  # noqa: SIM115 - closed below, across the yields
        except OSError as exc:
            raise AnalysisError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        with f:
            self.damage.file_size = os.fstat(f.fileno()).st_size
            self._preload(f)
            records = iter(StreamReader(f, emit_chunks=True).records)
            while True:
                start = f.tell()
                try:
                    record = next(records)
                except StopIteration:
                    return
                except InvalidMagic as exc:
                    if start == 0:
                        raise AnalysisError(f"{self.path}: not an MCAP file ({exc})") from None
                    self._cut(start, "closing magic", exc)
                    return
                except Exception as exc:  # the mcap reader's errors at a cut or corruption
                    if start == 0:
                        raise AnalysisError(f"{self.path}: not an MCAP file ({exc})") from None
                    yield from self._salvage(f, start, exc)
                    return
                if isinstance(record, mr.MessageIndex):
                    if self._counting is not None:
                        self._counting.messages = (self._counting.messages or 0) + len(
                            record.records
                        )
                    continue
                self._counting = None
                if isinstance(record, mr.Chunk):
                    yield from self._chunk(record, start)
                elif isinstance(record, (mr.Message, mr.Schema, mr.Channel)):
                    entry = self._data_record(record)
                    if entry is not None:
                        yield entry
                elif isinstance(record, mr.Attachment):
                    if record.name == CONFIG_ATTACHMENT and self.config_json is None:
                        self.config_json = bytes(record.data)
                elif isinstance(record, mr.Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, mr.DataEnd):
                    self.damage.data_end = True
                elif isinstance(record, mr.Footer):
                    self.damage.footer = True

    def _preload(self, f: IO[bytes]) -> None:
        """Schemas and channels from the summary section of a finished file (a few records at
        its end), so that a skipped chunk costs only its own messages, not the definitions of
        channels first registered in it."""
        try:
            summary = make_reader(f).get_summary()
        except Exception:  # no usable summary (a cut file): the data section defines them
            summary = None
        f.seek(0)
        if summary is None:
            return
        for schema in summary.schemas.values():
            self._schema(schema)
        for channel in summary.channels.values():
            self._channel(channel)

    def _chunk(self, chunk: mr.Chunk, offset: int) -> Iterator[Entry]:
        try:
            inner = breakup_chunk(chunk, validate_crc=True)
        except Exception as exc:  # CRC mismatch, or data that does not decompress
            # Its size in messages comes from the message indexes that follow it, if any.
            self._counting = CorruptChunk(offset, str(exc), None)
            self.damage.corrupt_chunks.append(self._counting)
            return
        for record in inner:
            entry = self._data_record(record)
            if entry is not None:
                yield entry

    def _cut(self, offset: int, record: str, exc: BaseException) -> None:
        self.damage.truncated = True
        self.damage.cut_offset = offset
        self.damage.cut_record = record
        self.damage.error = f"{type(exc).__name__}: {exc}".rstrip(": ")

    def _salvage(self, f: IO[bytes], start: int, exc: BaseException) -> Iterator[Entry]:
        """The reader failed on the record at ``start``: a cut, or a record that is whole but
        unreadable. From a cut chunk, return the whole records its bytes still hold."""
        f.seek(start)
        head = f.read(_RECORD_HEAD.size)
        if not head:  # the file ends between two records: the rest was never written
            self._cut(start, "", exc)
            return
        if len(head) < _RECORD_HEAD.size:
            self._cut(start, "record header", exc)
            return
        opcode, length = _RECORD_HEAD.unpack(head)
        name = _record_name(opcode)
        if start + _RECORD_HEAD.size + length <= self.damage.file_size:
            # All its bytes are there: not a cut but a record the reader could not parse.
            self.damage.cut_offset = start
            self.damage.cut_record = name
            self.damage.error = f"unreadable {name} record: {type(exc).__name__}: {exc}"
            return
        self._cut(start, name, exc)
        if opcode != Opcode.CHUNK:
            return
        body = f.read()
        fixed = _CHUNK_HEAD.size + 4
        if len(body) < fixed:
            return
        _start_ns, _end_ns, uncompressed_size, _crc = _CHUNK_HEAD.unpack_from(body)
        (name_len,) = struct.unpack_from("<I", body, _CHUNK_HEAD.size)
        if len(body) < fixed + name_len + 8:
            return
        compression = body[fixed : fixed + name_len].decode("utf-8", "replace")
        (data_len,) = struct.unpack_from("<Q", body, fixed + name_len)
        data = body[fixed + name_len + 8 :]
        partial = PartialChunk(
            offset=start,
            compressed_present=len(data),
            compressed_size=data_len,
            uncompressed_size=uncompressed_size,
        )
        self.damage.partial_chunk = partial
        yield from self._partial_records(_decompress_prefix(compression, data), partial)

    def _partial_records(self, data: bytes, partial: PartialChunk) -> Iterator[Entry]:
        view = memoryview(data)
        pos = 0
        sizes = 0
        while pos + _RECORD_HEAD.size <= len(data):
            opcode, length = _RECORD_HEAD.unpack_from(data, pos)
            body_at = pos + _RECORD_HEAD.size
            if body_at + length > len(data):
                break
            body = view[body_at : body_at + length]
            if opcode == Opcode.MESSAGE and length >= _MESSAGE_HEAD.size:
                channel_id, _seq, log_time, _publish = _MESSAGE_HEAD.unpack_from(body)
                partial.recovered_messages += 1
                sizes += _RECORD_HEAD.size + length
                entry = self._message(channel_id, log_time, bytes(body[_MESSAGE_HEAD.size :]))
                if entry is not None:
                    yield entry
            elif opcode == Opcode.SCHEMA:
                self._schema(mr.Schema.read(ReadDataStream(io.BytesIO(bytes(body)))))
            elif opcode == Opcode.CHANNEL:
                self._channel(mr.Channel.read(ReadDataStream(io.BytesIO(bytes(body)))))
            pos = body_at + length
        partial.recovered_bytes = pos
        unread = max(partial.uncompressed_size - pos, 0)
        if partial.recovered_messages:
            mean = sizes / partial.recovered_messages
        elif self.messages:
            mean = _RECORD_HEAD.size + _MESSAGE_HEAD.size + self.message_bytes / self.messages
        else:
            mean = 0.0
        partial.lost_messages_estimate = math.ceil(unread / mean) if mean and unread else 0


def _decompress_prefix(compression: str, data: bytes) -> bytes:
    """As much of a cut chunk's records as its compressed prefix yields (whole blocks)."""
    try:
        if compression == "zstd":
            import zstandard

            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        if compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            out: bytes = lz4.frame.LZ4FrameDecompressor().decompress(data)
            return out
        if compression == "":
            return data
    except Exception:
        return b""
    return b""


def damage_warnings(damage: Damage) -> list[str]:
    """What the reader could not read, one sentence each."""
    out: list[str] = []
    if damage.truncated and damage.data_end:
        out.append(
            f"file truncated at byte {damage.cut_offset} in its summary section (inside a "
            f"{damage.cut_record} record): no data lost"
        )
    elif damage.truncated and not damage.cut_record:
        out.append(f"file ends at byte {damage.cut_offset}, between two records (not finalised)")
    elif damage.truncated:
        text = f"file truncated at byte {damage.cut_offset} inside a {damage.cut_record} record"
        part = damage.partial_chunk
        if part is not None:
            share = part.compressed_present / part.compressed_size if part.compressed_size else 0
            text += (
                f" ({100 * share:.0f} % of it present): {part.recovered_messages} messages "
                f"recovered from it, about {part.lost_messages_estimate} lost"
            )
        out.append(text)
    elif damage.error is not None:
        out.append(f"file unreadable from byte {damage.cut_offset}: {damage.error}")
    elif not damage.footer:
        out.append("file ends without its footer (not finalised)")
    for chunk in damage.corrupt_chunks:
        what = "its records" if chunk.messages is None else f"its {chunk.messages} messages"
        out.append(f"chunk at byte {chunk.offset} skipped ({chunk.reason}): {what} lost")
    if damage.undecodable:
        out.append(f"{damage.undecodable} messages did not decode against their schema: skipped")
    if damage.unknown_schema:
        out.append(f"{damage.unknown_schema} messages of unknown swarm.* types: skipped")
    if damage.unknown_channel:
        out.append(f"{damage.unknown_channel} messages on channels never defined: skipped")
    return out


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
        "undecodable": (
            reader.damage.undecodable + reader.damage.unknown_schema + reader.damage.unknown_channel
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
    for key, log_ns, message, size in reader.entries():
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
        "damage": reader.damage.as_dict(),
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
