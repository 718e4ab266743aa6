"""Every message of the emulator, one typed struct each (docs/architecture.md, "Messages").

The wire encoding is JSON. One definition gives the encoder, the validating decoder and the JSON
Schema written into each MCAP channel. Every message carries ``publisher`` (who sent it),
``step`` (the control period it belongs to) and ``seq`` (a per-publisher counter starting at 0,
so that loss and duplication can be counted from a recording alone).

Vectors are plain lists of floats with the unit and frame in the field name; all angles are rad.
"""

from __future__ import annotations

import sys
import typing
from typing import Annotated, Any, Final, Literal, TypeVar

import msgspec

Finite = Annotated[float, msgspec.Meta(ge=-sys.float_info.max, le=sys.float_info.max)]
"""A finite float: the decoder rejects an out-of-range literal such as 1e999 (JSON has no NaN
or Infinity tokens, and msgspec writes a non-finite float as null, which is not a float)."""
MAX_COUNT = 1 << 53
"""The largest step or sequence number a message may carry (exact in a double, far inside a
64-bit integer): a larger one is not a message (docs/admission.md)."""
Count = Annotated[int, msgspec.Meta(ge=0, le=MAX_COUNT)]
"""A non-negative integer up to :data:`MAX_COUNT` (steps and sequence numbers)."""
Vec3 = tuple[Finite, Finite, Finite]


class Message(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Fields common to every message."""

    publisher: str
    step: Count
    seq: Count


class Clock(Message, frozen=True, kw_only=True):
    """``world/clock``: the world announces step k (and the end of the run)."""

    t_s: Finite
    state: Literal["starting", "running", "done", "failed", "interrupted"]
    wall_s: Finite = 0.0
    """Wall-clock seconds since the world's first step (monotonic), to measure pacing."""


class Truth(Message, frozen=True, kw_only=True):
    """``world/truth``: the true state of every UAV at step k, for the recorder."""

    t_s: Finite
    states: list[tuple[Finite, Finite, Finite, Finite, Finite, Finite]]
    """Per UAV [x m, y m, z m, v m/s, chi rad, gamma rad], inertial ENU, index i-1 for UAV i."""
    inputs_mps2: list[Vec3]
    """Input applied over the period that ended at step k (velocity frame), m/s^2."""
    wind_mps: list[Vec3]
    """Wind velocity at each UAV, inertial ENU, m/s."""
    reference_pos_m: Vec3
    reference_state: Vec3
    """Reference [v m/s, chi rad, gamma rad]."""


class Navigation(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Own navigation of a UAV (docs/model.md, section 3.2)."""

    pos_m: Vec3
    ground_velocity_mps: Vec3
    airspeed_mps: Finite
    chi_rad: Finite
    gamma_rad: Finite


class VisionMeasurement(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """Observer i looking at neighbour ``target`` (1-based id), in the observer's velocity frame."""

    target: int
    range_m: Finite
    azimuth_rad: Finite
    elevation_rad: Finite
    t_s: Finite
    """Time at which the measurement was taken (its age is t_now - t_s)."""


class ReferenceSample(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The virtual navigator, given to the leader only (Assumption 1)."""

    pos_m: Vec3
    state: Vec3
    """[v m/s, chi rad, gamma rad]."""
    state_rate: Vec3
    """d/dt [v, chi, gamma], [m/s^2, rad/s, rad/s]."""
    input_mps2: Vec3
    """u_ref, the navigator's own input in its velocity frame, m/s^2."""


class Sensors(Message, frozen=True, kw_only=True):
    """``agent/<i>/sensors``: everything agent i may know at step k."""

    agent: int
    t_s: Finite
    nav: Navigation
    vision: list[VisionMeasurement]
    reference: ReferenceSample | None = None


class Telemetry(Message, frozen=True, kw_only=True):
    """``agent/<i>/telemetry``: what agent i computed at step k."""

    agent: int
    controller: str
    solve_ms: Finite
    """Wall-clock time of estimation + control, ms (a measurement: not deterministic)."""
    cost: Finite
    """Predicted cost of the applied plan (eqs. 11-12); NaN-free, 0 for backstepping."""
    gains: list[Finite]
    """(k1, k2) per horizon step used (backstepping: the fixed pair)."""
    error: tuple[Finite, Finite, Finite, Finite, Finite, Finite]
    """e = x_ref - x = [e1 m; e2 (m/s, rad, rad)] against the mean neighbour reference."""
    u_mps2: Vec3
    neighbours_seen: int
    """How many sensing neighbours had a usable estimate at this step."""
    values: dict[str, Finite] = msgspec.field(default_factory=dict)
    """The controller's named telemetry values (``Decision.telemetry``, docs/controllers.md)."""


NO_TELEMETRY: Final = msgspec.Raw()
"""A command's ``telemetry`` when it carries none: this very object (msgspec omits a default
field by identity, so a command rebuilt without its telemetry must be given it)."""


class Command(Message, frozen=True, kw_only=True, omit_defaults=True):
    """``agent/<i>/cmd``: the input agent i asks for over the period starting at step k."""

    agent: int
    u_mps2: Vec3
    telemetry: msgspec.Raw = NO_TELEMETRY
    """The agent's :class:`Telemetry` of the same step, carried in its command: one message per
    agent and step instead of two (docs/protocol.md, "Telemetry in the command"). Kept as the
    raw JSON of the object (empty: none, and the command encodes as one without it always
    did), so that the world admits the command without parsing it; the recorder decodes it as
    a :class:`Telemetry` and writes it on ``agent/<i>/telemetry`` as if it had come there
    (:func:`carried_telemetry`)."""

    def __post_init__(self) -> None:
        # An empty Raw that is not NO_TELEMETRY itself would encode as `"telemetry":}`.
        if len(self.telemetry) == 0 and self.telemetry is not NO_TELEMETRY:
            msgspec.structs.force_setattr(self, "telemetry", NO_TELEMETRY)


def carried_telemetry(command: Command) -> bytes | None:
    """The raw JSON of the telemetry ``command`` carries, or None (absent or ``null``)."""
    raw = command.telemetry
    if len(raw) == 0:
        return None
    data = bytes(raw)
    return None if data == b"null" else data


def _command_schema_type() -> type[msgspec.Struct]:
    """:class:`Command` as its JSON Schema describes it: ``telemetry`` a :class:`Telemetry`
    object or absent (msgspec has no schema for a raw field). Built from Command's own fields,
    so the two cannot drift apart; not a :class:`Message`: never decoded or sent, only
    described."""
    hints = typing.get_type_hints(Command, include_extras=True)
    fields: list[tuple[str, Any] | tuple[str, Any, Any]] = []
    for field in msgspec.structs.fields(Command):
        if field.name == "telemetry":
            fields.append((field.name, Telemetry | None, None))
        elif field.required:
            fields.append((field.name, hints[field.name]))
        else:
            fields.append((field.name, hints[field.name], field.default))
    described = msgspec.defstruct(
        "Command", fields, kw_only=True, frozen=True, forbid_unknown_fields=True, module=__name__
    )
    described.__doc__ = Command.__doc__
    return described


class Plan(Message, frozen=True, kw_only=True):
    """``agent/<i>/plan``: the predicted input sequence of agent i (communication mode)."""

    agent: int
    inputs_mps2: list[Vec3]


class Event(Message, frozen=True, kw_only=True):
    """``events``: anything noteworthy: faults, crashes, rejected inputs, warnings."""

    t_s: Finite
    kind: str
    detail: str
    source: str = ""
    """What the event is about (a key, an agent id, ...)."""
    reason: str = ""
    """``rejected_message``: why (one of swarm/core/admission.py's ``REASONS``)."""
    count: Count = 0
    """``rejected_message``: how many messages its publisher has rejected on ``source`` for
    ``reason`` so far (0: one, in a recording made before this field)."""


class Impairment(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """One fault applied to one message or reading (swarm/faults)."""

    link: Literal["vision", "plan", "command", "nav"]
    """What was impaired: a link kind, or ``nav`` (a navigation reading)."""
    source: int
    """Sending / observed UAV j (for command and nav: the agent itself)."""
    target: int
    """Receiving UAV i."""
    made_step: Count
    """Step at which the impaired message or reading was made."""
    action: Literal["lost", "link_down", "delayed", "noise", "bias", "stuck"]
    delay_s: Finite = 0.0
    """``delayed``: the delay drawn for it, s (delivered at made + delay, FIFO permitting)."""


class Faults(Message, frozen=True, kw_only=True):
    """``agent/<i>/faults`` or ``world/faults``: every impairment its publisher applied at
    step k (published only at steps with at least one)."""

    t_s: Finite
    impairments: list[Impairment]


MESSAGE_TYPES: tuple[type[Message], ...] = (
    Clock,
    Truth,
    Sensors,
    Command,
    Plan,
    Telemetry,
    Event,
    Faults,
)

M = TypeVar("M", bound=Message)

_encoder = msgspec.json.Encoder()
_decoders: dict[type[Message], msgspec.json.Decoder[Any]] = {
    t: msgspec.json.Decoder(t) for t in MESSAGE_TYPES
}


_SCHEMA_TYPES: dict[type[Message], type[msgspec.Struct]] = {Command: _command_schema_type()}


class MessageError(ValueError):
    """A payload that is not a valid message of the expected type."""


def encode(message: Message) -> bytes:
    """Encode a message as JSON bytes."""
    return _encoder.encode(message)


def decode(payload: bytes, message_type: type[M]) -> M:
    """Decode and validate ``payload`` as ``message_type``.

    Raises :class:`MessageError` for anything that is not a well-formed message of that type:
    bad JSON, wrong schema, a step or seq below 0 or above :data:`MAX_COUNT`, or a non-finite
    number anywhere.
    """
    try:
        message: M = _decoders[message_type].decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as exc:
        raise MessageError(f"invalid {message_type.__name__}: {exc}") from None
    return message


def decode_or_none(payload: bytes, message_type: type[M]) -> M | None:
    """:func:`decode` for a receiver's hot path: ``None`` for what :func:`decode` refuses,
    without building the error's text. A flood of undecodable payloads then costs msgspec's
    own failure and nothing more per message; the reason, which is only reported now and
    then, is :func:`undecodable_reason` (docs/admission.md, "Floods")."""
    try:
        message: M = _decoders[message_type].decode(payload)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None
    return message


def undecodable_reason(payload: bytes, message_type: type[Message]) -> str:
    """Why :func:`decode_or_none` refused ``payload``: :func:`decode`'s error text."""
    try:
        decode(payload, message_type)
    except MessageError as exc:
        return str(exc)
    return f"a valid {message_type.__name__}"


def schema_type(message_type: type[Message]) -> type[msgspec.Struct]:
    """The struct whose msgspec JSON Schema describes ``message_type`` on the wire."""
    return _SCHEMA_TYPES.get(message_type, message_type)


def json_schema(message_type: type[Message]) -> bytes:
    """The JSON Schema (draft 2020-12) of a message type, as written into MCAP channels."""
    schema = msgspec.json.schema(schema_type(message_type))
    return _encoder.encode(schema)
