"""Properties of messages and keys (docs/architecture.md): every message round-trips, the
decoder returns a valid message or MessageError for any bytes or JSON, keys map back to types.

Moved from tests/unit/test_messages.py (tests/README.md: property tests)."""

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
    MAX_COUNT,
    MESSAGE_TYPES,
    NO_TELEMETRY,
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
    decode_or_none,
    encode,
    undecodable_reason,
)

FINITE = st.floats(allow_nan=False, allow_infinity=False)


def strategy_for(tp: Any) -> st.SearchStrategy[Any]:
    """A strategy of valid values for a message field type (finite floats only)."""
    origin, args = get_origin(tp), get_args(tp)
    if origin is Annotated:  # Finite (float) and Count (int >= 0)
        base, *metas = args
        lows = [m.ge for m in metas if isinstance(m, msgspec.Meta) and m.ge is not None]
        highs = [m.le for m in metas if isinstance(m, msgspec.Meta) and m.le is not None]
        if base is int and lows:
            return st.integers(
                min_value=int(max(lows)), max_value=int(min(highs)) if highs else None
            )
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
    if origin is dict:
        return st.dictionaries(strategy_for(args[0]), strategy_for(args[1]), max_size=3)
    if origin in (Union, types.UnionType):
        return st.one_of(*(strategy_for(a) for a in args))
    if tp is msgspec.Raw:  # a command's carried telemetry: none, or a Telemetry's raw JSON
        carried = struct_strategy(Telemetry).map(lambda t: msgspec.Raw(encode(t)))
        return st.one_of(st.just(NO_TELEMETRY), carried)
    if isinstance(tp, type) and issubclass(tp, msgspec.Struct):
        return struct_strategy(tp)
    raise TypeError(f"no strategy for {tp!r}")


def struct_strategy(cls: type[msgspec.Struct]) -> st.SearchStrategy[Any]:
    hints = typing.get_type_hints(cls, include_extras=True)
    kwargs: dict[str, st.SearchStrategy[Any]] = {}
    for field in msgspec.structs.fields(cls):
        if field.name in ("step", "seq"):
            kwargs[field.name] = st.integers(min_value=0, max_value=MAX_COUNT)
        else:
            kwargs[field.name] = strategy_for(hints[field.name])
    return st.builds(cls, **kwargs)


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
    """``decode`` gives a valid message or MessageError, and the receivers' hot path
    (``decode_or_none``, ``undecodable_reason``) agrees with it on every payload."""
    hot = decode_or_none(payload, message_type)
    try:
        message = decode(payload, message_type)
    except MessageError as exc:
        assert hot is None
        assert undecodable_reason(payload, message_type) == str(exc)
        return None
    assert hot == message
    assert type(message) is message_type
    assert message.step >= 0 and message.seq >= 0
    builtins = json.loads(encode(message))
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
    builtins = json.loads(encode(data.draw(struct_strategy(message_type))))
    path = data.draw(st.sampled_from(_leaf_paths(builtins)))
    mutated = _replace(builtins, path, data.draw(JSON_VALUES))
    _valid_or_message_error(json.dumps(mutated).encode(), message_type)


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
