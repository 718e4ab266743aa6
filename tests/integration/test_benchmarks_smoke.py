"""Smoke test of the benchmarks: each main runs in its quick mode and emits sane JSON.

Not a performance test (no timing is asserted); it checks that the benchmarks run, that their
JSON has the keys the reports rely on with finite numbers, and that the recorded problem
instances come from the same closed loop as ``swarm sim``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

# benchmarks/ is not an installed package; pytest's pythonpath (pyproject) puts the repository
# root on sys.path.
from benchmarks import __main__ as run_all
from benchmarks import (
    bench_aco_gap,
    bench_analysis,
    bench_dmpc_search,
    bench_faults,
    bench_ingress,
    bench_solve,
    bench_transport,
    bench_world,
)
from benchmarks.problems import fly, record, scenario_for
from swarm.run.sim import run_sim


def _numbers(obj: Any, path: str = "$") -> list[tuple[str, float]]:
    """Every number in a JSON value, with its path (booleans are not numbers here)."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return []
    if isinstance(obj, int | float):
        return [(path, float(obj))]
    if isinstance(obj, dict):
        return [n for k, v in obj.items() for n in _numbers(v, f"{path}.{k}")]
    if isinstance(obj, list):
        return [n for i, v in enumerate(obj) for n in _numbers(v, f"{path}[{i}]")]
    raise TypeError(f"{path}: unexpected {type(obj).__name__}")


def _run_json(main: Callable[[list[str] | None], None], argv: list[str], capsys: Any) -> Any:
    capsys.readouterr()
    main([*argv, "--json"])
    out = json.loads(capsys.readouterr().out)
    bad = [(p, v) for p, v in _numbers(out) if not math.isfinite(v)]
    assert not bad, bad
    return out


def test_fly_is_the_loop_of_run_sim(tmp_path: Path) -> None:
    scenario = scenario_for("paper-straight", controller="dmpc", steps=8)
    states = fly(scenario)
    assert np.array_equal(states, run_sim(scenario, out=tmp_path / "run.mcap").states)


def test_record_keeps_every_problem_and_samples_deterministically() -> None:
    every = record(["paper-straight"], steps=5)
    assert [(r.step, r.agent) for r in every] == [(k, i) for k in range(5) for i in range(1, 5)]
    few = record(["paper-straight"], steps=5, max_per_scenario=7)
    again = record(["paper-straight"], steps=5, max_per_scenario=7)
    assert [(r.step, r.agent) for r in few] == [(r.step, r.agent) for r in again]
    assert len(few) == 7
    keys = [(r.step, r.agent) for r in few]
    assert keys == sorted(keys)


def test_bench_world_quick(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(bench_world.main, ["--reps", "10", "--warmup", "2"], capsys)
    assert {"benchmark", "results"} <= out.keys()
    assert all({"n", "p50_ms", "p99_ms", "max_ms"} <= row.keys() for row in out["results"])


def test_bench_solve_quick(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(bench_solve.main, ["--quick"], capsys)
    assert {"solve", "solve_by_scenario", "agent_step", "targets", "checks"} <= out.keys()
    assert set(out["solve"]) == set(bench_solve.CONTROLLERS)
    for stats in out["solve"].values():
        assert stats["n"] == out["problems"] > 0
        assert 0.0 < stats["p50_ms"] <= stats["p99_ms"] <= stats["max_ms"]
    # The fresh DMPC controllers replay the recorded closed loop exactly.
    assert out["dmpc_replay_identical"] == out["problems"]
    rows = {(r["scenario"], r["controller"]) for r in out["agent_step"]}
    assert rows == {(s, c) for s in bench_solve.SIM_SCENARIOS for c in bench_solve.CONTROLLERS}
    assert all(isinstance(v, bool) for v in out["checks"].values())


def test_bench_aco_gap_quick(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(bench_aco_gap.main, ["--quick", "--grid", "20", "--starts", "2"], capsys)
    assert {"gap", "qp", "reference", "model_mismatch", "checks", "note"} <= out.keys()
    assert out["instances"] > 0
    assert out["aco_cost_reproduced"] == out["instances"]
    for key in ("closed_loop", "cold", "fixed_gains"):
        gap = out["gap"][key]
        assert {"within_5pct", "median", "p90", "max", "beat_reference"} <= gap.keys()
        assert 0.0 <= gap["within_5pct"] <= 1.0
    for key in ("closed_loop", "cold", "reference_gains", "fixed_gains"):
        ratio = out["qp"][key]
        assert {"median", "p90", "below_qp", "below_qp_feasible"} <= ratio.keys()
        # Below the QP optimum only by leaving the QP's feasible set.
        assert ratio["below_qp_feasible"] == 0


def test_the_runner_plans_every_benchmark() -> None:
    """``python -m benchmarks`` runs every ``bench_*`` module of benchmarks/, each once."""
    planned = [name for name, _main, _argv in run_all._plan(quick=True)]
    modules = sorted(p.stem for p in Path(run_all.__file__).parent.glob("bench_*.py"))
    # Run on their own: bench_recorder_kill and bench_interrupts are trials (minutes of
    # signals); bench_api_overhead needs a checkout of the code before the controller API.
    alone = {"bench_recorder_kill", "bench_interrupts", "bench_api_overhead"}
    assert sorted(planned) == [m for m in modules if m not in alone]
    assert len(set(planned)) == len(planned)


def test_the_runner_refuses_an_unknown_benchmark(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        run_all.main(["--only", "bench_nothing"])
    assert exit_info.value.code == 2
    assert "bench_nothing" in capsys.readouterr().err


@pytest.mark.integration
def test_runner_quick_json_of_the_process_benchmarks(capsys: pytest.CaptureFixture[str]) -> None:
    """``python -m benchmarks --quick --json --only runtime faults``: one object holding the
    runtime's and the faults' short runs, checked here (each other benchmark has its own quick
    test above, and ``test_the_runner_plans_every_benchmark`` checks that all are planned)."""
    out = _run_json(run_all.main, ["--quick", "--only", "runtime", "bench_faults"], capsys)
    names = [b["benchmark"] for b in out["benchmarks"]]
    assert names == ["runtime", "faults"]
    by_name = {b["benchmark"]: b for b in out["benchmarks"]}
    _check_runtime_quick(by_name["runtime"])
    _check_faults_quick(by_name["faults"])


def _check_runtime_quick(out: dict[str, Any]) -> None:
    # Real processes over zenoh; tiny sizes: N = 2 and 4, one agent per process.
    assert {"runs", "breakdown", "realtime", "targets", "checks"} <= out.keys()
    configs = [(r["config"], r["controller"]) for r in out["runs"]]
    assert configs == [(c, k) for c in ("N=2", "N=4") for k in ("dmpc", "none")]
    for r in out["runs"]:
        assert r["exit_code"] == 0
        assert r["steps"] == 10
        assert r["steps_per_s"] > 0 and r["startup_s"] > 0
        assert r["messages"]["recorded"] > 0
    assert [b["config"] for b in out["breakdown"]] == ["N=2", "N=4"]
    assert all(b["step_ms"] > 0 and b["floor_step_ms"] > 0 for b in out["breakdown"])
    assert out["realtime"]["periods"] == 4
    assert all(isinstance(v, bool) for v in out["checks"].values())


def test_bench_analysis_quick(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = _run_json(
        bench_analysis.main,
        ["--quick", "--agents", "4", "--steps", "40", "--reps", "1", "--cache", str(tmp_path)],
        capsys,
    )
    assert out["agents"] == 4 and out["steps"] == 40
    assert out["messages"] > 4 * 40 and math.isfinite(out["seconds"]) and out["seconds"] > 0
    assert out["warnings"] == []  # a complete recording


@pytest.mark.integration
def test_bench_transport_quick(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(bench_transport.main, ["--agents", "2", "--steps", "50"], capsys)
    assert out["agents"] == 2 and out["steps"] == 50
    assert math.isfinite(out["steps_per_s"]) and out["steps_per_s"] > 0


def _check_faults_quick(out: dict[str, Any]) -> None:
    assert (out["seeds"], out["steps"]) == (2, bench_faults.QUICK_STEPS)
    assert [r["config"] for r in out["robustness"]] == list(bench_faults.QUICK_CONFIGS)
    for row in out["robustness"]:
        assert len(row["fault_free_m"]["values"]) == len(row["faulted_m"]["values"]) == 2
        assert row["faulted_m"]["min"] <= row["faulted_m"]["median"] <= row["faulted_m"]["max"]
    paper, smooth = out["causes"]
    # the move suppression is what makes the leader's input predictable (docs/faults.md)
    assert smooth["follower_gain_step"] < paper["follower_gain_step"]
    leader = out["plans"][0]
    # a plan's next input is a worse guess than the input applied now (agents/input_record.py)
    assert leader["agent"] == 1
    ahead, change = leader["plan_ahead_error_mps2"], leader["applied_change_mps2"]
    assert all(a > c for a, c in zip(ahead, change, strict=True)), (ahead, change)


def test_bench_dmpc_search_quick(capsys: pytest.CaptureFixture[str]) -> None:
    out = _run_json(bench_dmpc_search.main, ["--quick"], capsys)
    rows = {(r["scenario"], r["variant"]): r for r in out["results"]}
    variants = [name for name, _fields in bench_dmpc_search.VARIANTS]
    assert set(rows) == {(s, v) for s in bench_dmpc_search.SCENARIOS for v in variants}
    for (_scenario, variant), r in rows.items():
        assert 0.0 < r["p50_ms"] <= r["p95_ms"]
        assert r["formation_rms_last5_m"] >= 0.0
        # Only the gain search chooses gains.
        assert (r["k1_tv_mean"] is None) == variant.startswith("inputs")


def test_bench_ingress_quick(capsys: pytest.CaptureFixture[str]) -> None:
    """The world's and the recorder's cost per undecodable payload, timed in a fresh
    interpreter of this tree: finite and positive for both receivers."""
    out = _run_json(bench_ingress.main, ["--payloads", "200", "--reps", "1"], capsys)
    assert out["payloads"] == 200
    rows = {(r["receiver"], r["tree"]): r for r in out["rows"]}
    assert set(rows) == {("world", "this"), ("recorder", "this")}
    for row in rows.values():
        assert row["unit"] == "us"
        assert math.isfinite(row["per_payload"]) and row["per_payload"] > 0
