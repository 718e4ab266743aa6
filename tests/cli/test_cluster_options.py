"""``swarm sweep --cluster``, without a cluster: the address is parsed, bad input is refused
before anything is written, a missing Dask names the extra, and a run is recorded once (its
partial recording renamed, an earlier attempt's record reused). The real scheduler and workers
are in tests/integration/test_sweep_cluster.py."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from typing import Any

import pytest
from conftest import scenario as built_in_scenario
from typer.testing import CliRunner

from cli import app
from swarm.run import cluster as cl
from swarm.run import sweep as sw

runner = CliRunner()
SOURCE = "paper-straight"


def _sweep_args(out: Path, *extra: str) -> list[str]:
    return ["sweep", SOURCE, "--grid", "dropout=0,0.2", "--steps", "5", "--out", str(out), *extra]


def _one_line(text: str) -> str:
    return " ".join(text.split())  # undo rich's line wrapping


@pytest.mark.parametrize(
    ("text", "want"),
    [
        ("local:2", cl.ClusterAddress(local_workers=2)),
        (" local:16 ", cl.ClusterAddress(local_workers=16)),
        ("tcp://127.0.0.1:8786", cl.ClusterAddress(scheduler="tcp://127.0.0.1:8786")),
        ("tls://sched.example:8786", cl.ClusterAddress(scheduler="tls://sched.example:8786")),
    ],
)
def test_cluster_addresses_are_parsed(text: str, want: cl.ClusterAddress) -> None:
    assert cl.parse_cluster(text) == want


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("local:0", "K >= 1"),
        ("local:", "K >= 1"),
        ("local:two", "K >= 1"),
        ("127.0.0.1:8786", "tcp://host:port"),
        ("", "tcp://host:port"),
    ],
)
def test_bad_cluster_addresses_are_refused_with_exit_2(
    tmp_path: Path, text: str, fragment: str
) -> None:
    with pytest.raises(cl.ClusterError) as info:
        cl.parse_cluster(text)
    assert fragment in str(info.value)
    out = tmp_path / "sweep"
    result = runner.invoke(app, _sweep_args(out, "--cluster", text))
    assert result.exit_code == 2, result.output
    assert fragment in _one_line(result.output)
    assert not out.exists()


def test_jobs_and_cluster_together_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    result = runner.invoke(app, _sweep_args(out, "--cluster", "local:2", "--jobs", "2"))
    assert result.exit_code == 2, result.output
    assert "--jobs and --cluster" in _one_line(result.output)
    assert not out.exists()


def test_without_dask_the_cluster_option_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = importlib.util.find_spec

    def find_spec(name: str, *args: Any, **kwargs: Any) -> Any:
        return None if name == "distributed" else real(name, *args, **kwargs)

    monkeypatch.setattr(importlib.util, "find_spec", find_spec)
    for name in ("dask", "distributed"):  # an import of either now raises ImportError
        monkeypatch.setitem(sys.modules, name, None)
    out = tmp_path / "sweep"
    result = runner.invoke(app, _sweep_args(out, "--cluster", "local:2"))
    assert result.exit_code == 2, result.output
    assert "pip install 'uav-swarm-sil[cluster]'" in _one_line(result.output)
    assert not out.exists()
    # The local path does not import it.
    assert runner.invoke(app, _sweep_args(out, "--jobs", "1")).exit_code == 0


def _plan(out: Path) -> sw.SweepPlan:
    axes = sw.parse_grid(["dropout=0,0.2"])
    return sw.plan_sweep(
        built_in_scenario(SOURCE, steps=5), axes, seeds=1, out_dir=out, source=SOURCE
    )


def test_a_run_records_under_a_partial_name_then_renames(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    spec = plan.runs[0]
    part = sw.partial_path(spec)
    assert part.parent == spec.mcap.parent and part.name.startswith(f".{spec.mcap.name}.")
    assert not part.name.endswith(".mcap")  # a glob for recordings never finds one
    record = sw.execute_run(spec)
    assert record["status"] == "ok"
    assert sorted(p.name for p in plan.runs_dir.iterdir()) == [spec.record.name, spec.mcap.name]
    assert record["summary"]["mcap"] == str(spec.mcap)
    assert json.loads(spec.record.read_text())["summary"]["mcap"] == str(spec.mcap)


def test_the_sweep_removes_what_a_killed_attempt_left(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    plan.runs_dir.mkdir(parents=True)
    left = plan.runs[1].mcap.with_name(f".{plan.runs[1].mcap.name}.otherhost-123.part")
    left.write_bytes(b"half a recording")
    outcome = sw.run_sweep(plan, jobs=1)
    assert outcome.failed == 0
    assert not left.exists()
    assert sorted(p.name for p in plan.runs_dir.glob("*.mcap")) == sorted(
        s.mcap.name for s in plan.runs
    )


def test_a_retried_task_returns_the_record_its_first_attempt_wrote(tmp_path: Path) -> None:
    plan = _plan(tmp_path)
    spec = cl.absolute(plan.runs[0])
    first = cl.run_on_worker(spec)
    assert first["status"] == "ok"
    written = spec.mcap.stat().st_mtime_ns, spec.record.stat().st_mtime_ns
    again = cl.run_on_worker(spec)
    assert again == json.loads(spec.record.read_text())
    assert again["summary"] == first["summary"]
    assert (spec.mcap.stat().st_mtime_ns, spec.record.stat().st_mtime_ns) == written
