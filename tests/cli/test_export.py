"""``swarm export``: tidy tables that read back to the same numbers (swarm/results/export.py).

The round trip: export a real recording, read the tables back with the csv module or pyarrow,
and recompute from them the metrics that ``swarm analyze`` computes from the recording.
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import report_json, strict_json_loads
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.core.messages import Event, Faults, Telemetry
from swarm.core.metrics import compute_metrics
from swarm.recording.writer import read_recording
from swarm.results.export import TABLES, export_recording
from swarm.results.strict_json import to_builtins

runner = CliRunner()


@pytest.fixture(scope="module")
def faulted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper-8, 40 steps, vision loss and latency, command loss, a crash and a restart."""
    out = tmp_path_factory.mktemp("export") / "run.mcap"
    args = ["sim", "paper-8", "-c", "backstepping", "--steps", "40", "--out", str(out)]
    args += ["--dropout", "0.3", "--latency", "0.2", "--fault", "command.loss_p=0.1"]
    args += ["--kill", "3@1", "--restart", "3@2", "--json"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return out


def _read_csv(path: Path) -> dict[str, list[str]]:
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    return {name: [row[i] for row in body] for i, name in enumerate(header)}


def _read_parquet(path: Path) -> dict[str, list[Any]]:
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(path)
    columns: dict[str, list[Any]] = table.to_pydict()
    return columns


def _floats(values: list[Any]) -> np.ndarray:
    return np.array([float(v) for v in values], dtype=np.float64)


def _metrics_from_tables(
    states: dict[str, list[Any]],
    reference: dict[str, list[Any]],
    telemetry: dict[str, list[Any]],
    config: bytes,
) -> tuple[dict[str, object], float]:
    scenario = cfg.from_json(config, source="config.json")
    n = scenario.n_agents
    steps = len(reference["step"])
    assert len(states["step"]) == steps * n
    assert [int(v) for v in states["uav"][:n]] == list(range(1, n + 1))

    def grid(*names: str) -> np.ndarray:
        return np.stack([_floats(states[c]) for c in names], axis=-1).reshape(steps, n, -1)

    positions = grid("x_m", "y_m", "z_m")
    inputs = grid("ax_mps2", "ay_mps2", "az_mps2")
    ref = np.stack([_floats(reference[c]) for c in ("x_m", "y_m", "z_m")], axis=-1)
    metrics = compute_metrics(
        positions_m=positions,
        reference_m=ref,
        inputs_mps2=inputs[1:],
        offsets_m=np.asarray(scenario.formation.offsets_m, dtype=np.float64),
        ts_s=scenario.time.ts_s,
        solve_ms=list(_floats(telemetry["solve_ms"])),
    )
    errors = _floats(states["formation_error_m"]).reshape(steps, n)
    rms_from_column = float(np.sqrt(np.mean(errors[:, 1:] ** 2)))
    return metrics, rms_from_column


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_export_round_trips_to_the_same_numbers(faulted: Path, tmp_path: Path, fmt: str) -> None:
    if fmt == "parquet":
        pytest.importorskip("pyarrow")
    out = tmp_path / "tables"
    result = runner.invoke(app, ["export", str(faulted), "--format", fmt, "-o", str(out), "--json"])
    assert result.exit_code == 0, result.output
    summary = strict_json_loads(result.stdout)
    assert summary["warnings"] == []
    assert set(summary["tables"]) == {*TABLES, "config"}
    read = _read_csv if fmt == "csv" else _read_parquet
    tables = {name: read(out / f"{name}.{fmt}") for name in TABLES}
    for name, columns in TABLES.items():
        assert list(tables[name]) == [c for c, _ in columns], name
        assert summary["tables"][name]["rows"] == len(tables[name][columns[0][0]])

    report = report_json(faulted)
    metrics, rms = _metrics_from_tables(
        tables["states"],
        tables["reference"],
        tables["telemetry"],
        (out / "config.json").read_bytes(),
    )
    assert to_builtins(metrics) == report["metrics"]
    assert rms == report["metrics"]["formation_rms_m"]

    rec = read_recording(faulted)
    assert len(tables["messages"]["key"]) == report["messages"]["recorded"] == len(rec.messages)
    assert [str(k) for k in tables["messages"]["key"]] == [k for k, _t, _m in rec.messages]
    assert [int(s) for s in tables["messages"]["seq"]] == [m.seq for _k, _t, m in rec.messages]
    events = [m for _k, _t, m in rec.messages if isinstance(m, Event)]
    assert [str(k) for k in tables["events"]["kind"]] == [e.kind for e in events]
    impairments = [
        (m, i) for _k, _t, m in rec.messages if isinstance(m, Faults) for i in m.impairments
    ]
    imp = tables["impairments"]
    assert len(imp["action"]) == len(impairments) > 0
    assert [str(a) for a in imp["action"]] == [i.action for _m, i in impairments]
    delays = _floats(imp["delay_s"])
    assert list(delays) == [i.delay_s for _m, i in impairments]
    # The fault totals of analyze from the impairments table.
    lost_vision = sum(
        1
        for link, a in zip(imp["link"], imp["action"], strict=True)
        if (link, a) == ("vision", "lost")
    )
    kinds = {r["kind"]: r for r in report["links"]["by_kind"]}
    assert lost_vision == kinds["vision"]["lost"]
    # Solve times per agent from the telemetry table.
    uav = np.array([int(u) for u in tables["telemetry"]["uav"]])
    solve = _floats(tables["telemetry"]["solve_ms"])
    for row in report["per_agent"]:
        mine = solve[uav == row["uav"]]
        assert row["solve_ms"]["n"] == mine.size
        assert row["solve_ms"]["p50"] == float(np.percentile(mine, 50))


def test_export_of_a_truncated_recording_goes_as_far_as_it_can(
    faulted: Path, tmp_path: Path
) -> None:
    data = faulted.read_bytes()
    short = tmp_path / "short.mcap"
    short.write_bytes(data[: int(len(data) * 0.5)])
    result = export_recording(short, tmp_path / "out", fmt="csv")
    assert result.warnings[0] == "no final clock: the recording is incomplete"
    assert any("truncated" in w for w in result.warnings)
    full = export_recording(faulted, tmp_path / "full", fmt="csv")
    assert 0 < result.rows["states"] < full.rows["states"]
    states = _read_csv(result.files["states"])
    assert len(states["step"]) == result.rows["states"]
    cli = runner.invoke(app, ["export", str(short), "-o", str(tmp_path / "cli")])
    assert cli.exit_code == 0 and "warning: no final clock" in cli.stderr
    assert "states" in cli.stdout


def test_export_bad_input_exits_2(faulted: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["export", str(faulted), "--format", "xlsx", "-o", str(tmp_path)])
    assert result.exit_code == 2 and "--format: one of csv, parquet" in result.stderr
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"\x00" * 64)
    result = runner.invoke(app, ["export", str(junk), "-o", str(tmp_path / "j")])
    assert result.exit_code == 2 and "not an MCAP file" in result.stderr


def test_a_controllers_named_values_are_a_table_of_their_own(tmp_path: Path) -> None:
    """``Decision.telemetry`` of a plugin (examples/formation_pd.py reports position_error_m)
    becomes the ``values`` table: one row per agent, step and name, the recorded numbers."""
    out = tmp_path / "pd.mcap"
    plugin = str(Path(__file__).parents[2] / "examples" / "formation_pd.py") + ":PLUGIN"
    result = runner.invoke(app, ["sim", "-c", plugin, "--steps", "12", "--out", str(out)])
    assert result.exit_code == 0, result.output
    tables = tmp_path / "tables"
    result = runner.invoke(app, ["export", str(out), "-o", str(tables), "--json"])
    assert result.exit_code == 0, result.output
    values = _read_csv(tables / "values.csv")
    recorded = [
        (m.step, m.agent, name, value)
        for _k, _t, m in read_recording(out).messages
        if isinstance(m, Telemetry)
        for name, value in m.values.items()
    ]
    assert len(recorded) == 12 * 4  # every agent, every step
    exported = list(
        zip(
            map(int, values["step"]),
            map(int, values["uav"]),
            values["name"],
            map(float, values["value"]),
            strict=True,
        )
    )
    assert exported == recorded
    assert {name for _s, _u, name, _v in exported} == {"position_error_m"}
