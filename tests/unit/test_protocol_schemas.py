"""docs/protocol/ holds the JSON Schema of every message, generated from the structs
(swarm/core/protocol.py): the checked-in files equal the generated ones, and a message the
project encodes validates against its file while a malformed one does not (docs/protocol.md)."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest

from swarm.core.messages import MESSAGE_TYPES, Command, Navigation, Sensors, encode
from swarm.core.protocol import PROTOCOL_VERSION, main, schema_file_name, schema_files

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs" / "protocol"


def test_the_checked_in_schemas_are_the_generated_ones() -> None:
    generated = schema_files()
    on_disk = {p.name: p.read_text(encoding="utf-8") for p in DOCS.glob("*.schema.json")}
    assert sorted(on_disk) == sorted(generated), "run: python -m swarm.core.protocol docs/protocol"
    for name, text in generated.items():
        assert on_disk[name] == text, f"{name} is stale: regenerate (see the first test)"


def test_one_file_per_message_with_the_version_in_its_id() -> None:
    assert len(schema_files()) == len(MESSAGE_TYPES)
    for message_type in MESSAGE_TYPES:
        schema = json.loads(schema_files()[schema_file_name(message_type)])
        assert f"/v{PROTOCOL_VERSION}/" in schema["$id"]


def _validator(name: str) -> jsonschema.Draft202012Validator:
    return jsonschema.Draft202012Validator(json.loads((DOCS / f"{name}.schema.json").read_text()))


def test_an_encoded_message_validates_and_a_malformed_one_does_not() -> None:
    command = Command(publisher="agent/2", step=3, seq=7, agent=2, u_mps2=(0.5, -1.0, 0.0))
    validator = _validator("Command")
    validator.validate(json.loads(encode(command)))
    with pytest.raises(jsonschema.ValidationError):
        validator.validate({**json.loads(encode(command)), "u_mps2": [0.5, -1.0]})
    with pytest.raises(jsonschema.ValidationError):
        validator.validate({**json.loads(encode(command)), "step": -1})
    sensors = Sensors(
        publisher="world", step=0, seq=0, agent=2, t_s=0.0, vision=[],
        nav=Navigation(pos_m=(0.0, 1.0, 2.0), ground_velocity_mps=(1.0, 0.0, 0.0),
                       airspeed_mps=1.0, chi_rad=0.0, gamma_rad=0.0),
    )  # fmt: skip
    _validator("Sensors").validate(json.loads(encode(sensors)))


def test_the_generator_writes_the_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(tmp_path / "out")]) == 0
    written = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert written == sorted(schema_files())
    assert capsys.readouterr().out.count(".schema.json") == len(MESSAGE_TYPES)
    assert main([]) == 2
