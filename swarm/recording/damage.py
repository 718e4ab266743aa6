"""What is wrong with a recording: the one :class:`Damage` type, and its words.

The policy that decides what a damaged file yields is the reader's (swarm/recording/walk.py and
swarm/recording/reader.py; docs/architecture.md, section "Offline analysis"); this module only
describes what it found. Every damage says where (byte offset), what kind, and how many messages
it cost when that is known.
"""

from __future__ import annotations

import datetime as _dt
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any, Final, Literal

__all__ = [
    "Damage",
    "DamageKind",
    "DamagedRecordingError",
    "NotMcapError",
    "PartialChunk",
    "damage_dict",
    "damage_warnings",
    "format_time",
    "losses_unknown",
    "messages_lost",
    "record_kind",
]

_EPOCH_NS: Final = 100_000_000 * 1_000_000_000
"""Log times above this (1973) are taken as wall-clock ns since the Unix epoch."""


class NotMcapError(ValueError):
    """The file is not an MCAP file at all (no MCAP magic at its start): the one thing the reader
    raises for, besides OSError for a file that cannot be read."""


class DamagedRecordingError(ValueError):
    """A damaged recording given to :func:`swarm.recording.reader.read_recording`, which is for
    intact files only (the reader itself reports damage and goes on)."""

    def __init__(self, source: str, damage: list[Damage]) -> None:
        self.damage = damage
        super().__init__(f"{source}: damaged recording: " + "; ".join(damage_warnings(damage)))


DamageKind = Literal["truncated", "crc_mismatch", "unreadable", "undecodable"]


@dataclass(frozen=True)
class PartialChunk:
    """The chunk a truncated file ends in, and what its compressed prefix still gave."""

    compressed_present: int
    """Bytes of its compressed data present in the file."""
    compressed_size: int
    """Bytes its compressed data should have."""
    uncompressed_size: int
    """Bytes of records it held."""
    recovered_bytes: int
    """Bytes of whole records decompressed and read from it."""
    recovered_messages: int
    """Whole message records read from it (returned, as every intact message)."""
    lost_messages_estimate: int
    """The unread bytes divided by the mean message record size (an estimate)."""


@dataclass(frozen=True)
class Damage:
    """One thing wrong with a file.

    ``kind``: ``truncated`` (the file ends inside a record, or before its summary and footer),
    ``crc_mismatch`` (a chunk, attachment or summary whose CRC does not match its content),
    ``unreadable`` (bytes that are not a valid record; messages whose channel record was lost) or
    ``undecodable`` (messages of the project's channels that do not decode against their
    channel's schema, or whose schema is not a message type of this version).
    """

    kind: DamageKind
    offset: int
    """Byte offset in the file where the damaged record (or region) starts."""
    detail: str
    """What was found, in words."""
    record: str = ""
    """Kind of the damaged record (``Chunk``, ``Attachment``, ``Message``...), "" if not known."""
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
    partial: PartialChunk | None = None
    """For a file cut inside a chunk: what its compressed prefix gave."""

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
                f"; messages logged {format_time(self.message_start_time)} .. "
                f"{format_time(self.message_end_time)}"
            )
        if self.partial is not None:
            text += (
                f"; {self.partial.recovered_messages} message(s) read from its intact part, "
                f"about {self.partial.lost_messages_estimate} lost"
            )
        elif self.messages_lost is not None:
            text += f"; {self.messages_lost} message(s) lost"
        elif self.loss_unknown:
            text += "; number of messages lost unknown"
        return text


def messages_lost(damage: Iterable[Damage]) -> int:
    """Messages known to be lost (damaged chunks whose message indexes survived, undecodable
    messages)."""
    return sum(d.messages_lost or 0 for d in damage)


def losses_unknown(damage: Iterable[Damage]) -> bool:
    """Some damage lost an unknown number of messages (a cut or unreadable chunk)."""
    return any(d.loss_unknown for d in damage)


def format_time(t_ns: int) -> str:
    """A log time: seconds, with the UTC date for wall-clock times."""
    if t_ns >= _EPOCH_NS:
        stamp = _dt.datetime.fromtimestamp(t_ns / 1e9, _dt.UTC)
        return stamp.isoformat(timespec="milliseconds").replace("+00:00", "Z")
    return f"{t_ns / 1e9:.3f} s"


def damage_dict(d: Damage) -> dict[str, Any]:
    """One damage as plain JSON types."""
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
        "partial_chunk": None if d.partial is None else vars(d.partial),
    }


def record_kind(record: str) -> str:
    """A record's name in words of the warnings: ``MessageIndex`` -> ``message_index``."""
    return re.sub(r"(?<!^)(?=[A-Z])", "_", record).lower()


def _warning(d: Damage) -> str:
    if d.kind == "undecodable":
        return f"{d.messages_lost} message(s) on {', '.join(d.lost_by_topic)}: {d.detail}: skipped"
    if d.kind == "truncated":
        if d.record == "" and d.length is None:
            return f"file ends at byte {d.offset}, between two records (not finalised)"
        if d.messages_lost == 0:
            return f"file truncated at byte {d.offset} in its summary section: no data lost"
        where = f"a {record_kind(d.record)} record" if d.record else "a record header"
        text = f"file truncated at byte {d.offset} inside {where}"
        part = d.partial
        if part is not None:
            share = part.compressed_present / part.compressed_size if part.compressed_size else 0
            text += (
                f" ({100 * share:.0f} % of it present): {part.recovered_messages} messages "
                f"recovered from it, about {part.lost_messages_estimate} lost"
            )
        return text
    if d.record == "Chunk":
        what = "its records" if d.messages_lost is None else f"its {d.messages_lost} messages"
        return f"chunk at byte {d.offset} skipped ({d.kind}: {d.detail}): {what} lost"
    if d.record == "Summary":
        return f"summary section at byte {d.offset} not used ({d.detail}): no data lost"
    return d.describe()


def damage_warnings(damage: Iterable[Damage]) -> list[str]:
    """What the reader could not read, one sentence each (with the messages it cost)."""
    return [_warning(d) for d in damage]
