"""The one reader of recordings: every message of the project's channels, decoded, streaming.

:class:`RecordingReader` goes once through the file in file order (the walk of
swarm/recording/walk.py: one chunk decompressed at a time) and yields ``(key, log_time ns,
message, payload bytes)`` for each message of a ``swarm.*`` channel. Everything else a reader
of recordings needs comes with it: the ``config.json`` attachment, the metadata records, the
counts of the foreign channels and the list of :class:`~swarm.recording.damage.Damage`.

The policy for a damaged file (the same in docs/architecture.md, section "Offline analysis"):

- **not an MCAP file at all** (no MCAP magic at its start, shorter than it): raises
  :class:`~swarm.recording.damage.NotMcapError`; a file that cannot be read raises OSError.
  Nothing else raises: every other problem is returned around and reported.
- **truncated** (no footer, summary or DataEnd; a cut record): every message before the cut is
  returned. A cut chunk's whole records that its compressed prefix still decompresses to are
  returned too; one ``truncated`` damage says where the file ends, how many messages were read
  from the cut chunk and about how many were lost.
- **a chunk failing its CRC, or not decompressing**: none of its messages is returned; a
  ``crc_mismatch`` / ``unreadable`` damage with the chunk's offset, its time range and, from the
  message indexes after it, how many messages on which topics were lost. The rest is read.
- **a record that does not parse** (garbage after the header, a broken record header): skipped
  by its length or, when its header is implausible, up to the next intact record (the
  resynchronisation of swarm/recording/walk.py); an ``unreadable`` damage each. An attachment
  failing its CRC is skipped (``crc_mismatch``): no ``config.json`` then.
- **a message that does not decode against its channel's schema**, or whose ``swarm.*`` schema
  is not a message type of this version, or a ``swarm/`` topic without a schema: skipped; one
  ``undecodable`` damage per topic and reason, with the count.
- **a foreign channel** (schema not ``swarm.*``: the derived ``/foxglove/*`` views, anything):
  not damage; its messages are never decoded, only counted in :attr:`other_channels`.

What is reported: :attr:`RecordingReader.damage` (complete once the iteration ends) and
:func:`~swarm.recording.damage.damage_warnings` of it, one sentence each with the messages it
cost. :func:`read_recording`, built on the reader, collects a whole small file into a
:class:`Recording` and raises :class:`~swarm.recording.damage.DamagedRecordingError` if the
reader reported anything (it is for intact files: tests, a finished run's summary).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final, NamedTuple

from swarm.core.messages import Message, MessageError, decode
from swarm.recording.damage import Damage, DamagedRecordingError
from swarm.recording.layout import CONFIG_ATTACHMENT, SCHEMA_PREFIX, message_type_named
from swarm.recording.mcapfile import AttachmentInfo, ChannelInfo, McapFile, MetadataInfo
from swarm.recording.walk import Msg, Walker, open_walk

__all__ = [
    "Entry",
    "LoggedMessage",
    "MessageDecoder",
    "Recording",
    "RecordingReader",
    "iter_messages",
    "read_recording",
]

_log = logging.getLogger(__name__)

Entry = tuple[str, int, Message, int]
"""(key, log time ns, decoded message, payload size in bytes)."""

_FOREIGN: Final = "foreign"


@dataclass
class _Problem:
    """Messages of one topic skipped for one reason."""

    count: int
    offset: int
    start: int
    end: int


class MessageDecoder:
    """Decodes the messages of the project's channels and counts those it skips (the policy of
    the module docstring); :meth:`damage` turns the counts into ``undecodable`` damage."""

    def __init__(self) -> None:
        self._types: dict[int, type[Message] | str] = {}
        self._problems: dict[tuple[str, str], _Problem] = {}
        self._reasons: dict[tuple[str, str], str] = {}

    def message_type(self, channel: ChannelInfo) -> type[Message] | str:
        """The message type of a channel; ``"foreign"``, or why its messages cannot be read."""
        found = self._types.get(channel.id)
        if found is None:
            found = self._types[channel.id] = _channel_type(channel)
        return found

    def decode(self, msg: Msg) -> Message | None:
        """The message, None if it is skipped (foreign, or counted as undecodable)."""
        kind = self.message_type(msg.channel)
        if isinstance(kind, str):
            if kind != _FOREIGN:
                self._skip(msg, kind)
            return None
        try:
            return decode(msg.data, kind)
        except MessageError as exc:
            self._skip(msg, f"does not decode against its schema {msg.channel.schema_name} ({exc})")
            return None

    def _skip(self, msg: Msg, reason: str) -> None:
        # One reason per topic: the first decode error's text stands for the others.
        key = (msg.channel.topic, reason if not reason.startswith("does not") else "decode")
        problem = self._problems.get(key)
        if problem is None:
            self._problems[key] = _Problem(1, msg.offset, msg.log_time, msg.log_time)
            self._reasons[key] = reason
        else:
            problem.count += 1
            problem.start = min(problem.start, msg.log_time)
            problem.end = max(problem.end, msg.log_time)

    def damage(self) -> list[Damage]:
        """One ``undecodable`` damage per topic and reason, in the order first met."""
        return [
            Damage(
                kind="undecodable",
                offset=p.offset,
                record="Message",
                detail=self._reasons[key],
                message_start_time=p.start,
                message_end_time=p.end,
                messages_lost=p.count,
                lost_by_topic={key[0]: p.count},
            )
            for key, p in self._problems.items()
        ]


def _channel_type(channel: ChannelInfo) -> type[Message] | str:
    name = channel.schema_name
    if name.startswith(SCHEMA_PREFIX):
        message_type = message_type_named(name)
        if message_type is None:
            return f"unknown schema {name!r} (not a message type of this version)"
        return message_type
    if channel.topic.startswith("swarm/"):
        lost = " (its schema record was lost)" if name == "?" else ""
        return f"channel {channel.topic!r} has no schema{lost}"
    return _FOREIGN


class RecordingReader:
    """One streaming pass over a recording (the policy is the module docstring's).

    :meth:`entries` yields the messages in file order. :attr:`config_json` and :attr:`metadata`
    are filled as the records are met (in our files the attachment and ``run`` come before the
    first message, ``run_end`` before the last chunk); :attr:`damage`, :attr:`channels` and
    :attr:`other_schemas` are complete once the iteration ends. ``source`` is a path or a
    binary stream (read into memory: small files only).
    """

    def __init__(self, source: str | Path | IO[bytes]) -> None:
        self.source = source
        self.path = Path(source) if isinstance(source, str | Path) else Path("<stream>")
        self.config_json: bytes | None = None
        """The first intact ``config.json`` attachment."""
        self.metadata: dict[str, dict[str, str]] = {}
        """Metadata records by name (the last one of a name wins)."""
        self.damage: list[Damage] = []
        self.messages = 0
        """Messages returned so far."""
        self.last_publish_ns: int | None = None
        """The ``publish_time`` of the entry returned last: the recorder's clock at receipt
        (``swarm run``: the wall clock; log_time is simulated time, swarm/recording/writer.py)."""
        self.message_bytes = 0
        """Their payload bytes."""
        self.other_channels: dict[str, int] = {}
        """Messages per topic of the foreign channels (never decoded)."""
        self.channels: dict[str, str] = {}
        """Key -> schema name of the project's channels (after the iteration)."""
        self.other_schemas: dict[str, str] = {}
        """Topic -> schema name ("" for none) of the foreign channels (after the iteration)."""
        self.size_bytes = 0

    def entries(self) -> Iterator[Entry]:
        """Every message of the project's channels that can be read, in file order. Raises
        OSError or :class:`~swarm.recording.damage.NotMcapError` before the first one."""
        f, walker = open_walk(self.source)
        self.size_bytes = f.size
        decoder = MessageDecoder()
        return self._entries(f, walker, decoder)

    def _entries(self, f: McapFile, walker: Walker, decoder: MessageDecoder) -> Iterator[Entry]:
        other = self.other_channels
        with f:
            for event in walker.events():
                if type(event) is Msg:
                    message = decoder.decode(event)
                    if message is None:
                        if decoder.message_type(event.channel) == _FOREIGN:
                            topic = event.channel.topic
                            other[topic] = other.get(topic, 0) + 1
                        continue
                    size = len(event.data)
                    self.messages += 1
                    self.message_bytes += size
                    self.last_publish_ns = event.publish_time
                    yield event.channel.topic, event.log_time, message, size
                elif isinstance(event, ChannelInfo):
                    if decoder.message_type(event) == _FOREIGN:
                        self.other_schemas[event.topic] = event.schema_name
                        other.setdefault(event.topic, 0)
                    else:
                        self.channels[event.topic] = event.schema_name
                elif isinstance(event, AttachmentInfo):
                    if event.name == CONFIG_ATTACHMENT and self.config_json is None:
                        self.config_json = event.data
                elif isinstance(event, MetadataInfo):
                    self.metadata[event.name] = dict(event.values)
                elif isinstance(event, Damage):
                    self.damage.append(event)
        self.damage.extend(decoder.damage())


class LoggedMessage(NamedTuple):
    """One intact message of any channel, as :func:`iter_messages` yields it (not decoded)."""

    topic: str
    schema: str
    """Schema name ("" for a channel without schema)."""
    log_time: int
    """ns, the recorder's clock."""
    data: bytes


def _log_damage(damage: Damage) -> None:
    _log.warning("damaged recording: %s", damage.describe())


def iter_messages(
    path: str | Path, *, on_damage: Callable[[Damage], None] | None = None
) -> Iterator[LoggedMessage]:
    """Every intact message of every channel, in file order, undecoded (``swarm log`` and
    tests). Each damage of the walk is passed to ``on_damage`` when met (default: logged as a
    warning). Raises :class:`~swarm.recording.damage.NotMcapError` at once for a file that is
    not MCAP."""
    f, walker = open_walk(path)
    report = on_damage or _log_damage

    def generate() -> Iterator[LoggedMessage]:
        with f:
            for event in walker.events():
                if type(event) is Msg:
                    channel = event.channel
                    yield LoggedMessage(
                        channel.topic, channel.schema_name, event.log_time, event.data
                    )
                elif isinstance(event, Damage):
                    report(event)

    return generate()


@dataclass(frozen=True)
class Recording:
    """A whole recording in memory (for tests and small files), as :func:`read_recording`
    collects it from :class:`RecordingReader`."""

    config_json: bytes | None
    """The ``config.json`` attachment, or None if absent."""
    metadata: dict[str, dict[str, str]]
    """Metadata records by name (``run``, ``run_end``)."""
    messages: list[tuple[str, int, Message]]
    """(key, log_time ns, decoded message) of every ``swarm.`` channel, in file order."""
    channels: dict[str, str]
    """Key -> schema name, of the ``swarm.`` channels only."""
    other_channels: dict[str, str] = field(default_factory=dict)
    """Topic -> schema name ("" without a schema) of the foreign channels (the derived
    ``/foxglove/*`` ones, anything else); their messages are skipped."""
    other_counts: dict[str, int] = field(default_factory=dict)
    """Messages skipped, per topic of ``other_channels``."""


def read_recording(source: IO[bytes] | str | Path) -> Recording:
    """Collect an intact recording with :class:`RecordingReader`.

    Raises :class:`~swarm.recording.damage.DamagedRecordingError` (a ValueError; its message
    has the reader's warnings) if the reader reported any damage, NotMcapError for a file that
    is not MCAP, OSError for one that cannot be read.
    """
    reader = RecordingReader(source)
    messages = [(key, log_ns, message) for key, log_ns, message, _size in reader.entries()]
    if reader.damage:
        raise DamagedRecordingError(str(source), reader.damage)
    return Recording(
        config_json=reader.config_json,
        metadata=reader.metadata,
        messages=messages,
        channels=reader.channels,
        other_channels=reader.other_schemas,
        other_counts={t: n for t, n in reader.other_channels.items() if n},
    )
