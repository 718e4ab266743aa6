"""Your own controller over real processes and real zenoh (docs/controllers.md): a plugin by
file path, by module path and by entry point flies in `swarm sim` and `swarm run`, recording
the same truth bit for bit (with and without faults); a failing one is refused before any
process starts (exit 2), or, failing mid-run, is recorded with its traceback, held, and ends
the run "degraded" (exit 3) naming the agent and the exception."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest
from conftest import truth_hash
from typer.testing import CliRunner

from cli import app
from swarm.core.messages import Event, Telemetry
from swarm.recording.writer import read_recording

ROOT = Path(__file__).resolve().parents[2]
STEPS = "30"
FAULTS = ("--dropout", "0.3", "--latency", "0.2")


def _fly(mode: str, out: Path, *args: str) -> dict[str, Any]:
    """`swarm MODE paper-straight ARGS --json` through the typer app in process, from the
    repository root (relative plugin paths): its summary, exit code and stderr. A `swarm run`
    started so still starts its world, recorder and agents as real processes talking over
    zenoh; only the launcher's own start-up is saved (its processes are not what these tests
    are about, tests/README.md "Suite time")."""
    argv = [mode, "paper-straight", "--steps", STEPS, *args, "--out", str(out), "--json"]
    done = CliRunner().invoke(app, argv)
    assert done.exit_code in (0, 3), done.output
    summary: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    summary["returncode"] = done.exit_code
    summary["stderr"] = done.stderr
    return summary


@pytest.fixture(autouse=True)
def at_root(monkeypatch: pytest.MonkeyPatch) -> None:
    """The test's working directory is the repository root (relative plugin paths)."""
    monkeypatch.chdir(ROOT)


@pytest.mark.parametrize("faults", [FAULTS], ids=["faults"])
def test_a_file_plugin_flies_the_same_in_sim_and_run(
    tmp_path: Path, faults: tuple[str, ...]
) -> None:
    # Fault-free: the entry-point plugin's test below; here the file path, loaded by every
    # agent process, under faults.
    kind = ("--controller", "examples/formation_pd.py:PLUGIN", "--seed", "2", *faults)
    sim = _fly("sim", tmp_path / "sim.mcap", *kind)
    run = _fly("run", tmp_path / "run.mcap", *kind)
    assert sim["returncode"] == run["returncode"] == 0
    assert truth_hash(tmp_path / "sim.mcap") == truth_hash(tmp_path / "run.mcap")
    telemetry = [m for _k, _t, m in read_recording(tmp_path / "run.mcap").messages
                 if isinstance(m, Telemetry)]  # fmt: skip
    assert telemetry and all(m.controller == "formation-pd" for m in telemetry)
    stepped = [m for m in telemetry if m.neighbours_seen]  # the others had no one to follow
    assert stepped and all(set(m.values) == {"position_error_m"} for m in stepped)


def _install_entry_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str, value: str
) -> None:
    """This process and every process it starts see an installed distribution registering
    ``name`` under ``uav_swarm_sil.controllers`` (what `pip install` leaves in
    site-packages): on sys.path here, on PYTHONPATH for the children."""
    site = tmp_path / "site"
    info = site / "swarm_test_plugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: swarm-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[uav_swarm_sil.controllers]\n{name} = {value}\n")
    monkeypatch.syspath_prepend(str(site))
    paths = [str(site), str(ROOT), os.environ.get("PYTHONPATH", "")]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(paths))


def test_an_entry_point_plugin_flies_the_same_in_sim_and_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_entry_point(tmp_path, monkeypatch, "pd-test", "examples.formation_pd:PLUGIN")
    listed = CliRunner().invoke(app, ["controllers", "--json"])
    assert listed.exit_code == 0, listed.output
    rows = {r["name"]: r for r in json.loads(listed.stdout)}
    assert (
        rows["pd-test"]["origin"] == "entry point examples.formation_pd:PLUGIN (swarm-test-plugin)"
    )
    assert [p["name"] for p in rows["pd-test"]["parameters"]] == ["kp_per_s2", "kd_per_s"]
    args = ("--controller", "pd-test", "--set", "controller.params.kd_per_s=1.5")
    sim = _fly("sim", tmp_path / "sim.mcap", *args)
    run = _fly("run", tmp_path / "run.mcap", *args)
    assert sim["returncode"] == run["returncode"] == 0
    assert truth_hash(tmp_path / "sim.mcap") == truth_hash(tmp_path / "run.mcap")


def test_a_controller_that_raises_mid_run_degrades_the_run(tmp_path: Path) -> None:
    args = ("--controller", "tests.helpers.plugins:RAISES", "--set", "controller.params.at_step=10")
    sim = _fly("sim", tmp_path / "sim.mcap", *args)
    run = _fly("run", tmp_path / "run.mcap", *args)
    for summary in (sim, run):
        assert summary["returncode"] == 3
        assert summary["degraded"] is True
        assert summary["controller_errors"] == [
            {
                "agent": 2,
                "first_step": 10,
                "periods": int(STEPS) - 10,
                "error": "ZeroDivisionError: the plugin divided by zero",
            }
        ]
    assert truth_hash(tmp_path / "sim.mcap") == truth_hash(tmp_path / "run.mcap")
    shown = CliRunner().invoke(  # what the user is told without --json
        app, ["sim", "paper-straight", "--steps", STEPS, *args, "--out", str(tmp_path / "h")]
    )
    assert shown.exit_code == 3, shown.output
    assert "degraded: agent 2: controller failed from step 10 (20 periods held the last " in (
        " ".join(shown.stderr.split())
    )
    assert "ZeroDivisionError: the plugin divided by zero" in shown.stderr
    events = [m for _k, _t, m in read_recording(tmp_path / "run.mcap").messages
              if isinstance(m, Event) and m.kind == "controller_error"]  # fmt: skip
    assert len(events) == int(STEPS) - 10
    assert "Traceback" in events[0].detail and "plugins.py" in events[0].detail


def test_a_non_finite_input_by_entry_point_is_refused_the_same_way(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _install_entry_point(tmp_path, monkeypatch, "nan-test", "tests.helpers.plugins:NAN")
    run = _fly("run", tmp_path / "run.mcap", "--controller", "nan-test")
    assert run["returncode"] == 3
    assert run["controller_errors"][0]["agent"] == 2
    assert "non-finite input u_mps2" in run["controller_errors"][0]["error"]


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("no_such_module_xyz:PLUGIN", "module 'no_such_module_xyz' failed to import"),
        ("tests.helpers.plugins:MISSING", "has no attribute 'MISSING'"),
        ("tests.helpers.plugins:NOT_A_PLUGIN", "not an agents.api.ControllerPlugin"),
        ("tests.helpers.plugins:REQUIRED", "controller.params.gain: required parameter"),
    ],
)
def test_a_bad_plugin_fails_before_any_process_starts(
    tmp_path: Path, kind: str, message: str
) -> None:
    """Through the typer app in process (the claim is the command's check, made before the
    launcher starts anything; a process per case paid a start-up for nothing, tests/README.md
    "Suite time"): exit 2, the reason and the scenario named, no recording."""
    out = tmp_path / "run.mcap"
    argv = ["run", "paper-straight", "--controller", kind, "--out", str(out)]
    done = CliRunner().invoke(app, argv)
    assert done.exit_code == 2, done.output
    assert message in done.stderr and "paper-straight:" in done.stderr
    assert not out.exists()


def test_a_plugin_slower_than_the_period_is_measured_in_realtime(tmp_path: Path) -> None:
    """A file plugin in realtime whose agent 2 takes 0.15 s a period (the period: 0.05 s at
    speed 2): its solve times are in its telemetry, and the world's count of its late and
    missing commands is in the summary and `swarm analyze` (docs/protocol.md, "A late,
    missing or bad command"); the run is not degraded by it."""
    out = tmp_path / "rt.mcap"
    run = _fly("run", out, "--controller", "tests/helpers/plugins.py:SLOW",
               "--time", "realtime", "--speed", "2")  # fmt: skip
    assert run["returncode"] == 0, run["stderr"]
    telemetry = [m for _k, _t, m in read_recording(out).messages if isinstance(m, Telemetry)]
    assert telemetry and all("calls" in m.values for m in telemetry)
    slow = [m.solve_ms for m in telemetry if m.agent == 2]
    assert slow and min(slow) >= 150.0
    timing = {c["agent"]: c for c in run["commands"]}
    assert 2 in timing, run["commands"]
    # one period in three gets a command at most: the rest of its steps are late or missing
    assert timing[2]["late"] + timing[2]["missing"] >= int(STEPS) // 2, timing
    analysed = json.loads(CliRunner().invoke(app, ["analyze", str(out), "--json"]).stdout)
    by_uav = {a["uav"]: a for a in analysed["per_agent"]}
    assert (by_uav[2]["commands_late"], by_uav[2]["commands_missing"]) == (
        timing[2]["late"],
        timing[2]["missing"],
    )
