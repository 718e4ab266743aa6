"""The ``swarm`` command line through typer's CliRunner (issue 2, item 6)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from conftest import sim_json, strict_json_loads
from mcap.reader import make_reader
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.recording import foxglove

runner = CliRunner()

SUMMARY_KEYS = {
    "degraded",
    "controller_errors",
    "scenario",
    "controller",
    "agents",
    "steps",
    "seed",
    "dt",
    "mcap",
    "wall_time_s",
    "steps_per_s",
    "startup_s",
    "metrics",
    "messages",
    "complete",
    "lost_agents",
    "events",
    "status",
    "warnings",
    "exit",
    "rejections",
    "conflicts",
    "seq_jumps",
    "commands",
}
"""Every key of the run summary (swarm/results/summary.py); the sim leaves these null:"""
SIM_NULLS = {"steps_per_s", "startup_s", "complete", "events", "status", "exit"}
METRIC_KEYS = {
    "formation_rms_m",
    "formation_rms_last5_m",
    "formation_final_m",
    "leader_tracking_rms_m",
    "settling_time_s",
    "iae_m_s",
    "control_tv",
    "control_effort",
    "min_separation_m",
    "min_separation_pair",
    "min_separation_t_s",
    "solve_ms",
}


def test_sim_json_summary_has_the_documented_shape(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    summary = sim_json("--steps", "30", "--out", str(out))
    assert set(summary) == SUMMARY_KEYS
    assert set(summary["metrics"]) == METRIC_KEYS
    assert set(summary["metrics"]["solve_ms"]) == {"p50", "p99", "max"}
    assert set(summary["messages"]) == {"published", "recorded", "lost", "duplicated"}
    assert {k for k, v in summary.items() if v is None} == SIM_NULLS
    assert summary["degraded"] is False and summary["controller_errors"] == []
    assert summary["messages"]["lost"] is None and summary["messages"]["duplicated"] is None
    assert summary["lost_agents"] == [] and summary["warnings"] == []
    # nothing on the in-memory bus is refused (docs/admission.md)
    assert (summary["rejections"], summary["conflicts"], summary["seq_jumps"]) == ([], [], 0)
    assert summary["commands"] == []  # lockstep: every command for its step, none missing
    assert summary["scenario"] == "paper-straight"
    assert summary["controller"] == "dmpc"
    assert (summary["agents"], summary["steps"], summary["dt"]) == (4, 30, 0.1)
    assert summary["mcap"] == str(out)
    assert summary["messages"]["published"] == summary["messages"]["recorded"] > 0


def test_one_uav_min_separation_is_null_in_strict_json(tmp_path: Path) -> None:
    # One UAV has no pair: its min separation is not finite, which strict JSON cannot hold
    # (sim_json parses with a json.loads that rejects Infinity and NaN).
    summary = sim_json("--agents", "1", "--steps", "5", "-o", str(tmp_path / "one.mcap"))
    assert summary["agents"] == 1
    assert summary["metrics"]["min_separation_m"] is None
    assert summary["metrics"]["formation_rms_m"] == 0.0
    with pytest.raises(AssertionError, match="Infinity is not JSON"):
        strict_json_loads('{"min_separation_m": Infinity}')


def test_the_recording_holds_every_channel_message_and_the_configuration(tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    summary = sim_json("paper-turn", "-c", "qp", "--steps", "20", "--out", str(out))
    with open(out, "rb") as f:
        reader = make_reader(f)
        stats = reader.get_summary()
        assert stats is not None and stats.statistics is not None
        # Every published message, plus the Foxglove channels derived from each truth (21);
        # a fault-free flight has no events, so no log lines.
        truths = 21
        derived = truths * len(foxglove.TRUTH_TOPICS)
        assert stats.statistics.message_count == summary["messages"]["recorded"] + derived
        topics = {channel.topic for channel in stats.channels.values()}
        expected = {"swarm/sim/world/clock", "swarm/sim/world/truth", *foxglove.TRUTH_TOPICS}
        for i in range(1, 5):
            expected |= {f"swarm/sim/agent/{i}/{kind}" for kind in ("sensors", "cmd", "telemetry")}
        assert topics == expected
        assert all(
            stats.schemas[c.schema_id].encoding == "jsonschema" for c in stats.channels.values()
        )
        ours = sum(1 for _s, c, _m in reader.iter_messages() if c.topic.startswith("swarm/"))
        assert ours == summary["messages"]["published"]
        attachments = list(reader.iter_attachments())
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    config = cfg.from_json(
        next(a.data for a in attachments if a.name == "config.json"), source="mcap"
    )
    assert config.name == "paper-turn"
    assert config.controller.kind == "qp"
    assert config.time.steps == 20
    assert metadata["run"]["scenario"] == "paper-turn"
    assert metadata["run_end"]["status"] == "ok"


def _deterministic_part(summary: dict[str, Any]) -> dict[str, Any]:
    summary = dict(summary)
    summary.pop("wall_time_s")
    summary.pop("mcap")
    summary["metrics"] = {k: v for k, v in summary["metrics"].items() if k != "solve_ms"}
    return summary


@pytest.mark.parametrize("controller", ["dmpc", "backstepping"])
def test_same_seed_same_output(tmp_path: Path, controller: str) -> None:
    a = sim_json("-c", controller, "--steps", "40", "--seed", "7", "-o", str(tmp_path / "a.mcap"))
    b = sim_json("-c", controller, "--steps", "40", "--seed", "7", "-o", str(tmp_path / "b.mcap"))
    assert _deterministic_part(a) == _deterministic_part(b)


def test_generated_formation_from_the_command_line(tmp_path: Path) -> None:
    summary = sim_json("--agents", "9", "--steps", "10", "-o", str(tmp_path / "g.mcap"))
    assert summary["agents"] == 9
    assert summary["scenario"] == "generated-9"


def test_table_output_names_the_metrics(tmp_path: Path) -> None:
    result = runner.invoke(app, ["sim", "--steps", "5", "-o", str(tmp_path / "t.mcap")])
    assert result.exit_code == 0, result.output
    assert "formation error RMS" in result.stdout
    assert "settling time" in result.stdout


def test_bad_scenario_file_is_refused_naming_file_and_field(tmp_path: Path) -> None:
    text = cfg.builtin_scenario_dir().joinpath("paper-straight.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("ts_s = 0.1", "ts_s = -0.1"))
    out = tmp_path / "never.mcap"
    result = runner.invoke(app, ["sim", str(bad), "-o", str(out)])
    assert result.exit_code == 2
    assert "bad.toml" in result.output
    assert "time.ts_s" in result.output
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["sim", "no-such-scenario"], "no-such-scenario"),
        (["sim", "-c", "pid"], "controller.kind"),
        (["sim", "--steps", "0"], "time.steps"),
        (["sim", "--agents", "0"], "agents"),
    ],
)
def test_bad_options_exit_2_with_a_clear_message(args: list[str], fragment: str) -> None:
    result = runner.invoke(app, args)
    assert result.exit_code == 2, result.output
    assert fragment in result.output


def test_scenarios_lists_the_builtins() -> None:
    result = runner.invoke(app, ["scenarios"])
    assert result.exit_code == 0
    for name in cfg.builtin_scenarios():
        assert name in result.stdout


def test_validate_prints_the_resolved_configuration() -> None:
    result = runner.invoke(app, ["validate", "paper-8", "--seed", "3"])
    assert result.exit_code == 0, result.output
    resolved = json.loads(result.stdout)
    assert resolved["seed"] == 3
    assert len(resolved["formation"]["offsets_m"]) == 8


def test_set_assigns_any_scenario_field() -> None:
    result = runner.invoke(
        app,
        [
            "validate",
            "paper-8",
            "--set",
            "controller.dmpc.horizon=10",
            "--set",
            'estimator.method="polynomial"',
            "--latency",
            "0.2",
            "--set",
            "faults.vision.latency_s=0.3",  # applied last: wins over the shorthand
        ],
    )
    assert result.exit_code == 0, result.output
    resolved = json.loads(result.stdout)
    assert resolved["controller"]["dmpc"]["horizon"] == 10
    assert resolved["estimator"]["method"] == "polynomial"
    assert resolved["faults"]["vision"]["latency_s"] == 0.3


@pytest.mark.parametrize(
    ("assignment", "message"),
    [
        ("controller.dmpc.horizn=10", "controller.dmpc.horizn: unknown field; did you mean"),
        ("controller.dmpc.gain_change_weight=-1", "gain_change_weight: must be >= 0"),
        ('estimator.method="magic"', "estimator.method"),
        ("no-equals-sign", "--set: expected KEY=VALUE"),
    ],
)
def test_bad_set_is_refused_naming_the_field(assignment: str, message: str) -> None:
    result = runner.invoke(app, ["sim", "paper-8", "--set", assignment])
    assert result.exit_code == 2
    assert message in " ".join(result.output.split()), result.output


def test_outputs_never_overwrite_and_say_what_differs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    sim = ["sim", "paper-straight", "--steps", "3", "--json"]
    first = json.loads(runner.invoke(app, sim).stdout)["mcap"]
    again = json.loads(runner.invoke(app, sim).stdout)["mcap"]
    faulted = json.loads(runner.invoke(app, [*sim, "--dropout", "0.3"]).stdout)["mcap"]
    assert Path(first).name == "paper-straight-dmpc-seed0-steps=3.mcap"
    assert Path(again).name == "paper-straight-dmpc-seed0-steps=3-2.mcap"
    assert "loss_p=0.3" in Path(faulted).name
    assert len({first, again, faulted}) == 3 and all(Path(p).is_file() for p in (first, again))
    before = Path(first).read_bytes()
    refused = runner.invoke(app, [*sim, "--out", first])
    assert refused.exit_code == 2 and "--force" in refused.output
    assert Path(first).read_bytes() == before
    forced = runner.invoke(app, [*sim, "--out", first, "--force"])
    assert forced.exit_code == 0, forced.output


def test_help_lists_every_command_in_the_documented_order() -> None:
    """cli.py composes the app from swarm/cli/ (docs/architecture.md, "Layers"): the listing
    is the order of registration, and it stays the one users knew."""
    order = [
        *("sim", "scenarios", "controllers", "validate", "world", "agent", "record", "router"),
        *("run", "sweep", "reproduce", "plot", "analyze", "compare", "export"),
        *("controller", "log", "certs"),  # the groups, after the commands, as registered
    ]
    result = CliRunner().invoke(app, ["--help"], terminal_width=120)
    assert result.exit_code == 0, result.output
    listed = [
        line.split()[1]
        for line in result.output.splitlines()
        if line.startswith("│ ") and len(line.split()) > 2 and line.split()[1] in order
    ]
    assert listed == order
