"""``swarm sweep``: grid parsing and resolution (pure), validation through the CLI, an
end-to-end sweep with resumption, and the last-5-s formation error."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import scenario as built_in_scenario
from typer.testing import CliRunner

from cli import app, resolve_scenario
from swarm.core import config as cfg
from swarm.core.metrics import window_rms
from swarm.faults.options import FaultOptions
from swarm.present.sweep_plots import wants_log_scale
from swarm.recording.writer import read_recording
from swarm.run import sweep as sw
from swarm.run.sim import run_sim

runner = CliRunner()
SOURCE = "paper-straight"


# -- grid expansion and names ----------------------------------------------------------------


def test_axis_values_are_split_and_parsed() -> None:
    axis = sw.parse_axis("wind.components[0].amplitude_mps=[1, 2, 3],[0, 0, 0]")
    assert axis == sw.Axis("wind.components[0].amplitude_mps", ([1, 2, 3], [0, 0, 0]))
    assert sw.parse_axis("controller=dmpc,qp").values == ("dmpc", "qp")
    assert sw.parse_axis("controller.dmpc.ants=8,16").values == (8, 16)
    dropout = sw.parse_axis("dropout=0,0.25")
    assert dropout.values == (0.0, 0.25)
    assert all(isinstance(v, float) for v in dropout.values)


@pytest.mark.parametrize(
    ("spec", "fragment"),
    [
        ("dropout", "NAME=V1,V2"),
        ("=1,2", "NAME=V1,V2"),
        ("seed=0,1", "--seeds"),
        ("latency=0.1,fast", "must be numbers"),
        ("dropout=0.1,,0.2", "empty value"),
        ("dropout=0.1,0.1", "twice"),
    ],
)
def test_malformed_axes_are_refused(spec: str, fragment: str) -> None:
    with pytest.raises(sw.SweepError, match=fragment):
        sw.parse_axis(spec)


def test_a_parameter_is_swept_once() -> None:
    with pytest.raises(sw.SweepError, match="already swept"):
        sw.parse_grid(["controller=dmpc", "controller.kind=qp"])


def test_expand_is_the_cartesian_product_first_axis_slowest() -> None:
    axes = sw.parse_grid(["dropout=0,0.1", "controller=dmpc,backstepping,qp"])
    points = sw.expand(axes)
    assert len(points) == 6
    assert points[0] == (("dropout", 0.0), ("controller", "dmpc"))
    assert points[2] == (("dropout", 0.0), ("controller", "qp"))
    assert points[3] == (("dropout", 0.1), ("controller", "dmpc"))
    assert sw.expand(()) == [()]


def test_names_resolve_to_scenario_paths() -> None:
    assert sw.target("controller") == "controller.kind"
    assert sw.target("faults.vision.loss_p") == "faults.vision.loss_p"
    base = built_in_scenario(SOURCE, steps=10)
    for name in (
        "dropout",
        "controller",
        "faults.plan.latency_s",
        "wind.components[0].omega_radps",
    ):
        sw.check_name(name, base, source=SOURCE)
    with pytest.raises(sw.SweepError, match=r"los_p.*did you mean"):
        sw.check_name("faults.vision.los_p", base, source=SOURCE)
    with pytest.raises(sw.SweepError, match="unknown parameter"):
        sw.check_name("droput", base, source=SOURCE)
    with pytest.raises(sw.SweepError, match="unknown parameter"):
        sw.check_name("wind.components[5].amplitude_mps", base, source=SOURCE)


def test_run_names_are_readable_safe_and_unique() -> None:
    assert sw.run_name((("dropout", 0.1), ("controller", "dmpc")), 2) == (
        "dropout=0.1_controller=dmpc_seed2"
    )
    a = sw.run_name((("wind.components[0].amplitude_mps", [1, 2, 3]),), 0)
    b = sw.run_name((("wind.components[0].amplitude_mps", [1, 2, 4]),), 0)
    assert a != b
    assert all(c.isalnum() or c in "._=+-" for c in a)
    assert a == sw.run_name((("wind.components[0].amplitude_mps", [1, 2, 3]),), 0)


def test_swept_fault_shorthands_mean_what_the_options_mean() -> None:
    base = built_in_scenario(SOURCE, steps=10)
    for swept, fixed, options in [
        ((("dropout", 0.2),), FaultOptions(), FaultOptions(dropout=0.2)),
        ((("dropout", 0.2),), FaultOptions(burst=3.0), FaultOptions(dropout=0.2, burst=3.0)),
        ((("latency", 0.1), ("jitter", 0.05)), FaultOptions(), FaultOptions(None, None, 0.1, 0.05)),
    ]:
        got = sw.resolve_point(base, swept, 0, faults=fixed, source=SOURCE)
        want = resolve_scenario(
            SOURCE, controller=None, seed=0, steps=10, agents=None, faults=options
        )
        assert cfg.to_json(got) == cfg.to_json(want)
    assert got.faults.vision.jitter_s == got.faults.plan.jitter_s == 0.05


def test_plan_resolves_every_point_and_seed(tmp_path: Path) -> None:
    axes = sw.parse_grid(["faults.vision.loss_p=0,0.3", "controller=dmpc,backstepping"])
    plan = sw.plan_sweep(
        built_in_scenario(SOURCE, steps=10), axes, seeds=3, out_dir=tmp_path, source=SOURCE
    )
    assert len(plan.runs) == 12
    assert len({r.name for r in plan.runs}) == len({r.config_sha256 for r in plan.runs}) == 12
    last = plan.runs[-1]
    assert (last.scenario.faults.vision.loss_p, last.scenario.controller.kind) == (
        0.3,
        "backstepping",
    )
    assert [r.seed for r in plan.runs[:3]] == [0, 1, 2]
    assert last.mcap == tmp_path / "runs" / f"{last.name}.mcap"


def test_an_invalid_point_names_the_field_and_the_point(tmp_path: Path) -> None:
    axes = sw.parse_grid(["faults.vision.loss_p=0.5,1.5"])
    with pytest.raises(cfg.ScenarioError) as info:
        sw.plan_sweep(
            built_in_scenario(SOURCE, steps=10), axes, seeds=1, out_dir=tmp_path, source=SOURCE
        )
    assert info.value.field == "faults.vision.loss_p"
    assert "faults.vision.loss_p=1.5" in str(info.value)


# -- the CLI refuses a bad grid before running anything ---------------------------------------


@pytest.mark.parametrize(
    ("grid", "fragments"),
    [
        ("dropout=0,1.5", ["faults.vision.loss_p", "dropout=1.5"]),
        ("controller=dmpc,pid", ["controller.kind", "controller=pid"]),
        ("controller.dmpc.ants=8,1", ["controller.dmpc.ants", "controller.dmpc.ants=1"]),
        ("faults.vison.loss_p=0.1", ["unknown parameter", "faults.vison"]),
        ("seed=1,2", ["--seeds"]),
    ],
)
def test_cli_refuses_an_invalid_grid_with_exit_2(
    tmp_path: Path, grid: str, fragments: list[str]
) -> None:
    out = tmp_path / "sweep"
    result = runner.invoke(app, ["sweep", "--grid", grid, "--steps", "10", "--out", str(out)])
    assert result.exit_code == 2, result.output
    text = " ".join(result.output.split())  # undo rich's line wrapping
    for fragment in fragments:
        assert fragment in text
    assert not out.exists()


# -- formation_rms_last5_m ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("values", "log"),
    [
        ([0.006, 0.02, 1.4], True),  # 230x: the small values would sit on the floor
        ([0.07, 0.3, 0.9], False),
        ([0.0, 0.5, 2.0], False),  # a zero cannot go on a log axis
        ([], False),
    ],
)
def test_plots_go_logarithmic_only_for_a_wide_positive_range(
    values: list[float], log: bool
) -> None:
    assert wants_log_scale(values) is log


def test_window_rms_takes_only_the_last_seconds() -> None:
    times = np.arange(0.0, 10.01, 0.5)  # 21 samples, 0..10 s
    errors = np.zeros((times.size, 3))
    errors[:, 0] = 100.0  # the leader's tracking error is not a formation error
    errors[times < 5.0, 1:] = 9.0
    errors[times >= 5.0, 1] = 3.0
    errors[times >= 5.0, 2] = 4.0
    assert window_rms(errors, times, 5.0) == pytest.approx(np.sqrt((9 + 16) / 2))
    whole = np.sqrt(np.mean(errors[:, 1:] ** 2))
    assert window_rms(errors, times, 60.0) == pytest.approx(whole)
    assert window_rms(errors[:, :1], times, 5.0) == 0.0


def test_formation_rms_last5_of_the_summary_matches_the_true_states(tmp_path: Path) -> None:
    scenario = built_in_scenario(SOURCE, steps=60)  # 6 s: the last 5 s are t >= 1 s
    mcap = tmp_path / "run.mcap"
    result = run_sim(scenario, out=mcap)
    states = result.states
    offsets = np.asarray(scenario.formation.offsets_m)
    times = np.arange(states.shape[0]) * scenario.time.ts_s
    squares = [
        float(np.sum((states[k, i, :3] - states[k, 0, :3] - offsets[i]) ** 2))
        for k in range(states.shape[0])
        if times[k] >= 1.0 - 1e-9
        for i in range(1, scenario.n_agents)
    ]
    assert len(squares) == 51 * 3
    expected = float(np.sqrt(np.mean(squares)))
    # The run's summary has it (what the sweep's column is, and `swarm sim` prints).
    assert result.summary.metrics.formation_rms_last5_m == pytest.approx(expected, rel=1e-12)


def test_a_run_that_raises_is_recorded_as_failed(tmp_path: Path) -> None:
    (tmp_path / "not-a-dir").write_text("")
    plan = sw.plan_sweep(
        built_in_scenario(SOURCE, steps=10), (), seeds=1, out_dir=tmp_path, source=SOURCE
    )
    spec = plan.runs[0]
    bad = sw.RunSpec(
        name=spec.name,
        params=spec.params,
        seed=spec.seed,
        scenario=spec.scenario,
        config_sha256=spec.config_sha256,
        mcap=tmp_path / "not-a-dir" / "run.mcap",
        record=tmp_path / "runs" / "failed.json",
    )
    record = sw.execute_run(bad)
    assert record["status"] == "failed"
    stored = json.loads(bad.record.read_text())
    assert stored["status"] == "failed" and stored["error"]
    assert sw.load_record(bad) is None  # a failed run is run again on resume


# -- an end-to-end sweep, resumed -----------------------------------------------------------


def _sweep(out: Path, *extra: str) -> dict[str, Any]:
    args = ["sweep", "paper-straight", "--grid", "dropout=0,0.2", "--grid"]
    args += ["controller=dmpc,backstepping", "--seeds", "2", "--steps", "15", "--jobs", "2"]
    result = runner.invoke(app, [*args, "--out", str(out), *extra])
    assert result.exit_code == 0, result.output
    if "--json" not in extra:
        return {"stdout": result.stdout}
    report: dict[str, Any] = json.loads(result.stdout)
    return report


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_end_to_end_and_resume(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    report = _sweep(out, "--json")
    assert (report["runs"], report["skipped"], report["failed"]) == (8, 0, 0)
    assert report["summary_csv"] == str(out / "summary.csv")
    rows = _csv_rows(out / "summary.csv")
    points = {(r["dropout"], r["controller"], r["seed"]) for r in rows}
    assert points == {
        (d, c, s) for d in ("0.0", "0.2") for c in ("dmpc", "backstepping") for s in ("0", "1")
    }
    for column in ("formation_rms_m", "solve_ms.p50", "formation_rms_last5_m", "wall_time_s"):
        assert all(float(r[column]) >= 0.0 for r in rows)
    # Each run's recording holds the configuration of its grid point.
    for r in rows:
        config_json = read_recording(r["mcap"]).config_json
        assert config_json is not None
        config = cfg.from_json(config_json, source="mcap")
        assert config.faults.plan.loss_p == float(r["dropout"])
        assert (config.controller.kind, config.seed) == (r["controller"], int(r["seed"]))
    summary = json.loads((out / "summary.json").read_text())
    assert [s["run"] for s in summary] == [r["run"] for r in rows]
    assert summary[0]["settling_time_s"] is None or summary[0]["settling_time_s"] >= 0
    assert len(json.loads((out / "sweep.json").read_text())["runs"]) == 8
    assert report["plots"] and all(Path(p).read_bytes()[:4] == b"\x89PNG" for p in report["plots"])
    assert str(out / "plots" / "formation_rms_last5_m_vs_dropout.png") in report["plots"]

    # Resume: one record deleted, one from another configuration: only those two run again.
    records = sorted((out / "runs").glob("*.json"))
    redone, changed = records[0], records[1]
    redone.unlink()
    stale = json.loads(changed.read_text()) | {"config_sha256": "0" * 64}
    changed.write_text(json.dumps(stale))
    (out / "summary.csv").unlink()
    (out / "summary.json").unlink()
    again = _sweep(out, "--json")
    assert (again["runs"], again["skipped"], again["failed"]) == (8, 6, 0)
    assert redone.is_file()
    assert json.loads(changed.read_text())["config_sha256"] != "0" * 64
    assert len(_csv_rows(out / "summary.csv")) == 8

    # Nothing left to do: the table of means per grid point.
    table = _sweep(out)["stdout"]
    assert "8 runs (8 skipped, 0 failed)" in " ".join(table.split())
    assert "backstepping" in table and "RMS m" in table
