"""Messages and keys: round trips, a decoder that never crashes, schemas, key mapping."""

from __future__ import annotations

import json
import math
from typing import Any

import msgspec
import pytest

from swarm.core import keys
from swarm.core.messages import (
    MESSAGE_TYPES,
    Clock,
    Command,
    Message,
    MessageError,
    Sensors,
    decode,
    encode,
    json_schema,
)


def _all_subclasses(cls: type[Any]) -> set[type[Any]]:
    out: set[type[Any]] = set()
    sub: type[Any]
    for sub in cls.__subclasses__():
        out |= {sub} | _all_subclasses(sub)
    return out


def test_message_types_lists_every_message() -> None:
    assert set(MESSAGE_TYPES) == _all_subclasses(Message)
    assert len(set(MESSAGE_TYPES)) == len(MESSAGE_TYPES)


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


def test_an_agent_id_of_thousands_of_digits_is_no_key() -> None:
    """Python refuses int() of more than 4,300 digits (ValueError): such a key is foreign, as
    publisher_may_send already says, instead of raising in a receiver."""
    key = f"swarm/r/agent/{'9' * 5000}/cmd"
    assert keys.agent_of(key) is None
    assert keys.message_type_for(key) is None
    assert keys.agent_of(f"swarm/r/agent/{'9' * 9}/cmd") == 999_999_999


def test_a_flood_of_made_up_keys_never_evicts_the_runs_own() -> None:
    """The parse cache keeps the keys met first and never grows past its size, whatever the
    keys met after (docs/admission.md, "Floods")."""
    keys._parsed.clear()  # a cache: whatever earlier tests of this process met
    own = keys.command("cached", 3)
    assert keys.agent_of(own) == 3
    for i in range(keys.KEY_CACHE_SIZE + 100):
        assert keys.agent_of(f"swarm/flood{i}/agent/{i % 1000 + 1}/plan") == i % 1000 + 1
        assert keys.message_type_for(f"swarm/cached/x{i}") is None
    assert len(keys._parsed) <= keys.KEY_CACHE_SIZE
    assert own in keys._parsed
    assert keys.agent_of(own) == 3
    assert keys.message_type_for(own) is Command
    long_key = "swarm/" + "r" * 64 + "/agent/1/telemetry" + "/x" * 100
    assert keys.message_type_for(long_key) is None
    assert long_key not in keys._parsed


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
