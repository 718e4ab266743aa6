"""Foxglove's JSON Schema rules (swarm/recording/foxglove_schema.py): they catch what the reader
rejects, and the form of every message type keeps them while accepting every valid message."""

from __future__ import annotations

import json
from typing import Any

import jsonschema
import msgspec
import pytest

from swarm.core.messages import (
    MESSAGE_TYPES,
    Clock,
    Faults,
    Impairment,
    Message,
    Navigation,
    ReferenceSample,
    Sensors,
    Truth,
    VisionMeasurement,
    encode,
    schema_type,
)
from swarm.recording.foxglove_schema import UNTYPED_NOTE, foxglove_form, violations
from swarm.recording.writer import channel_schema

Json = dict[str, Any]


def _root(**properties: Any) -> Json:
    return {"type": "object", "properties": properties}


@pytest.mark.parametrize(
    ("schema", "rule"),
    [
        ({"$ref": "#/$defs/X", "$defs": {"X": _root()}}, "R1"),  # msgspec's root
        (_root(a={"$ref": "#/$defs/A"}), "R2"),
        (_root(a={"anyOf": [{"type": "number"}, {"type": "null"}]}), "R2"),  # nullable
        (_root(a={"type": ["number", "null"]}), "R2"),
        (_root(a={"enum": ["x", "y"]}), "R2"),  # an untyped enum
        (_root(a={"oneOf": [{"const": "x"}]}), "R2"),  # a string-const oneOf
        (_root(a={"type": "string", "contentEncoding": "base16"}), "R3"),
        (_root(a={"type": "array", "items": {"type": "array", "items": {"type": "number"}}}), "R4"),
        (_root(a={"type": "array", "prefixItems": [{"type": "number"}], "items": False}), "R4"),
        (_root(a={"type": "object", "properties": {"b": {"anyOf": []}}}), "R2"),  # R5: nested
        (_root(a={"type": "array", "items": _root(b={"enum": [1]})}), "R2"),  # in an item
    ],
)
def test_each_rule_bites(schema: Json, rule: str) -> None:
    found = violations(schema)
    assert found, schema
    assert all(rule in f for f in found), found


def test_what_the_reader_takes() -> None:
    level = {"oneOf": [{"title": "INFO", "const": 2}, {"title": "ERROR", "const": 4}]}
    schema = _root(
        a={"type": "number"},
        b={"type": "array", "items": _root(c={"type": "string", "contentEncoding": "base64"})},
        d={"type": "object", "properties": {}},
        level=level,
    )
    assert violations(schema) == []


@pytest.mark.parametrize("message_type", MESSAGE_TYPES, ids=lambda t: t.__name__)
def test_every_message_type_has_a_foxglove_form(message_type: type[Message]) -> None:
    raw = msgspec.json.schema(schema_type(message_type))
    assert violations(raw)  # msgspec's own schema is what Foxglove rejected (issue 15)
    form = json.loads(channel_schema(message_type))
    assert violations(form) == []
    assert form["title"] == f"swarm.{message_type.__name__}"
    jsonschema.Draft202012Validator.check_schema(form)


def _sensors(reference: ReferenceSample | None) -> Sensors:
    return Sensors(
        publisher="world",
        step=3,
        seq=7,
        agent=1,
        t_s=0.3,
        nav=Navigation(
            pos_m=(1.0, 2.0, 3.0),
            ground_velocity_mps=(10.0, 0.0, 0.0),
            airspeed_mps=10.0,
            chi_rad=0.1,
            gamma_rad=0.0,
        ),
        vision=[
            VisionMeasurement(target=2, range_m=5.0, azimuth_rad=0.1, elevation_rad=0.0, t_s=0.3)
        ],
        reference=reference,
    )


_SAMPLES: list[Message] = [
    Clock(publisher="world", step=0, seq=0, t_s=0.0, state="running"),
    Truth(
        publisher="world",
        step=1,
        seq=1,
        t_s=0.1,
        states=[(1.0, 2.0, 3.0, 10.0, 0.1, 0.0)],
        inputs_mps2=[(0.0, 0.0, 0.0)],
        wind_mps=[(0.0, 0.0, 0.0)],
        reference_pos_m=(0.0, 0.0, 0.0),
        reference_state=(10.0, 0.0, 0.0),
    ),
    _sensors(None),
    _sensors(
        ReferenceSample(
            pos_m=(0.0, 0.0, 0.0),
            state=(10.0, 0.0, 0.0),
            state_rate=(0.0, 0.0, 0.0),
            input_mps2=(0.0, 0.0, 0.0),
        )
    ),
    Faults(
        publisher="world",
        step=2,
        seq=2,
        t_s=0.2,
        impairments=[Impairment(link="vision", source=2, target=1, made_step=2, action="lost")],
    ),
]


@pytest.mark.parametrize("message", _SAMPLES, ids=lambda m: type(m).__name__)
def test_the_form_is_sound_every_valid_message_validates(message: Message) -> None:
    validator = jsonschema.Draft202012Validator(json.loads(channel_schema(type(message))))
    assert list(validator.iter_errors(json.loads(encode(message)))) == []


def test_untyped_fields_are_named_and_the_rest_stays_strict() -> None:
    truth = json.loads(channel_schema(Truth))
    assert {"states", "inputs_mps2", "wind_mps"}.isdisjoint(truth["properties"])
    assert f"{UNTYPED_NOTE} states, inputs_mps2, wind_mps." in truth["description"]
    assert "additionalProperties" not in truth  # the untyped fields are still in messages
    assert truth["properties"]["reference_pos_m"] == {
        "type": "array",
        "minItems": 3,
        "maxItems": 3,
        "items": truth["properties"]["reference_pos_m"]["items"],
    }
    assert truth["properties"]["reference_pos_m"]["items"]["type"] == "number"
    clock = json.loads(channel_schema(Clock))
    assert clock["additionalProperties"] is False  # nothing left out: still closed
    assert clock["properties"]["state"]["type"] == "string"
    validator = jsonschema.Draft202012Validator(clock)
    bad = {**json.loads(encode(_SAMPLES[0])), "state": "flying"}
    assert list(validator.iter_errors(bad))  # the enum still bites


def test_a_heterogeneous_tuple_is_left_untyped() -> None:
    schema = {
        "type": "object",
        "properties": {
            "pair": {"type": "array", "prefixItems": [{"type": "number"}, {"type": "string"}]}
        },
        "required": ["pair"],
    }
    form = foxglove_form(schema)
    assert form["properties"] == {}
    assert form["required"] == []
    assert violations(form) == []
