"""The recorder: a run's messages in one MCAP file (docs/architecture.md, "Roles and the bus").

Crash consistency: the header, the ``config.json`` attachment and the ``run`` metadata are
flushed to the kernel as soon as the recorder is constructed. Given ``chunk_limits`` (the
recorder process, ``swarm record``, passes them), the open chunk is also closed and flushed when
it is 0.5 s old, in wall clock or in simulated time (swarm/recording/chunk_policy.py), besides
the mcap writer's own 1 MiB size limit: a recorder killed with SIGKILL at any moment leaves a
file that ``swarm log recover`` turns into a valid recording ending within 1 s of the last
message it had received (docs/architecture.md, the recorder; docs/decisions.md). Without them
(``swarm sim``, one process whose log times are simulated) chunks close by size only.

Layout of a recording (profile ``swarm``), written in zstd-compressed chunks:

- one channel per concrete key (topic = the key, created on the key's first message),
  ``message_encoding`` ``json``, channel metadata ``{"message_type": "<type name>"}``;
- one schema per message type, named ``swarm.<TypeName>`` (e.g. ``swarm.Sensors``), encoding
  ``jsonschema``, data = :func:`channel_schema` (the message type's JSON Schema in the form
  Foxglove's reader takes, swarm/recording/foxglove_schema.py; recordings made before it hold
  :func:`swarm.core.messages.json_schema`, which the reader never needs);
- an attachment ``config.json`` (``application/json``): the resolved configuration of the run;
- a metadata record ``run`` (``run_id`` and the caller's metadata), written at start, and a
  metadata record ``run_end`` (``status``, ``recorded``, ``rejected``, ...) written at close.

Time (docs/decisions.md, "log_time is the simulated time"): given ``sim_step_ns`` (the control
period Ts in ns; ``swarm sim`` and ``swarm run`` pass it), a message's ``log_time`` is the
simulated time of the control step it belongs to, ``t_k = k Ts`` on the epoch t = 0 at step 0
(so 0 ns is step 0, and a recording spans exactly the flight's simulated duration): its
``step`` field times ``sim_step_ns``. What carries no trusted step (a rejected payload, an
impostor, the recorder's own events, the configuration attachment) takes the time of the last
step the world's clock announced. ``publish_time`` is the injected clock read at receipt
(``swarm run``: the wall clock; ``swarm sim``: the simulated time). Without ``sim_step_ns``
both are that injected clock (tests). Several messages share a log time (every message of a
step); readers go in file order (swarm/recording/reader.py), Foxglove by log time.
``sequence`` is the message's ``seq`` modulo 2**32 (the MCAP field is a uint32; the full value
stays in the payload).

A payload that is not a valid message for its key is never written on a data channel: it is
counted in ``rejected`` (per key and reason, docs/admission.md), logged, and
:class:`~swarm.core.messages.Event` of kind ``rejected_message`` (publisher ``recorder``) with
the running count are written on the run's events channel instead: for the first of each key
and reason, every 1000th, and the last at close. A valid message whose publisher cannot have
sent it on its key (swarm/core/admission.py) is recorded, counted in ``impostors``, on a
channel of its own with the same topic and channel metadata ``impostor: true``.

Derived channels (swarm/recording/foxglove.py): after each recorded
:class:`~swarm.core.messages.Truth`, the recorder writes its Foxglove views, with the Truth's log
time:

- ``/foxglove/scene`` (schema ``foxglove.SceneUpdate``), ``/foxglove/poses``
  (``foxglove.PosesInFrame``), ``/foxglove/transforms`` (``foxglove.FrameTransforms``) and, when
  ``config.json`` is a scenario with as many UAVs as the Truth, ``/foxglove/formation_errors``
  (``uav_swarm_sil.FormationErrors``);
- after each Event it records (the world's, an agent's, its own ``rejected_message``), its line
  on ``/foxglove/log`` (``foxglove.Log``), with the Event's log time; the world's ``Faults``
  set the state of the sensing links the scene draws;
- ``message_encoding`` ``json``, schema encoding ``jsonschema`` (this project's own minimal
  schema of the emitted fields), channel metadata ``{"derived_from": "<truth or events key>"}``;
  ``sequence`` counts per derived channel from 0.

They are counted in ``derived`` (run_end ``derived``), never in ``recorded``: the file holds
``recorded + rejected + derived`` messages. A failure while deriving is logged and counted in
``derive_failures``; it never costs a swarm message. Given a ``live`` sink
(:class:`LiveSink`; ``--live``, swarm/recording/live.py), every derived message also goes to it,
after it is written: the one place that computes the views feeds the file and the viewer.

Reading is swarm/recording/reader.py's (the one reader); :func:`read_recording` and
:class:`Recording` are imported here too, for the callers that import them from this module.
"""

from __future__ import annotations

import functools
import io
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from importlib.metadata import PackageNotFoundError, version
from types import TracebackType
from typing import IO, Final, Protocol

import msgspec
from mcap.exceptions import UnsupportedCompressionError
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.admission import (
    Detail,
    LastPayloads,
    RejectionBook,
    detail_text,
    publisher_may_send,
)
from swarm.core.messages import (
    NO_TELEMETRY,
    Clock,
    Command,
    Event,
    Faults,
    Message,
    MessageError,
    Telemetry,
    Truth,
    carried_telemetry,
    decode,
    decode_or_none,
    encode,
    schema_type,
    undecodable_reason,
)
from swarm.recording.chunk_policy import ChunkAge, ChunkLimits
from swarm.recording.foxglove import SCHEMAS as DERIVED_SCHEMAS
from swarm.recording.foxglove import FoxgloveDeriver
from swarm.recording.foxglove_schema import foxglove_schema_bytes
from swarm.recording.layout import (
    CONFIG_ATTACHMENT,
    IMPOSTOR_METADATA,
    PROFILE,
    RECORDER_PUBLISHER,
    REJECTED_KIND,
    RUN_END_METADATA,
    RUN_METADATA,
    SCHEMA_PREFIX,
    schema_name,
)
from swarm.recording.reader import Recording, read_recording
from swarm.transport.bus import Bus, Subscription

__all__ = [
    "CONFIG_ATTACHMENT",
    "PROFILE",
    "RECORDER_PUBLISHER",
    "REJECTED_KIND",
    "RUN_END_METADATA",
    "RUN_METADATA",
    "SCHEMA_PREFIX",
    "LiveSink",
    "Recorder",
    "Recording",
    "channel_schema",
    "read_recording",
    "schema_name",
    "sim_step_ns",
]

_log = logging.getLogger(__name__)

_UINT32 = 1 << 32
_MAX_LOG_NS = (1 << 63) - 1
"""The largest log time written (a forged step far in the future is clamped, not a crash)."""
_LOG_FIRST = 10
"""Rejections logged one by one; after that, one line a :data:`LOG_EVERY_S` (failed Foxglove
views: one line per 100)."""
LOG_EVERY_S = 1.0
"""After the first :data:`_LOG_FIRST`, at most one log line per this many seconds, with the
count since the last one: a flood of 20,000 rejections a second costs a line a second, not 200
(the recorder's log of a one-minute flood was 2.3 MB at one line per 100)."""

try:
    _VERSION = version("uav-swarm-sil")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    _VERSION = "0+unknown"
LIBRARY: Final = f"uav-swarm-sil/{_VERSION} recorder ({LIBRARY_IDENTIFIER})"


@functools.cache
def _compression() -> CompressionType:
    # mcap 1.6 depends on both zstandard and lz4, so zstd is the normal case; the fallbacks only
    # matter for an installation that dropped them.
    for candidate in (CompressionType.ZSTD, CompressionType.LZ4):
        try:
            Writer(io.BytesIO(), compression=candidate)
        except UnsupportedCompressionError:
            continue
        return candidate
    return CompressionType.NONE


def sim_step_ns(scenario: cfg.Scenario) -> int:
    """The control period Ts of ``scenario`` in ns: the ``sim_step_ns`` of its recorder."""
    return round(scenario.time.ts_s * 1e9)


@functools.cache
def channel_schema(message_type: type[Message]) -> bytes:
    """The JSON Schema written for a message type's channels: msgspec's schema of the struct in
    the form Foxglove's reader takes (swarm/recording/foxglove_schema.py), titled
    ``swarm.<TypeName>``. Every valid message of the type validates against it."""
    schema = msgspec.json.schema(schema_type(message_type))
    return foxglove_schema_bytes(schema, title=schema_name(message_type))


class LiveSink(Protocol):
    """Where the derived messages also go as they are written (swarm/recording/live.py).
    Neither call may block or raise: the recorder runs on the lockstep's critical path in
    ``swarm sim``."""

    def derived(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        """One derived message (a /foxglove/* topic, its JSON payload, its log time)."""

    def time(self, log_time_ns: int) -> None:
        """The simulated time of the Truth whose views were just given."""


def ending(exc: BaseException) -> tuple[str, str]:
    """(status, error) of a run ended by ``exc``, for its final clock and its recording's
    ``run_end``: ``interrupted`` for Ctrl-C (KeyboardInterrupt), ``failed`` for anything
    else."""
    status = "interrupted" if isinstance(exc, KeyboardInterrupt) else "failed"
    return status, f"{type(exc).__name__}: {exc}"


class Recorder:
    """Writes every message it is given into one MCAP stream.

    ``output`` is a binary stream that supports ``tell()`` (a file opened ``"wb"``, a BytesIO);
    the recorder never closes it. ``log_time_ns`` is the clock stamped on every record
    (e.g. ``time.time_ns``; tests pass a counter). Thread-safe: callbacks may arrive from any
    thread. Use as a context manager, or call :meth:`close` (idempotent) when done.

    ``chunk_limits`` (None: none) bounds the open chunk's age (swarm/recording/chunk_policy.py),
    measured on ``wall_clock_s`` (seconds, monotonic) and on the world's ``Clock.t_s``;
    ``chunk_size`` is the mcap writer's size limit, bytes. Whoever runs a recorder with limits
    calls :meth:`flush_if_due` now and then, so that a chunk whose messages stopped coming
    reaches the file too.

    ``sim_step_ns`` (None: none) makes ``log_time`` simulated time, ``log_time_ns`` then giving
    ``publish_time`` only (the module docstring, "Time"). ``live`` (None: none) also gets every
    derived message (the module docstring, "Derived channels").
    """

    def __init__(
        self,
        output: IO[bytes],
        *,
        run_id: str,
        config_json: bytes,
        metadata: Mapping[str, str],
        log_time_ns: Callable[[], int],
        chunk_size: int = 1 << 20,
        chunk_limits: ChunkLimits | None = None,
        wall_clock_s: Callable[[], float] = time.monotonic,
        sim_step_ns: int | None = None,
        live: LiveSink | None = None,
    ) -> None:
        if sim_step_ns is not None and sim_step_ns <= 0:
            raise ValueError(f"sim_step_ns must be positive, not {sim_step_ns}")
        self._sim_step_ns = sim_step_ns
        self._live = live
        self.run_id = keys.check_run_id(run_id)
        self._prefix = keys.run_prefix(run_id) + "/"
        self._events_key = keys.events(run_id)
        self._log_time_ns = log_time_ns
        self._lock = threading.RLock()
        self._closed = False
        self._closing = False
        """Set first thing by close(): from then on messages are ignored without the lock."""
        self._subscriptions: list[Subscription] = []
        self._schemas: dict[type[Message], int] = {}
        self._channels: dict[str, int] = {}
        self._impostor_channels: dict[str, int] = {}
        """Channels of the messages whose publisher cannot have sent them (same topic, channel
        metadata ``impostor``: ``true``); the analysis sets them aside."""
        self._event_seq = 0
        self._last_step = 0
        self._last_t_s = 0.0

        self.recorded = 0
        """Valid messages received and written on their channels."""
        self.carried = 0
        """Telemetry messages that came inside a command (docs/protocol.md, "Telemetry in the
        command"): messages of their own for the counts, without a publication of their own."""
        self.rejected = 0
        """Payloads that were not valid messages for their key (each noted by an Event)."""
        self.impostors = 0
        """Valid messages whose publisher cannot have sent them on their key
        (swarm/core/admission.py): written on a channel of their own marked ``impostor``."""
        self._book = RejectionBook()
        self.ignored_after_close = 0
        """Payloads received after close (not written)."""
        self.counts: dict[str, int] = {}
        """Valid messages recorded, per key."""
        self._last_payload = LastPayloads()
        """The last payload seen on each key (a byte-identical repeat is a duplicate)."""
        self._wall_clock_s = wall_clock_s
        self._rejections_logged_at = (0, -math.inf)
        """(rejections so far, wall-clock s) at the last rejection logged."""
        self.derived = 0
        """Messages written on the derived ``/foxglove/*`` channels (not in ``recorded``)."""
        self.derived_counts: dict[str, int] = {}
        """Derived messages written, per topic."""
        self.derive_failures = 0
        """Truth messages whose Foxglove views could not be derived (each logged)."""
        self._foxglove = FoxgloveDeriver.from_config_json(bytes(config_json))
        self._derived_schemas: dict[str, int] = {}
        self._derived_channels: dict[str, int] = {}
        self._chunk_age = None if chunk_limits is None else ChunkAge(chunk_limits, wall_clock_s)
        self.chunks_closed_by_age = 0
        """Chunks closed (and flushed) by the age policy rather than by the writer's size limit."""

        # mcap wraps a raw (unbuffered) stream in a BufferedWriter that it never flushes (the
        # file stays empty until that wrapper is collected, which also closes the caller's
        # file); wrap it ourselves so that close() can flush and detach it.
        self._own_buffer: io.BufferedWriter | None = None
        stream: IO[bytes] = output
        if isinstance(output, io.RawIOBase):
            self._own_buffer = io.BufferedWriter(output)
            stream = self._own_buffer
        self._output = stream
        self._writer = Writer(stream, chunk_size=chunk_size, compression=_compression())
        self._writer.start(profile=PROFILE, library=LIBRARY)
        now = self._now_log_ns()
        self._writer.add_attachment(
            create_time=now,
            log_time=now,
            name=CONFIG_ATTACHMENT,
            media_type="application/json",
            data=bytes(config_json),
        )
        run_metadata = {str(k): str(v) for k, v in metadata.items()}
        run_metadata["run_id"] = run_id  # the recorder's own run id wins over the caller's
        self._writer.add_metadata(RUN_METADATA, run_metadata)
        # On disk before the first message: a recorder killed now leaves an empty but valid
        # recording (header, configuration, run metadata), not a 0-byte file.
        self._output.flush()

    # -- subscription ------------------------------------------------------------------------

    def attach(self, bus: Bus) -> None:
        """Subscribe to every key of the run (``swarm/<run>/**``) on ``bus``."""
        with self._lock:
            if self._closed:
                raise RuntimeError("attach on a closed recorder")
            self._subscriptions.append(bus.subscribe(keys.all_keys(self.run_id), self.on_message))

    # -- recording ---------------------------------------------------------------------------

    def on_message(self, key: str, payload: bytes) -> bool:
        """Validate one publication and write it (or an Event saying why it was rejected);
        whether a message from a publisher that may send it was written."""
        if self._closing:
            # Checked before the lock: a thread delivering a backlog would otherwise win the
            # lock again and again and starve close() (seen: a recorder interrupted mid-run
            # then missed its shutdown deadline and left its file unfinished).
            self.ignored_after_close += 1
            if self.ignored_after_close == 1:
                _log.warning("recorder for run %r is closed: ignoring %r", self.run_id, key)
            return False
        with self._lock:
            if self._closed:
                self.ignored_after_close += 1
                if self.ignored_after_close == 1:
                    _log.warning("recorder for run %r is closed: ignoring %r", self.run_id, key)
                return False
            genuine = self.recorded - self.impostors
            sim_t_s = self._record(key, payload)
            if self._chunk_age is not None and self._chunk_age.added(sim_t_s):
                self._close_chunk()
            return self.recorded - self.impostors > genuine

    def _record(self, key: str, payload: bytes) -> float | None:
        """Write one publication (or its rejection); the world's time if it is a clock.

        A payload equal, byte for byte, to the last one on its key is a ``duplicate``, counted
        and not decoded or written again: a real publisher's messages always differ (their
        seq), and a flood of one forged message then costs a comparison, not a record each
        (docs/admission.md, "Floods")."""
        publish_time = self._log_time_ns()
        log_time = self._now_log_ns(publish_time)
        if self._last_payload.repeat(key, payload):
            self._reject(
                key, "duplicate", "the last payload on its key again", len(payload), log_time
            )
            return None
        message_type = keys.message_type_for(key) if key.startswith(self._prefix) else None
        if message_type is None:
            self._reject(
                key, "foreign_key", "not a message key of this run", len(payload), log_time
            )
            return None
        message = decode_or_none(payload, message_type)
        if message is None:
            why = functools.partial(undecodable_reason, payload, message_type)
            self._reject(key, "undecodable", why, len(payload), log_time)
            return None
        data, carried = bytes(payload), None
        command = message if isinstance(message, Command) else None
        if command is not None and command.telemetry is not NO_TELEMETRY:
            carried = carried_telemetry(command)  # None for "telemetry": null
            # the command as it would have come without it
            data = encode(msgspec.structs.replace(command, telemetry=NO_TELEMETRY))
        impostor, log_time = self._write_valid(
            key, message_type, message, data, log_time, publish_time
        )
        if command is not None and carried is not None:
            self._record_carried(key, command, carried, publish_time)
        if impostor:
            return None  # neither the recorder's clock nor a view of the truth
        if isinstance(message, Clock):
            self._last_step, self._last_t_s = message.step, message.t_s
            return message.t_s
        if isinstance(message, Truth):
            self._derive(key, message, log_time)
        elif isinstance(message, Faults):
            self._foxglove.note_faults(message)
        elif isinstance(message, Event):
            self._derive(key, message, log_time)
        return None

    def _record_carried(
        self, command_key: str, command: Command, data: bytes, publish_time: int
    ) -> None:
        """Write the telemetry a command carried on its agent's telemetry key, as if it had
        come there (docs/protocol.md, "Telemetry in the command"); rejected on that key if it
        is no Telemetry, names another publisher, agent or step than its command, or reuses
        its command's seq."""
        self.carried += 1
        key = command_key.removesuffix("cmd") + "telemetry"
        log_time = self._now_log_ns(publish_time)
        try:
            telemetry = decode(data, Telemetry)
        except MessageError as exc:
            self._reject(key, "undecodable", f"in the command: {exc}", len(data), log_time)
            return
        ours = (command.publisher, command.agent, command.step)
        if (telemetry.publisher, telemetry.agent, telemetry.step) != ours or (
            telemetry.seq == command.seq  # one seq, two messages: the counts would see a repeat
        ):
            detail = (
                f"telemetry of {telemetry.publisher!r}, agent {telemetry.agent}, step "
                f"{telemetry.step}, seq {telemetry.seq} in the command of {ours[0]!r}, agent "
                f"{ours[1]}, step {ours[2]}, seq {command.seq}"
            )
            self._reject(key, "mismatch", detail, len(data), log_time)
            return
        self._write_valid(key, Telemetry, telemetry, data, log_time, publish_time)

    def _write_valid(
        self,
        key: str,
        message_type: type[Message],
        message: Message,
        data: bytes,
        log_time: int,
        publish_time: int,
    ) -> tuple[bool, int]:
        """Write a valid message on its channel, or on its impostor channel if its publisher
        cannot have sent it on ``key``; log time: its step's (with ``sim_step_ns``), unless an
        impostor's, which keeps ``log_time``. Returns (impostor, the log time written)."""
        impostor = not publisher_may_send(key, message.publisher)
        if impostor:
            self.impostors += 1
        elif self._sim_step_ns is not None:
            log_time = self._step_log_ns(message.step)
        self._write(
            key,
            message_type,
            message.seq,
            data,
            log_time,
            impostor=impostor,
            publish_time=publish_time,
        )
        self.recorded += 1
        self.counts[key] = self.counts.get(key, 0) + 1
        return impostor, log_time

    # -- time --------------------------------------------------------------------------------

    def _step_log_ns(self, step: int) -> int:
        """The log time of step ``step``: k Ts in ns (within MCAP's uint64)."""
        assert self._sim_step_ns is not None
        return min(step * self._sim_step_ns, _MAX_LOG_NS)

    def _now_log_ns(self, publish_time: int | None = None) -> int:
        """The log time of something without a trusted step of its own: the last step the
        world's clock announced (simulated time), or the injected clock."""
        if self._sim_step_ns is not None:
            return self._step_log_ns(self._last_step)
        return self._log_time_ns() if publish_time is None else publish_time

    # -- chunks ------------------------------------------------------------------------------

    def _close_chunk(self) -> None:
        """Write the open chunk and flush every buffer to the kernel (no fsync: a SIGKILLed
        process loses nothing the kernel holds)."""
        self._writer.flush()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
        if self._chunk_age is not None:
            self._chunk_age.closed()
        self.chunks_closed_by_age += 1

    def flush_if_due(self) -> bool:
        """Close and flush the open chunk if it has reached its age limit; True if it did.

        Never waits: while a message is being written, its own check decides.
        """
        if self._chunk_age is None or self._closing or not self._lock.acquire(blocking=False):
            return False
        try:
            if self._closed or not self._chunk_age.due():
                return False
            self._close_chunk()
            return True
        finally:
            self._lock.release()

    def _derive(self, key: str, message: Truth | Event, log_time: int) -> None:
        """Write the Foxglove views of one recorded Truth, or the log line of an Event
        (swarm/recording/foxglove.py)."""
        try:
            if isinstance(message, Truth):
                derived = self._foxglove.derive(message, log_time)
            else:
                derived = self._foxglove.derive_event(message, log_time)
        except Exception:
            self.derive_failures += 1
            if self.derive_failures <= _LOG_FIRST or self.derive_failures % 100 == 0:
                _log.exception(
                    "recorder: deriving the Foxglove views of %r step %d failed (%d so far)",
                    key,
                    message.step,
                    self.derive_failures,
                )
            return
        for topic, data in derived:
            channel_id = self._derived_channels.get(topic)
            if channel_id is None:
                channel_id = self._register_derived(topic, key)
            count = self.derived_counts.get(topic, 0)
            self._writer.add_message(
                channel_id=channel_id,
                log_time=log_time,
                data=data,
                publish_time=log_time,
                sequence=count % _UINT32,
            )
            self.derived_counts[topic] = count + 1
            self.derived += 1
        live = self._live
        if live is not None:
            for topic, data in derived:
                live.derived(topic, data, log_time)
            if isinstance(message, Truth):
                live.time(log_time)

    def _register_derived(self, topic: str, source_key: str) -> int:
        name, schema = DERIVED_SCHEMAS[topic]
        schema_id = self._derived_schemas.get(name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=name, encoding=SchemaEncoding.JSONSchema, data=schema
            )
            self._derived_schemas[name] = schema_id
        channel_id: int = self._writer.register_channel(
            topic=topic,
            message_encoding=MessageEncoding.JSON,
            schema_id=schema_id,
            metadata={"derived_from": source_key},
        )
        self._derived_channels[topic] = channel_id
        return channel_id

    def _reject(self, key: str, reason: str, detail: Detail, size: int, log_time: int) -> None:
        """Count a rejected payload per key and reason (docs/admission.md); the first of each,
        every 1000th and the last (at close) are written as ``rejected_message`` events with
        the running count, so a flood costs a few events."""
        self.rejected += 1
        counted, count = self._book.note(key, reason)
        self._log_rejection(key, detail)
        if count == 1 or count % 1000 == 0:
            self._book.published(counted, reason)
            self._rejection_event(
                counted,
                reason,
                count,
                f"rejected {size}-byte payload on {key!r}: {detail_text(detail)}",
                log_time,
            )

    def _log_rejection(self, key: str, detail: Detail) -> None:
        """Log the first :data:`_LOG_FIRST` rejections, then one a :data:`LOG_EVERY_S`."""
        rejected, now = self.rejected, self._wall_clock_s()
        last_count, last_s = self._rejections_logged_at
        if rejected > _LOG_FIRST and now - last_s < LOG_EVERY_S:
            return
        self._rejections_logged_at = (rejected, now)
        since = f", {rejected - last_count} since the last line" if rejected > _LOG_FIRST else ""
        _log.warning(
            "recorder rejected a payload on %r (%d rejected so far%s): %s",
            key,
            rejected,
            since,
            detail_text(detail),
        )

    def _rejection_event(
        self, key: str, reason: str, count: int, detail: str, log_time: int
    ) -> None:
        event = Event(
            publisher=RECORDER_PUBLISHER,
            step=self._last_step,
            seq=self._event_seq,
            t_s=self._last_t_s,
            kind=REJECTED_KIND,
            detail=detail,
            source=key,
            reason=reason,
            count=count,
        )
        self._event_seq += 1
        self._write(self._events_key, Event, event.seq, encode(event), log_time)
        self._derive(self._events_key, event, log_time)

    def _write(
        self,
        key: str,
        message_type: type[Message],
        seq: int,
        data: bytes,
        log_time: int,
        *,
        impostor: bool = False,
        publish_time: int | None = None,
    ) -> None:
        channels = self._impostor_channels if impostor else self._channels
        channel_id = channels.get(key)
        if channel_id is None:
            metadata = {"message_type": message_type.__name__}
            if impostor:
                metadata[IMPOSTOR_METADATA] = "true"
            channel_id = self._writer.register_channel(
                topic=key,
                message_encoding=MessageEncoding.JSON,
                schema_id=self._schema_id(message_type),
                metadata=metadata,
            )
            channels[key] = channel_id
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time,
            data=data,
            publish_time=log_time if publish_time is None else publish_time,
            sequence=seq % _UINT32,
        )

    def _schema_id(self, message_type: type[Message]) -> int:
        schema_id = self._schemas.get(message_type)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                name=schema_name(message_type),
                encoding=SchemaEncoding.JSONSchema,
                data=channel_schema(message_type),
            )
            self._schemas[message_type] = schema_id
        return schema_id

    # -- closing -----------------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self, *, status: str = "ok", error: str | None = None) -> None:
        """Unsubscribe, write the ``run_end`` metadata and finish the file. Idempotent.

        The output stream is flushed, not closed.
        """
        self._closing = True
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subscriptions, self._subscriptions = self._subscriptions, []
        # Outside the lock: a bus may hold its own lock while delivering to on_message.
        for sub in subscriptions:
            try:
                sub.close()
            except Exception:
                _log.exception("recorder: closing a subscription failed")
        with self._lock:
            now = self._now_log_ns()
            for key, reason, count in list(self._book.take_unpublished()):
                self._rejection_event(key, reason, count, f"{count} rejected ({reason})", now)
            end = {
                "status": status,
                "recorded": str(self.recorded),
                "rejected": str(self.rejected),
                "impostors": str(self.impostors),
                "channels": str(len(self._channels)),
                "derived": str(self.derived),
            }
            if self.derive_failures:
                end["derive_failures"] = str(self.derive_failures)
            if error is not None:
                end["error"] = error
            try:
                self._writer.add_metadata(RUN_END_METADATA, end)
            finally:
                self._writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
                if self._own_buffer is not None:
                    self._own_buffer.flush()
                    self._own_buffer.detach()
                else:
                    self._output.flush()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is None:
            self.close(status="ok")
        else:
            status, error = ending(exc)
            self.close(status=status, error=error)
