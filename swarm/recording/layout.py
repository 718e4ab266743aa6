"""Names of a recording's layout, shared by the writer and the reader (docs/architecture.md,
section "Offline analysis"; swarm/recording/writer.py describes the layout itself)."""

from __future__ import annotations

from typing import Final

from swarm.core import admission
from swarm.core.messages import MESSAGE_TYPES, Message

__all__ = [
    "CONFIG_ATTACHMENT",
    "IMPOSTOR_METADATA",
    "MAGIC",
    "PROFILE",
    "RECORDER_PUBLISHER",
    "REJECTED_KIND",
    "RUN_END_METADATA",
    "RUN_METADATA",
    "SCHEMA_PREFIX",
    "message_type_named",
    "schema_name",
]

MAGIC: Final = b"\x89MCAP0\r\n"
"""The MCAP magic that starts (and ends) every MCAP file."""
PROFILE: Final = "swarm"
SCHEMA_PREFIX: Final = "swarm."
CONFIG_ATTACHMENT: Final = "config.json"
RUN_METADATA: Final = "run"
RUN_END_METADATA: Final = "run_end"
RECORDER_PUBLISHER: Final = admission.RECORDER_PUBLISHER
REJECTED_KIND: Final = admission.REJECTED_KIND
IMPOSTOR_METADATA: Final = "impostor"
"""Channel metadata key of a channel of messages whose publisher cannot have sent them."""

_TYPES_BY_NAME: Final[dict[str, type[Message]]] = {t.__name__: t for t in MESSAGE_TYPES}


def schema_name(message_type: type[Message]) -> str:
    """The MCAP schema name of a message type: ``swarm.<TypeName>``."""
    return SCHEMA_PREFIX + message_type.__name__


def message_type_named(name: str) -> type[Message] | None:
    """The message type of a ``swarm.<TypeName>`` schema name (None: not one of ours)."""
    if not name.startswith(SCHEMA_PREFIX):
        return None
    return _TYPES_BY_NAME.get(name.removeprefix(SCHEMA_PREFIX))
