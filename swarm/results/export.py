"""Tidy tables from a recording, for users' own tools (``swarm export``).

One streaming pass over the file (the one reader,
:class:`~swarm.recording.reader.RecordingReader`, with its policy for damaged files: a truncated
file is exported as far as it goes, its damage becomes warnings; docs/architecture.md, section
"Offline analysis"), rows written as they come, in CSV or Parquet (pyarrow), one file per table
in the output directory, plus ``config.json`` (the resolved scenario of the run):

- ``states``: one row per recorded step and UAV: the true state, the input applied over the
  period that ended at that step, the wind at the UAV, and the formation error (UAV 1: its
  tracking error against the reference, as in :func:`swarm.core.metrics.formation_errors`);
- ``reference``: one row per recorded step: the virtual navigator;
- ``telemetry``: one row per telemetry message (step and UAV): solve time, cost, gains, the
  controller's error and input, neighbours seen;
- ``values``: one row per named telemetry value of a controller (``Decision.telemetry``,
  docs/controllers.md): step, UAV, name and value, in long form (pivot on ``name`` for one
  column per value);
- ``messages``: one row per recorded message (every channel of the run's messages);
- ``events``: one row per event;
- ``impairments``: one row per impairment of a ``faults`` message.

Units are in the column names (m, m/s, m/s^2, rad, s, ms, ns). CSV floats are written with
Python's shortest round-trip repr, so a value read back is the same float.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final, Protocol

import numpy as np

from swarm.core import config as cfg
from swarm.core.messages import Clock, Event, Faults, Message, Telemetry, Truth
from swarm.core.metrics import formation_errors
from swarm.recording.damage import damage_warnings
from swarm.recording.layout import CONFIG_ATTACHMENT, RUN_END_METADATA
from swarm.recording.reader import RecordingReader
from swarm.results.accumulate import END_STATES
from swarm.results.reading import AnalysisError, open_entries

__all__ = ["FORMATS", "TABLES", "ExportError", "ExportResult", "export_recording"]

FORMATS: Final = ("csv", "parquet")

Column = tuple[str, str]
"""(name, type): type ``int``, ``float`` or ``str``."""

_STATE: Final[tuple[Column, ...]] = (
    ("x_m", "float"),
    ("y_m", "float"),
    ("z_m", "float"),
    ("v_mps", "float"),
    ("chi_rad", "float"),
    ("gamma_rad", "float"),
)
"""The columns of a state (x, y, z, v, chi, gamma), a UAV's or the navigator's."""

TABLES: Final[dict[str, tuple[Column, ...]]] = {
    "states": (
        ("step", "int"),
        ("t_s", "float"),
        ("uav", "int"),
        *_STATE,
        ("ax_mps2", "float"),
        ("ay_mps2", "float"),
        ("az_mps2", "float"),
        ("wind_x_mps", "float"),
        ("wind_y_mps", "float"),
        ("wind_z_mps", "float"),
        ("formation_error_m", "float"),
    ),
    "reference": (("step", "int"), ("t_s", "float"), *_STATE),
    "telemetry": (
        ("step", "int"),
        ("uav", "int"),
        ("controller", "str"),
        ("solve_ms", "float"),
        ("cost", "float"),
        ("k1", "float"),
        ("k2", "float"),
        ("gains", "str"),
        ("e_x_m", "float"),
        ("e_y_m", "float"),
        ("e_z_m", "float"),
        ("e_v_mps", "float"),
        ("e_chi_rad", "float"),
        ("e_gamma_rad", "float"),
        ("ux_mps2", "float"),
        ("uy_mps2", "float"),
        ("uz_mps2", "float"),
        ("neighbours_seen", "int"),
        ("publisher", "str"),
        ("log_time_ns", "int"),
    ),
    "values": (
        ("step", "int"),
        ("uav", "int"),
        ("name", "str"),
        ("value", "float"),
        ("log_time_ns", "int"),
    ),
    "messages": (
        ("log_time_ns", "int"),
        ("key", "str"),
        ("type", "str"),
        ("publisher", "str"),
        ("step", "int"),
        ("seq", "int"),
        ("size_bytes", "int"),
    ),
    "events": (
        ("log_time_ns", "int"),
        ("step", "int"),
        ("t_s", "float"),
        ("kind", "str"),
        ("detail", "str"),
        ("source", "str"),
        ("publisher", "str"),
        ("seq", "int"),
    ),
    "impairments": (
        ("log_time_ns", "int"),
        ("step", "int"),
        ("t_s", "float"),
        ("publisher", "str"),
        ("link", "str"),
        ("source", "int"),
        ("target", "int"),
        ("made_step", "int"),
        ("action", "str"),
        ("delay_s", "float"),
    ),
}
"""The tables and their columns. ``states.ax/ay/az_mps2``: the input applied over the period
that ended at the step (velocity frame; step 0: the initial input). ``telemetry.k1``/``k2``: the
gains of the first horizon step (empty without gains); ``gains``: every gain as a JSON list.
``telemetry.e_*``: the controller's error e = x_ref - x against its neighbours' reference."""

_BATCH_ROWS: Final = 65536


class ExportError(Exception):
    """A recording that cannot be exported (unreadable, no configuration, no pyarrow)."""


@dataclass(frozen=True)
class ExportResult:
    files: dict[str, Path]
    """Table name (and ``config``) -> file written."""
    rows: dict[str, int]
    """Table name -> rows written."""
    warnings: list[str]
    """What the recording lacks (a truncated file is exported as far as it goes)."""


class _Table(Protocol):
    rows: int

    def add(self, row: Sequence[Any]) -> None: ...

    def close(self) -> None: ...


class _CsvTable:
    def __init__(self, path: Path, columns: Sequence[Column]) -> None:
        self.rows = 0
        self._file: IO[str] = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.writer(self._file)
        self._writer.writerow([name for name, _ in columns])

    def add(self, row: Sequence[Any]) -> None:
        self._writer.writerow(row)
        self.rows += 1

    def close(self) -> None:
        self._file.close()


class _ParquetTable:
    def __init__(self, path: Path, columns: Sequence[Column]) -> None:
        try:
            import pyarrow as pa  # type: ignore[import-untyped]
            import pyarrow.parquet as pq  # type: ignore[import-untyped]
        except ImportError:
            raise ExportError("--format parquet needs pyarrow (pip install pyarrow)") from None
        types = {"int": pa.int64(), "float": pa.float64(), "str": pa.string()}
        self._pa = pa
        self._schema = pa.schema([(name, types[kind]) for name, kind in columns])
        self._writer = pq.ParquetWriter(str(path), self._schema, compression="zstd")
        self._columns: list[list[Any]] = [[] for _ in columns]
        self.rows = 0

    def add(self, row: Sequence[Any]) -> None:
        for column, value in zip(self._columns, row, strict=True):
            column.append(value)
        self.rows += 1
        if len(self._columns[0]) >= _BATCH_ROWS:
            self._flush()

    def _flush(self) -> None:
        if not self._columns[0]:
            return
        arrays = [
            self._pa.array(values, type=f.type)
            for values, f in zip(self._columns, self._schema, strict=True)
        ]
        self._writer.write_batch(self._pa.record_batch(arrays, schema=self._schema))
        for column in self._columns:
            column.clear()

    def close(self) -> None:
        self._flush()
        self._writer.close()


class _Exporter:
    def __init__(self, reader: RecordingReader, tables: dict[str, _Table]) -> None:
        self.reader = reader
        self.t = tables
        self._offsets: np.ndarray | None = None
        self.final_clock = False
        """A clock of the run's end (done, failed, interrupted) was met."""

    def offsets(self) -> np.ndarray:
        if self._offsets is None:
            data = self.reader.config_json
            if data is None:
                raise ExportError(
                    f"{self.reader.path}: no {CONFIG_ATTACHMENT} attachment before the first "
                    "truth message (the formation offsets are needed)"
                )
            try:
                scenario = cfg.from_json(data, source=f"{self.reader.path}:{CONFIG_ATTACHMENT}")
            except cfg.ScenarioError as exc:
                raise ExportError(str(exc)) from None
            self._offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
        return self._offsets

    def add(self, key: str, log_ns: int, m: Message, size: int) -> None:
        self.t["messages"].add((log_ns, key, type(m).__name__, m.publisher, m.step, m.seq, size))
        if isinstance(m, Truth):
            self._truth(m)
        elif isinstance(m, Telemetry):
            gains = m.gains
            self.t["telemetry"].add(
                (
                    m.step,
                    m.agent,
                    m.controller,
                    m.solve_ms,
                    m.cost,
                    gains[0] if len(gains) >= 2 else None,
                    gains[1] if len(gains) >= 2 else None,
                    json.dumps(gains),
                    *m.error,
                    *m.u_mps2,
                    m.neighbours_seen,
                    m.publisher,
                    log_ns,
                )
            )
            for name, value in m.values.items():
                self.t["values"].add((m.step, m.agent, name, value, log_ns))
        elif isinstance(m, Clock):
            self.final_clock = self.final_clock or m.state in END_STATES
        elif isinstance(m, Event):
            self.t["events"].add(
                (log_ns, m.step, m.t_s, m.kind, m.detail, m.source, m.publisher, m.seq)
            )
        elif isinstance(m, Faults):
            for imp in m.impairments:
                self.t["impairments"].add(
                    (
                        log_ns,
                        m.step,
                        m.t_s,
                        m.publisher,
                        imp.link,
                        imp.source,
                        imp.target,
                        imp.made_step,
                        imp.action,
                        imp.delay_s,
                    )
                )

    def _truth(self, m: Truth) -> None:
        states = np.array(m.states, dtype=np.float64)
        errors = formation_errors(
            states[None, :, :3], np.asarray([m.reference_pos_m], dtype=np.float64), self.offsets()
        )[0]
        table = self.t["states"]
        for i, (state, u, w, e) in enumerate(
            zip(m.states, m.inputs_mps2, m.wind_mps, errors.tolist(), strict=True), start=1
        ):
            table.add((m.step, m.t_s, i, *state, *u, *w, e))
        self.t["reference"].add((m.step, m.t_s, *m.reference_pos_m, *m.reference_state))


def export_recording(path: str | Path, out_dir: str | Path, *, fmt: str) -> ExportResult:
    """Write the tables of one recording into ``out_dir`` (created if missing) as
    ``<table>.csv`` or ``<table>.parquet``, and its ``config.json``.

    Raises :class:`ExportError` for an unknown format, a file that is not a recording, or a
    missing pyarrow; OSError for an output that cannot be written.
    """
    if fmt not in FORMATS:
        raise ExportError(f"--format: one of {', '.join(FORMATS)}, got {fmt!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reader = RecordingReader(path)
    files = {name: out / f"{name}.{fmt}" for name in TABLES}
    maker = _CsvTable if fmt == "csv" else _ParquetTable
    tables: dict[str, _Table] = {}
    try:
        for name, columns in TABLES.items():
            tables[name] = maker(files[name], columns)
        exporter = _Exporter(reader, tables)
        for key, log_ns, message, size in open_entries(reader):
            exporter.add(key, log_ns, message, size)
    except AnalysisError as exc:
        raise ExportError(str(exc)) from None
    finally:
        for table in tables.values():
            table.close()
    rows = {name: table.rows for name, table in tables.items()}
    if reader.config_json is not None:
        files["config"] = out / "config.json"
        files["config"].write_bytes(reader.config_json)
    missing = [] if exporter.final_clock else ["no final clock"]
    if RUN_END_METADATA not in reader.metadata:
        missing.append(f"no {RUN_END_METADATA} metadata")
    warnings = damage_warnings(reader.damage)
    if missing:
        warnings.insert(0, f"{', '.join(missing)}: the recording is incomplete")
    return ExportResult(files=files, rows=rows, warnings=warnings)
