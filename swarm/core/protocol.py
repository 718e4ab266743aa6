"""The agent protocol: its version and the JSON Schemas of its messages (docs/protocol.md).

An agent process written elsewhere - another language, another program - takes a UAV's place
by speaking this protocol (``swarm run --external-agent I``). The schemas are generated from
the message structs of swarm/core/messages.py (one definition: the encoder, the validating
decoder and these files), written one file per message into docs/protocol/ by
``python -m swarm.core.protocol docs/protocol``; tests/unit/test_protocol_schemas.py checks the
checked-in files equal the generated ones, so the document cannot go stale.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any, Final

import msgspec

from swarm.core.messages import MESSAGE_TYPES, Message, schema_type

PROTOCOL_VERSION: Final = 1
"""Raised when a change breaks an agent written against the previous version (a key, a
required field, the handshake). It is not a field of any message: it travels in the connection
details the launcher prints and writes for an external agent (``protocol_version``,
swarm/run/external.py), which the agent checks before it joins (docs/protocol.md)."""


def schema_file_name(message_type: type[Message]) -> str:
    """``<Name>.schema.json``: the file of one message's schema in docs/protocol/."""
    return f"{message_type.__name__}.schema.json"


def message_schema(message_type: type[Message]) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one message, with the protocol version in its id."""
    schema: dict[str, Any] = msgspec.json.schema(schema_type(message_type))
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"uav-swarm-sil/protocol/v{PROTOCOL_VERSION}/{schema_file_name(message_type)}",
        **schema,
    }


def schema_files() -> dict[str, str]:
    """Every message's schema as the text of its file (sorted keys, 2-space indent), by name."""
    return {
        schema_file_name(t): json.dumps(message_schema(t), indent=2, sort_keys=True) + "\n"
        for t in MESSAGE_TYPES
    }


def write_schemas(directory: Path) -> list[Path]:
    """Write :func:`schema_files` into ``directory`` (created if needed); returns the paths."""
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in schema_files().items():
        path = directory / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


def main(argv: list[str]) -> int:
    """``python -m swarm.core.protocol DIR``: regenerate the schema files in DIR."""
    if len(argv) != 1:
        sys.stderr.write("usage: python -m swarm.core.protocol DIR\n")
        return 2
    for path in write_schemas(Path(argv[0])):
        sys.stdout.write(f"{path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
