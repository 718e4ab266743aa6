"""Parameter sweeps behind ``swarm sweep``: a grid of scenario settings x seeds, run in parallel.

A sweep is planned in full before anything runs: every grid point and seed is resolved to a
validated :class:`~swarm.core.config.Scenario` (a bad one raises
:class:`~swarm.core.config.ScenarioError`
naming the field and the grid point). Each run is an in-process lockstep simulation
(:func:`swarm.run.sim.run_sim`) in a worker process (a :class:`RunExecutor`: the local pool of
``--jobs``, or a Dask cluster, swarm/run/cluster.py, docs/sweeps.md); it records under a partial
name renamed to ``runs/<name>.mcap`` once whole, then writes ``runs/<name>.json`` (atomically)
with its summary, parameters, seed and the SHA-256 of its resolved configuration. A run whose
record exists with the same hash is not run again, so an interrupted sweep continues where it
stopped. At the end the records are gathered into ``summary.csv`` / ``summary.json`` and
plotted in ``plots/``.

Grid names: a dotted scenario path (``faults.vision.loss_p``, ``controller.dmpc.ants``,
``wind.components[0].amplitude_mps``) or a shorthand: ``controller`` (``controller.kind``) and
the fault shorthands ``dropout``, ``burst``, ``latency``, ``jitter``, which mean exactly what
the ``--dropout``/``--burst``/``--latency``/``--jitter`` options mean
(:func:`swarm.faults.options.fault_fields`). Dotted paths are applied after the shorthands.
Seeds are not a grid axis: run s of a point has seed ``scenario.seed + s``.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import hashlib
import itertools
import json
import multiprocessing
import os
import re
import signal
import socket
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import msgspec
import numpy as np

from agents.loading import check_controller
from swarm.core import config as cfg
from swarm.faults.options import FaultOptions, fault_fields
from swarm.results import strict_json
from swarm.results.summary import RunSummary
from swarm.run.parent_death import die_with

FAULT_SHORTHANDS: tuple[str, ...] = ("dropout", "burst", "latency", "jitter")
"""Grid names meaning the CLI options of the same name (:class:`FaultOptions` fields)."""
CONTROLLER = "controller"
"""The shorthand for ``controller.kind``."""
SHORTHANDS: tuple[str, ...] = (CONTROLLER, *FAULT_SHORTHANDS)
PLOT_METRICS: tuple[str, ...] = (
    "formation_rms_m",
    "formation_rms_last5_m",
    "iae_m_s",
    "control_tv",
    "settling_time_s",
)
"""The metrics plotted against every swept parameter."""

Value = object
"""A grid value: what :func:`swarm.core.config.parse_value` returns (floats for fault
shorthands)."""
Params = tuple[tuple[str, Value], ...]
"""One grid point: (name as given on the command line, value), in axis order."""
Record = dict[str, Any]
"""The content of ``runs/<name>.json``."""


class SweepError(Exception):
    """A bad sweep request that is not about one scenario field (a malformed --grid, ...)."""


# --------------------------------------------------------------------------------------------
# The grid


@dataclass(frozen=True)
class Axis:
    """One ``--grid NAME=V1,V2,...``: a parameter and its values, in the order given."""

    name: str
    values: tuple[Value, ...]


def as_number(name: str, value: Value) -> float:
    """A swept value as a float (fault shorthands and plot axes); SweepError if it is none."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise SweepError(f"--grid {name}: values must be numbers, got {value!r}")
    return float(value)


def target(name: str) -> str:
    """The scenario path a grid name sets: ``controller`` -> ``controller.kind``, a fault
    shorthand -> itself (expanded by :func:`fault_fields`), a dotted path -> itself."""
    if name == "seed":
        raise SweepError(
            "--grid seed: seeds are not a grid axis; --seeds K runs seeds scenario.seed + 0..K-1"
        )
    if name == CONTROLLER:
        return "controller.kind"
    return name


def parse_axis(spec: str) -> Axis:
    """``"NAME=V1,V2,..."`` -> :class:`Axis`; values split by
    :func:`~swarm.core.config.split_values`
    and parsed by :func:`~swarm.core.config.parse_value` (fault shorthands as floats)."""
    name, sep, text = spec.partition("=")
    name = name.strip()
    if not sep or not name:
        raise SweepError(f"--grid: expected NAME=V1,V2,..., got {spec!r}")
    target(name)
    texts = cfg.split_values(text)
    if any(not t for t in texts):
        raise SweepError(f"--grid {name}: empty value in {text!r}")
    values = [cfg.parse_value(t) for t in texts]
    if name in FAULT_SHORTHANDS:
        values = [as_number(name, v) for v in values]
    canonical = [json.dumps(v, sort_keys=True, default=str) for v in values]
    if len(set(canonical)) != len(canonical):
        raise SweepError(f"--grid {name}: a value is given twice in {text!r}")
    return Axis(name=name, values=tuple(values))


def parse_grid(specs: Iterable[str]) -> tuple[Axis, ...]:
    """Every ``--grid`` of a command line; a parameter may be swept only once."""
    axes = tuple(parse_axis(spec) for spec in specs)
    seen: dict[str, str] = {}
    for axis in axes:
        key = target(axis.name)
        if key in seen:
            raise SweepError(f"--grid {axis.name}: already swept as --grid {seen[key]}")
        seen[key] = axis.name
    return axes


def expand(axes: Sequence[Axis]) -> list[Params]:
    """Every grid point, the first axis varying slowest (no axes: one empty point)."""
    names = [a.name for a in axes]
    return [
        tuple(zip(names, combo, strict=True))
        for combo in itertools.product(*[a.values for a in axes])
    ]


_SEGMENT = re.compile(r"\.?(?P<name>[^.\[\]]+)|\[(?P<index>\d+)\]")


def _path_exists(data: object, path: str) -> bool:
    """Whether a dotted path (``a.b[2].c``) names an existing entry of builtin ``data``."""
    pos = 0
    node = data
    while pos < len(path):
        m = _SEGMENT.match(path, pos)
        if m is None or (m["name"] is not None and (pos == 0) == path.startswith(".", pos)):
            return False
        pos = m.end()
        if m["name"] is not None:
            if not isinstance(node, dict) or m["name"] not in node:
                return False
            node = node[m["name"]]
        else:
            index = int(m["index"])
            if not isinstance(node, list) or index >= len(node):
                return False
            node = node[index]
    return bool(path)


def check_name(name: str, base: cfg.Scenario, *, source: str) -> None:
    """Refuse a grid name that is neither a shorthand nor a field of ``base``."""
    if name in SHORTHANDS:
        return
    path = target(name)
    data = json.loads(cfg.to_json(base))
    if _path_exists(data, path):
        return
    try:  # for the schema's own words ("unknown field; did you mean ...")
        cfg.set_fields(base, {path: None}, source=source)
        reason = "not a field"
    except cfg.ScenarioError as exc:
        reason = f"{exc.field}: {exc.reason}"
    raise SweepError(
        f"--grid {name}: unknown parameter ({reason}); give a dotted scenario path such as "
        f"faults.vision.loss_p, or one of {', '.join(SHORTHANDS)}"
    )


def point_label(params: Params) -> str:
    """``dropout=0.1, latency=0.2`` (for messages and tables)."""
    return ", ".join(f"{n}={value_text(v)}" for n, v in params) or "(no grid)"


def point_fields(
    params: Params, *, base: cfg.Scenario, faults: FaultOptions, source: str
) -> dict[str, object]:
    """The scenario fields (dotted paths) one grid point sets, on top of the fixed options."""
    swept = {n: as_number(n, v) for n, v in params if n in FAULT_SHORTHANDS}
    options = dataclasses.replace(
        faults,
        dropout=swept.get("dropout", faults.dropout),
        burst=swept.get("burst", faults.burst),
        latency_s=swept.get("latency", faults.latency_s),
        jitter_s=swept.get("jitter", faults.jitter_s),
    )
    fields = fault_fields(options, base, source=source)
    fields.update({target(n): v for n, v in params if n not in FAULT_SHORTHANDS})
    return fields


def resolve_point(
    base: cfg.Scenario, params: Params, seed: int, *, faults: FaultOptions, source: str
) -> cfg.Scenario:
    """The validated scenario of one grid point and seed; a
    :class:`~swarm.core.config.ScenarioError`
    names the field and, in its source, the grid point."""
    where = f"{source} (grid point {point_label(params)}, seed {seed})"
    fields = point_fields(params, base=base, faults=faults, source=where)
    fields["seed"] = seed
    return check_controller(cfg.set_fields(base, fields, source=where), source=where)


# --------------------------------------------------------------------------------------------
# The plan


UNSAFE_FILE_CHARS = re.compile(r"[^A-Za-z0-9._=+-]")
_MAX_NAME = 120


def value_text(value: Value) -> str:
    """A value as it appears in labels and file names (strings bare, the rest as JSON)."""
    return value if isinstance(value, str) else json.dumps(value, default=str)


def run_name(params: Params, seed: int) -> str:
    """A file name for one run, from its parameter values and seed: readable
    (``dropout=0.1_latency=0.0_seed2``) when that is lossless and short, else a cleaned,
    shortened form with a hash of the exact values appended (so it stays unique)."""
    readable = "_".join([*(f"{n}={value_text(v)}" for n, v in params), f"seed{seed}"])
    clean = UNSAFE_FILE_CHARS.sub("-", readable)
    if clean == readable and len(clean) <= _MAX_NAME:
        return clean
    digest = hashlib.sha256(json.dumps([params, seed], default=str).encode()).hexdigest()[:10]
    return f"{clean[:_MAX_NAME]}-h{digest}"


def config_hash(scenario: cfg.Scenario) -> str:
    """SHA-256 (hex) of the resolved configuration, :func:`swarm.core.config.to_json`."""
    return hashlib.sha256(cfg.to_json(scenario)).hexdigest()


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a grid point and a seed, resolved."""

    name: str
    params: Params
    seed: int
    scenario: cfg.Scenario
    config_sha256: str
    mcap: Path
    record: Path


@dataclass(frozen=True)
class SweepPlan:
    source: str
    base: cfg.Scenario
    axes: tuple[Axis, ...]
    seeds: tuple[int, ...]
    out_dir: Path
    runs: tuple[RunSpec, ...]

    @property
    def runs_dir(self) -> Path:
        return self.out_dir / "runs"


def plan_sweep(
    base: cfg.Scenario,
    axes: Sequence[Axis],
    *,
    seeds: int,
    out_dir: Path,
    source: str,
    faults: FaultOptions | None = None,
) -> SweepPlan:
    """Resolve every grid point x seed up front (raises on the first invalid one).

    ``base``: the scenario with the fixed overrides (steps, agents, controller) applied, but
    not the fault shorthands: those are ``faults``, combined with the swept ones per point.
    """
    if seeds < 1:
        raise SweepError(f"--seeds: must be >= 1, got {seeds}")
    for axis in axes:
        check_name(axis.name, base, source=source)
    options = faults if faults is not None else FaultOptions()
    seed_values = tuple(base.seed + s for s in range(seeds))
    runs_dir = out_dir / "runs"
    runs: list[RunSpec] = []
    for params in expand(axes):
        for seed in seed_values:
            scenario = resolve_point(base, params, seed, faults=options, source=source)
            name = run_name(params, seed)
            runs.append(
                RunSpec(
                    name=name,
                    params=params,
                    seed=seed,
                    scenario=scenario,
                    config_sha256=config_hash(scenario),
                    mcap=runs_dir / f"{name}.mcap",
                    record=runs_dir / f"{name}.json",
                )
            )
    return SweepPlan(
        source=source,
        base=base,
        axes=tuple(axes),
        seeds=seed_values,
        out_dir=out_dir,
        runs=tuple(runs),
    )


def describe(plan: SweepPlan) -> dict[str, Any]:
    """The content of ``sweep.json``: the grid, the seeds and every planned run."""
    return {
        "scenario": plan.base.name,
        "source": plan.source,
        "base_config_sha256": config_hash(plan.base),
        "grid": [
            {"name": a.name, "target": target(a.name), "values": list(a.values)} for a in plan.axes
        ],
        "seeds": list(plan.seeds),
        "runs": [
            {
                "name": r.name,
                "params": dict(r.params),
                "seed": r.seed,
                "config_sha256": r.config_sha256,
                "mcap": str(r.mcap),
            }
            for r in plan.runs
        ],
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }


def write_json_atomic(path: Path, data: object) -> None:
    """Write JSON to a temporary file next to ``path``, then :func:`os.replace` it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, default=str)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def stored_record(spec: RunSpec) -> Record | None:
    """The stored record of a run with the same configuration, whatever its status, else None."""
    try:
        record = json.loads(spec.record.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("config_sha256") != spec.config_sha256:
        return None
    return record


def load_record(spec: RunSpec) -> Record | None:
    """The stored record of a run if it finished ok with the same configuration, else None."""
    record = stored_record(spec)
    if record is None:
        return None
    if record.get("status") == "ok" and spec.mcap.is_file():
        try:
            stored_summary(record)
        except msgspec.ValidationError:  # an older record's summary: run it again
            return None
        return record
    return None


def stored_summary(record: Record) -> RunSummary | None:
    """The typed summary of a stored record (None for a run that did not finish ok); raises
    msgspec.ValidationError for one that is not a :class:`~swarm.results.summary.RunSummary`."""
    data = record.get("summary")
    return None if data is None else msgspec.convert(data, RunSummary)


# --------------------------------------------------------------------------------------------
# Running (in worker processes)


class _StopRequestedError(Exception):
    """Raised inside a worker's run when the sweep is being stopped."""


_stop_event: Any = None
"""The worker's copy of the sweep's stop event (set by :func:`_init_worker`)."""


def _init_worker(stop: Any, parent_pid: int) -> None:
    global _stop_event
    _stop_event = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops us through the event
    die_with(parent_pid)  # and a SIGKILLed parent leaves no worker behind


def stop_runs_in_this_process() -> None:
    """Make the run in progress in this process, and any later one, stop within one control
    period (:class:`_StopRequestedError`; its record says ``interrupted`` and is not written).
    A LocalCluster's workers are told so when the sweep is interrupted (swarm/run/cluster.py),
    as the ``--jobs`` pool's are through their stop event."""
    global _stop_event
    event = threading.Event()
    event.set()
    _stop_event = event


def _check_stop(_done: int, _total: int) -> None:
    if _stop_event is not None and _stop_event.is_set():
        raise _StopRequestedError


def _base_record(spec: RunSpec) -> Record:
    return {
        "name": spec.name,
        "params": dict(spec.params),
        "seed": spec.seed,
        "scenario": spec.scenario.name,
        "controller": spec.scenario.controller.kind,
        "config_sha256": spec.config_sha256,
        "mcap": str(spec.mcap),
    }


def partial_path(spec: RunSpec) -> Path:
    """Where one attempt of a run records before its recording is complete:
    ``runs/.<name>.mcap.<host>-<pid>.part``, renamed to ``runs/<name>.mcap`` at the end. One
    name per process, so two attempts of a run (a Dask worker thought lost that still runs,
    docs/sweeps.md "A lost worker") never write one file, and ``<name>.mcap`` only ever holds a
    whole recording."""
    return spec.mcap.with_name(f".{spec.mcap.name}.{socket.gethostname()}-{os.getpid()}.part")


def discard_partials(plan: SweepPlan) -> int:
    """Remove what attempts that did not finish left behind (a killed worker's ``.part``
    files, :func:`partial_path`); the number removed."""
    removed = 0
    for spec in plan.runs:
        for part in spec.mcap.parent.glob(f".{spec.mcap.name}.*.part"):
            part.unlink(missing_ok=True)
            removed += 1
    return removed


def _discard(part: Path) -> None:
    with contextlib.suppress(OSError):  # never there, or its directory is the failure itself
        part.unlink(missing_ok=True)


def execute_run(spec: RunSpec) -> Record:
    """Run one simulation, then write its record atomically (status ``ok`` or ``failed``).

    The recording is made under :func:`partial_path` and renamed to ``spec.mcap`` once whole.
    Returns ``{"status": "interrupted"}`` (and writes nothing, removing the partial MCAP) when
    the sweep is stopped while it runs.
    """
    from swarm.run.sim import run_sim

    record = _base_record(spec)
    part = partial_path(spec)
    try:
        # its runs fill the cores already: no second process per run
        result = run_sim(spec.scenario, out=part, progress=_check_stop, recorder_process=False)
        os.replace(part, spec.mcap)
        summary = msgspec.structs.replace(result.summary, mcap=str(spec.mcap))
        metrics = summary.metrics
        record |= {
            "status": "ok",
            "summary": strict_json.to_builtins(summary),
            "formation_rms_last5_m": None if metrics is None else metrics.formation_rms_last5_m,
        }
    except _StopRequestedError:
        _discard(part)
        return record | {"status": "interrupted"}
    except Exception as exc:
        _discard(part)
        record |= {
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
        }
    write_json_atomic(spec.record, record)
    return record


def failed_record(spec: RunSpec, exc: BaseException) -> Record:
    """The record of a run whose worker died (written atomically): status ``failed``."""
    record = _base_record(spec) | {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
    write_json_atomic(spec.record, record)
    return record


class RunExecutor(Protocol):
    """Where a sweep's pending runs execute: :class:`LocalPool` (``--jobs``) or a Dask
    cluster (:class:`swarm.run.cluster.DaskExecutor`, ``--cluster``; docs/sweeps.md). Either
    runs :func:`execute_run` once per run and returns each run's record, calling
    ``on_record`` as each arrives; on KeyboardInterrupt it stops what it started and
    re-raises."""

    def run_all(
        self, pending: Sequence[RunSpec], on_record: Callable[[Record], None] | None
    ) -> dict[str, Record]: ...


@dataclass(frozen=True)
class SweepOutcome:
    records: tuple[Record, ...]
    """One record per planned run, in plan order."""
    skipped: int
    """Runs not run again (a matching record existed)."""
    failed: int


def run_sweep(
    plan: SweepPlan,
    *,
    jobs: int = 1,
    executor: RunExecutor | None = None,
    on_start: Callable[[int, int], None] | None = None,
    on_record: Callable[[Record], None] | None = None,
) -> SweepOutcome:
    """Run every planned run that has no matching record on ``executor`` (default: a
    :class:`LocalPool` of ``jobs`` processes).

    ``on_start(skipped, total)`` is called once before the first run, ``on_record`` after each
    run. On KeyboardInterrupt the executor stops its runs and the KeyboardInterrupt is
    re-raised; finished runs keep their records.
    """
    if jobs < 1:
        raise SweepError(f"--jobs: must be >= 1, got {jobs}")
    plan.runs_dir.mkdir(parents=True, exist_ok=True)
    done: dict[str, Record] = {}
    for spec in plan.runs:
        record = load_record(spec)
        if record is not None:
            done[spec.name] = record
    skipped = len(done)
    if on_start is not None:
        on_start(skipped, len(plan.runs))
    pending = [s for s in plan.runs if s.name not in done]
    if pending:
        runner = executor if executor is not None else LocalPool(jobs)
        done |= runner.run_all(pending, on_record)
        discard_partials(plan)
    records = tuple(done[s.name] for s in plan.runs)
    failed = sum(1 for r in records if r.get("status") != "ok")
    return SweepOutcome(records=records, skipped=skipped, failed=failed)


@dataclass(frozen=True)
class LocalPool:
    """``--jobs J``: a pool of ``jobs`` spawned processes on this machine."""

    jobs: int

    def run_all(
        self, pending: Sequence[RunSpec], on_record: Callable[[Record], None] | None
    ) -> dict[str, Record]:
        context = multiprocessing.get_context("spawn")  # no inherited threads or sessions
        stop = context.Event()
        results: dict[str, Record] = {}
        with ProcessPoolExecutor(
            max_workers=min(self.jobs, len(pending)),
            mp_context=context,
            initializer=_init_worker,
            initargs=(stop, os.getpid()),
        ) as pool:
            futures: dict[Future[Record], RunSpec] = {}
            try:
                futures = {pool.submit(execute_run, spec): spec for spec in pending}
                for future in as_completed(futures):
                    spec = futures[future]
                    try:
                        record = future.result()
                    except Exception as exc:  # a worker that died (BrokenProcessPool, ...)
                        record = failed_record(spec, exc)
                    results[spec.name] = record
                    if on_record is not None:
                        on_record(record)
            except KeyboardInterrupt:
                stop.set()
                pool.shutdown(wait=True, cancel_futures=True)
                raise
        return results


# --------------------------------------------------------------------------------------------
# Summary


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"solve_ms": {"p50": 1.0}}`` -> ``{"solve_ms.p50": 1.0}``."""
    flat: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, Mapping):
            flat |= flatten(value, f"{prefix}{key}.")
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def summary_row(record: Record, axes: Sequence[Axis]) -> dict[str, Any]:
    """One row of the summary: swept parameters (named as given), seed, controller, run,
    status, every metric flattened, ``formation_rms_last5_m``, ``wall_time_s``, ``mcap``."""
    row: dict[str, Any] = {a.name: record["params"].get(a.name) for a in axes}
    row["seed"] = record["seed"]
    row.setdefault(CONTROLLER, record["controller"])
    row["run"] = record["name"]
    row["status"] = record["status"]
    summary = stored_summary(record)
    if summary is not None and summary.metrics is not None:
        row |= flatten(strict_json.to_builtins(summary.metrics))
    row["formation_rms_last5_m"] = record.get("formation_rms_last5_m")
    row["wall_time_s"] = None if summary is None else summary.wall_time_s
    row["mcap"] = record["mcap"]
    row["error"] = record.get("error")
    return row


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    tail = ["formation_rms_last5_m", "wall_time_s", "mcap", "error"]
    return [c for c in columns if c not in tail] + tail


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return value if isinstance(value, str) else json.dumps(value, default=str)


def write_summary(out_dir: Path, rows: Sequence[Mapping[str, Any]]) -> tuple[Path, Path]:
    """``summary.csv`` and ``summary.json`` (a list of row objects), both written atomically."""
    columns = _columns(rows)
    csv_path, json_path = out_dir / "summary.csv", out_dir / "summary.json"
    tmp = out_dir / f".summary.csv.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([_csv_cell(row.get(c)) for c in columns])
    os.replace(tmp, csv_path)
    write_json_atomic(json_path, [{c: row.get(c) for c in columns} for row in rows])
    return csv_path, json_path


def _mean(values: Sequence[Any]) -> float | None:
    numbers = [float(v) for v in values if v is not None]
    return float(np.mean(numbers)) if numbers else None


def point_means(
    rows: Sequence[Mapping[str, Any]], axes: Sequence[Axis], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """Per grid point (and controller when it is not swept): the parameters, ``seeds`` (runs
    that finished ok) and the mean of each metric over them (None if none has a value)."""
    keys = [a.name for a in axes]
    if CONTROLLER not in keys:
        keys.append(CONTROLLER)
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(json.dumps([row[k] for k in keys]), []).append(row)
    means: list[dict[str, Any]] = []
    for members in groups.values():
        ok = [r for r in members if r["status"] == "ok"]
        entry: dict[str, Any] = {k: members[0][k] for k in keys}
        entry["seeds"] = len(ok)
        entry |= {m: _mean([r.get(m) for r in ok]) for m in metrics}
        means.append(entry)
    return means
