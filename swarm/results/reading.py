"""Reading a recording for offline results: the reader's errors as :class:`AnalysisError`,
the resolved scenario from its attachment, and the one streaming pass into an
:class:`~swarm.results.accumulate.Accumulator` (docs/architecture.md, "Offline analysis")."""

from __future__ import annotations

from collections.abc import Iterator

from swarm.core import config as cfg
from swarm.recording.damage import NotMcapError
from swarm.recording.layout import CONFIG_ATTACHMENT
from swarm.recording.reader import Entry, RecordingReader
from swarm.results.accumulate import Accumulator

__all__ = ["AnalysisError", "accumulate", "load_scenario", "open_entries"]


class AnalysisError(Exception):
    """A file that cannot be analysed at all (missing, not an MCAP, no configuration)."""


def open_entries(reader: RecordingReader) -> Iterator[Entry]:
    """The reader's entries, its errors as :class:`AnalysisError` (a file that cannot be read
    or is not MCAP; the reader raises for nothing else)."""
    try:
        return reader.entries()
    except NotMcapError as exc:
        raise AnalysisError(str(exc)) from None
    except OSError as exc:
        raise AnalysisError(f"cannot read {reader.path}: {exc.strerror or exc}") from None


def accumulate(reader: RecordingReader) -> Accumulator:
    """Every entry of ``reader``, in one pass, folded into an accumulator."""
    acc = Accumulator()
    for key, log_ns, message, size in open_entries(reader):
        acc.add(key, log_ns, message, size, publish_ns=reader.last_publish_ns)
    return acc


def load_scenario(reader: RecordingReader) -> cfg.Scenario:
    """The recording's resolved scenario (its ``config.json`` attachment)."""
    if reader.config_json is None:
        raise AnalysisError(f"{reader.path}: no {CONFIG_ATTACHMENT} attachment")
    try:
        return cfg.from_json(reader.config_json, source=f"{reader.path}:{CONFIG_ATTACHMENT}")
    except cfg.ScenarioError as exc:
        raise AnalysisError(str(exc)) from None
