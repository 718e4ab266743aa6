"""Messages and keys: round trips, a decoder that never crashes, schemas, key mapping."""

from __future__ import annotations

import json
import math
import types
import typing
from typing import Annotated, Any, Literal, Union, get_args, get_origin

import msgspec
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.core import keys
from swarm.core.messages import (
    MESSAGE_TYPES,
    Clock,
    Command,
    Event,
    Message,
    MessageError,
    Plan,
    Sensors,
    Telemetry,
    Truth,
    decode,
    encode,
    json_schema,
)

FINITE = st.floats(allow_nan=False, allow_infinity=False)


def strategy_for(tp: Any) -> st.SearchStrategy[Any]:
    """A strategy of valid values for a message field type (finite floats only)."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:  # Finite (float) and Count (int >= 0)
        base, *metas = args
        lows = [m.ge for m in metas if isinstance(m, msgspec.Meta) and m.ge is not None]
        if base is int and lows:
            return st.integers(min_value=int(max(lows)))
        return strategy_for(base)
    if tp is float:
        return FINITE
    if tp is type(None):
        return st.none()
    if tp in (int, str, bool):
        return st.from_type(tp)
    if origin is Literal:
        return st.sampled_from(args)
    if origin is tuple:
        assert Ellipsis not in args, "variadic tuples not expected in messages"
        return st.tuples(*(strategy_for(a) for a in args))
    if origin is list:
        return st.lists(strategy_for(args[0]), max_size=4)
    if origin in (Union, types.UnionType):
        return st.one_of(*(strategy_for(a) for a in args))
    if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
        return struct_strategy(tp)
    raise TypeError(f"no strategy for {tp!r}")


def struct_strategy(cls: type[msgspec.Struct]) -> st.SearchStrategy[Any]:
    hints = typing.get_type_hints(cls, include_extras=True)
    kwargs: dict[str, st.SearchStrategy[Any]] = {}
    for field in msgspec.structs.fields(cls):
        if field.name in ("step", "seq"):
            kwargs[field.name] = st.integers(min_value=0)
        else:
            kwargs[field.name] = strategy_for(hints[field.name])
    return st.builds(cls, **kwargs)


def _all_subclasses(cls: type[Any]) -> set[type[Any]]:
    out: set[type[Any]] = set()
    sub: type[Any]
    for sub in cls.__subclasses__():
        out |= {sub} | _all_subclasses(sub)
    return out


def test_message_types_lists_every_message() -> None:
    assert set(MESSAGE_TYPES) == _all_subclasses(Message)
    assert len(set(MESSAGE_TYPES)) == len(MESSAGE_TYPES)


# -- round trip ------------------------------------------------------------------------------


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_round_trip(message_type: type[Message], data: st.DataObject) -> None:
    message = data.draw(struct_strategy(message_type))
    payload = encode(message)
    assert isinstance(payload, bytes)
    decoded = decode(payload, message_type)
    assert type(decoded) is message_type
    assert decoded == message
    assert encode(decoded) == payload


# -- decoder fuzzing -------------------------------------------------------------------------

JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=20,
)


def _valid_or_message_error(payload: bytes, message_type: type[Message]) -> Message | None:
    try:
        message = decode(payload, message_type)
    except MessageError:
        return None
    assert type(message) is message_type
    assert message.step >= 0 and message.seq >= 0
    builtins = msgspec.to_builtins(message)
    assert _finite(builtins)
    return message


def _finite(value: object) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_finite(v) for v in value.values())
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return True


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=100, deadline=None)
@given(payload=st.binary(max_size=200))
def test_decode_random_bytes(message_type: type[Message], payload: bytes) -> None:
    _valid_or_message_error(payload, message_type)


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=100, deadline=None)
@given(value=JSON_VALUES)
def test_decode_random_json(message_type: type[Message], value: Any) -> None:
    # json.dumps writes NaN/Infinity literals for non-finite floats: not JSON, must be rejected.
    _valid_or_message_error(json.dumps(value).encode(), message_type)


def _leaf_paths(value: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(value, dict):
        return [path] + [p for k, v in value.items() for p in _leaf_paths(v, (*path, k))]
    if isinstance(value, list):
        return [path] + [p for i, v in enumerate(value) for p in _leaf_paths(v, (*path, i))]
    return [path]


def _replace(value: Any, path: tuple[Any, ...], new: Any) -> Any:
    if not path:
        return new
    head, rest = path[0], path[1:]
    if isinstance(value, dict):
        return {**value, head: _replace(value[head], rest, new)}
    out = list(value)
    out[head] = _replace(value[head], rest, new)
    return out


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_decode_mutated_valid_message(message_type: type[Message], data: st.DataObject) -> None:
    """Replace one node of a valid message by a random JSON value: valid, or MessageError."""
    builtins = msgspec.to_builtins(data.draw(struct_strategy(message_type)))
    path = data.draw(st.sampled_from(_leaf_paths(builtins)))
    mutated = _replace(builtins, path, data.draw(JSON_VALUES))
    _valid_or_message_error(json.dumps(mutated).encode(), message_type)


# -- specific rejections ---------------------------------------------------------------------

NAV = {
    "pos_m": [0.0, 1.0, 2.0],
    "ground_velocity_mps": [10.0, 0.0, 0.0],
    "airspeed_mps": 10.0,
    "chi_rad": 0.0,
    "gamma_rad": 0.0,
}
VALID: dict[type[Message], dict[str, Any]] = {
    Clock: {"publisher": "world", "step": 3, "seq": 3, "t_s": 0.3, "state": "running"},
    Sensors: {
        "publisher": "world",
        "step": 1,
        "seq": 7,
        "agent": 2,
        "t_s": 0.1,
        "nav": NAV,
        "vision": [
            {"target": 1, "range_m": 5.0, "azimuth_rad": 0.1, "elevation_rad": 0.0, "t_s": 0.1}
        ],
    },
    Command: {"publisher": "agent/1", "step": 0, "seq": 0, "agent": 1, "u_mps2": [0.0, 0.1, 0.2]},
}


def _payload(message_type: type[Message], **changes: Any) -> bytes:
    return json.dumps({**VALID[message_type], **changes}).encode()


def test_valid_fixtures_decode() -> None:
    for message_type in VALID:
        assert type(decode(_payload(message_type), message_type)) is message_type


@pytest.mark.parametrize(
    "raw", [b"NaN", b"Infinity", b"-Infinity", b"1e400", b"-1e400"], ids=lambda b: b.decode()
)
def test_non_finite_rejected(raw: bytes) -> None:
    top = _payload(Clock).replace(b'"t_s": 0.3', b'"t_s": ' + raw)
    assert raw in top
    with pytest.raises(MessageError):
        decode(top, Clock)
    nested = _payload(Sensors).replace(b'"airspeed_mps": 10.0', b'"airspeed_mps": ' + raw)
    assert raw in nested
    with pytest.raises(MessageError):
        decode(nested, Sensors)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_message_does_not_survive_encoding(value: float) -> None:
    # msgspec writes non-finite floats as null, which the decoder rejects.
    payload = encode(Clock(publisher="w", step=0, seq=0, t_s=value, state="running"))
    with pytest.raises(MessageError):
        decode(payload, Clock)


@pytest.mark.parametrize("field", ["step", "seq"])
def test_negative_step_or_seq_rejected(field: str) -> None:
    with pytest.raises(MessageError, match=r"Expected `int` >= 0"):
        decode(_payload(Clock, **{field: -1}), Clock)
    assert decode(_payload(Clock, **{field: 0}), Clock) is not None


def test_unknown_field_rejected() -> None:
    with pytest.raises(MessageError):
        decode(_payload(Clock, extra=1), Clock)
    nav = {**NAV, "extra": 1}
    with pytest.raises(MessageError):
        decode(_payload(Sensors, nav=nav), Sensors)


def test_missing_field_and_wrong_types_rejected() -> None:
    no_seq = {k: v for k, v in VALID[Clock].items() if k != "seq"}
    with pytest.raises(MessageError):
        decode(json.dumps(no_seq).encode(), Clock)
    for changes in ({"step": True}, {"step": 1.5}, {"state": "paused"}, {"t_s": "0.3"}):
        with pytest.raises(MessageError):
            decode(_payload(Clock, **changes), Clock)
    with pytest.raises(MessageError):
        decode(_payload(Command, u_mps2=[0.0, 0.1]), Command)


def test_decode_checks_the_expected_type() -> None:
    with pytest.raises(MessageError):
        decode(_payload(Clock), Command)


def test_optional_reference_defaults_to_none() -> None:
    assert decode(_payload(Sensors), Sensors).reference is None


# -- schema ----------------------------------------------------------------------------------


def _resolve(schema: dict[str, Any]) -> dict[str, Any]:
    ref = schema.get("$ref")
    if ref is None:
        return schema
    prefix = "#/$defs/"
    assert ref.startswith(prefix)
    resolved: dict[str, Any] = schema["$defs"][ref.removeprefix(prefix)]
    return resolved


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_json_schema(message_type: type[Message]) -> None:
    raw = json_schema(message_type)
    assert isinstance(raw, bytes)
    body = _resolve(json.loads(raw))
    assert body["type"] == "object"
    fields = msgspec.structs.fields(message_type)
    assert set(body["properties"]) == {f.name for f in fields}
    assert set(body["required"]) == {f.name for f in fields if f.required}
    assert {"publisher", "step", "seq"} <= set(body["required"])
    assert body["additionalProperties"] is False


# -- keys ------------------------------------------------------------------------------------

RUN_IDS = st.from_regex(r"[A-Za-z0-9_-]{1,64}", fullmatch=True)
AGENTS = st.integers(min_value=0, max_value=10**6)


@settings(max_examples=50, deadline=None)
@given(run_id=RUN_IDS, agent=AGENTS)
def test_keys_map_back_to_their_types(run_id: str, agent: int) -> None:
    world_keys = {keys.clock(run_id): Clock, keys.truth(run_id): Truth, keys.events(run_id): Event}
    agent_keys = {
        keys.sensors(run_id, agent): Sensors,
        keys.command(run_id, agent): Command,
        keys.plan(run_id, agent): Plan,
        keys.telemetry(run_id, agent): Telemetry,
    }
    for key, message_type in (world_keys | agent_keys).items():
        assert key.startswith(keys.run_prefix(run_id) + "/")
        assert keys.message_type_for(key) is message_type
    for key in world_keys:
        assert keys.agent_of(key) is None
    for key in agent_keys:
        assert keys.agent_of(key) == agent
    # the liveliness token carries no message
    assert keys.message_type_for(keys.alive(run_id, agent)) is None


@pytest.mark.parametrize(
    "key",
    [
        "",
        "swarm",
        "swarm/r",
        "swarm/r/world",
        "swarm/r/world/clock/x",
        "other/r/world/clock",
        "swarm/r/agent/x/cmd",
        "swarm/r/agent/1/alive",
        "swarm/r/agent/1/unknown",
        "swarm/r/agent//cmd",
        "swarm/r/agent/-1/cmd",
        "swarm/r/**",
        "swarm/r/agent/*/cmd",
        "swarm/a/b/world/clock",
    ],
)
def test_foreign_keys(key: str) -> None:
    assert keys.message_type_for(key) is None
    assert keys.agent_of(key) is None


def test_trailing_newline_is_not_a_key() -> None:
    assert keys.message_type_for(keys.events("r") + "\n") is None


def test_run_id_with_trailing_newline_rejected() -> None:
    with pytest.raises(ValueError):
        keys.check_run_id("run\n")


def test_non_ascii_digits_are_not_an_agent_id() -> None:
    assert keys.agent_of("swarm/r/agent/\u0663/cmd") is None


@pytest.mark.parametrize("run_id", ["", "a/b", "a*", "a b", "x" * 65, "é"])
def test_invalid_run_ids(run_id: str) -> None:
    with pytest.raises(ValueError):
        keys.check_run_id(run_id)
    with pytest.raises(ValueError):
        keys.clock(run_id)


def test_key_expressions() -> None:
    assert keys.all_keys("r") == "swarm/r/**"
    assert keys.commands("r") == "swarm/r/agent/*/cmd"
    assert keys.command("r", 4) == "swarm/r/agent/4/cmd"
