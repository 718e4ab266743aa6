"""A rogue process attacks open (``--no-secure --no-pin-sessions``) lockstep and realtime runs
from outside (issue 13, docs/admission.md): the receivers' own checks, with nothing in front.

The injector, tests/helpers/rogue.py, imports zenoh, json and the standard library only; it is
started as its own process with the run's endpoint and stopped by its PID.
"""

from __future__ import annotations

import ast
import math
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest
from conftest import scenario, strict_json_loads, truth_hash

from swarm.core import keys
from swarm.results.strict_json import dumps
from swarm.run.launcher import Child, RunOptions, RunResult, run_distributed
from swarm.run.sim import SimResult, run_sim

pytestmark = pytest.mark.integration

ROGUE = Path(__file__).parents[1] / "helpers" / "rogue.py"
SINGLE = (
    "far_sensors",
    "far_command",
    "huge_input",
    "stale_huge_seq",
    "impostor_truth",
    "impostor_clock",
    "step_2_70",
    "huge_seq_event",
    "impostor_lost",
    "garbage",
)


def test_the_injector_imports_nothing_of_the_project() -> None:
    tree = ast.parse(ROGUE.read_text())
    roots = {
        (alias.name if isinstance(node, ast.Import) else node.module or "").split(".")[0]
        for node in ast.walk(tree)
        if isinstance(node, ast.Import | ast.ImportFrom)
        for alias in node.names
    }
    assert "zenoh" in roots
    assert roots - {"zenoh", "json", "__future__"} <= set(sys.stdlib_module_names)


def _attacked(
    out: Path,
    run_id: str,
    steps: int,
    args: list[str],
    *,
    realtime: bool = False,
    keep_logs: bool = False,
) -> tuple[RunResult, subprocess.CompletedProcess[str]]:
    rogue: list[subprocess.Popen[str]] = []

    def spawned(children: list[Child]) -> None:
        world = next(c for c in children if c.role == "world")
        endpoint = world.argv[world.argv.index("--listen") + 1]
        rogue.append(
            subprocess.Popen(
                [sys.executable, str(ROGUE), "--connect", endpoint, "--run", run_id, *args],
                stdout=subprocess.PIPE,
                text=True,
            )
        )

    s = scenario("paper-straight", steps=steps)
    try:
        result = run_distributed(
            s,
            out=out,
            options=replace(_open(run_id, realtime=realtime), keep_logs=keep_logs),
            on_spawned=spawned,
        )
    finally:
        for p in rogue:
            if p.poll() is None:
                p.terminate()
    (proc,) = rogue
    stdout, _ = proc.communicate(timeout=30)
    return result, subprocess.CompletedProcess(proc.args, proc.returncode, stdout, "")


def _open(run_id: str, *, realtime: bool) -> RunOptions:
    """An open run (``--no-secure``: the injector has no certificate) without pinned sessions
    (``--no-pin-sessions``: with them the world would admit nothing of the injector,
    test_pinned_sessions.py), so that what is tested is the receivers' own checks; realtime at
    2x speed (a period of 50 ms: a loaded machine rarely delays a command past it, and late
    commands, not the attack, would then set the error)."""
    if realtime:
        return RunOptions(
            run_id=run_id, secure=False, pin_sessions=False, time_mode="realtime", speed=2.0
        )
    return RunOptions(run_id=run_id, secure=False, pin_sessions=False)


def _rejected(result: RunResult) -> Callable[[str, str, str], int]:
    rows = {(r.receiver, r.key, r.reason): r.count for r in result.summary.rejections}
    return lambda receiver, key, reason: rows.get((receiver, key, reason), 0)


def test_single_forged_messages_change_nothing(tmp_path: Path) -> None:
    """Far-future steps, a huge seq, a huge input, impostor truth and clocks, a step of 2^70,
    forged events: every one rejected or set aside and counted; the trajectory is the
    unattacked run's bit for bit and the run ends ok."""
    # The rogue fires one attack a step, 20 ms apart (tests/helpers/rogue.py, SINGLE_GAP_S):
    # about 0.3 s from step 20, which must end well before the run does at a few hundred
    # steps a second (the recorder, done with its drain, would not see the last of them)
    steps = 200
    # the unattacked flight: swarm sim's, equal bit for bit to swarm run's (test_golden.py)
    clean = run_sim(scenario("paper-straight", steps=steps), out=tmp_path / "clean.mcap")
    assert clean.summary.metrics is not None
    run_id = "rogue1"
    attacks = [a for name in SINGLE for a in ("--attack", name)]
    result, rogue = _attacked(tmp_path / "a.mcap", run_id, steps, ["--at", "20", *attacks])
    assert sorted(rogue.stdout.split()[1::2][: len(SINGLE)]) == sorted(SINGLE), rogue.stdout
    summary = result.summary
    assert result.exit_code == 0, summary.exit
    assert summary.degraded is False and summary.conflicts == []
    assert summary.complete is True and summary.status == "ok" and summary.steps == steps
    assert truth_hash(tmp_path / "a.mcap") == truth_hash(tmp_path / "clean.mcap")
    rejected = _rejected(result)
    cmd, p = keys.command(run_id, 2), f"swarm/{run_id}"
    assert rejected("agent/2", keys.sensors(run_id, 2), "far_future") == 1
    assert rejected("world", cmd, "far_future") == 1
    assert rejected("world", cmd, "out_of_bounds") == 1
    assert rejected("world", cmd, "stale") == 1
    assert rejected("world", cmd, "undecodable") == 1
    assert rejected("recorder", f"{p}/world/clock", "undecodable") == 1  # the step of 2^70
    assert rejected("analysis", f"{p}/world/truth", "impostor") == 1
    assert rejected("analysis", f"{p}/world/clock", "impostor") == 1
    assert rejected("analysis", f"{p}/events", "impostor") == 1
    assert summary.lost_agents == []
    assert summary.messages.lost == 0 and summary.seq_jumps == 3  # the event and two commands
    assert strict_json_loads(dumps(summary))["rejections"]


def test_a_flood_of_random_bytes_is_counted_changes_nothing_and_holds_nothing_open(
    tmp_path: Path,
) -> None:
    """Distinct random payloads on agent 2's command key, 5,000 a second from step 5 until
    after the run has ended: rejected and counted by the world and the recorder; the flight is
    the unattacked one bit for bit; and the recorder's drain after the final clock ends on
    quiet from the run's own publishers - the flood does not hold it (and the world, which
    waits for it) open until the drain's limit of 60 s (the recorder's log would say so)."""
    steps, run_id = 60, "rogue4"
    run_sim(scenario("paper-straight", steps=steps), out=tmp_path / "clean.mcap")
    result, rogue = _attacked(
        tmp_path / "f.mcap", run_id, steps, ["--at", "5", "--attack", "flood"], keep_logs=True
    )
    assert "fired flood" in rogue.stdout
    summary = result.summary
    assert summary.exit is not None and summary.exit.logs is not None
    logs = Path(summary.exit.logs)
    try:
        assert result.exit_code == 0, summary.exit
        assert summary.complete is True and summary.steps == steps
        assert truth_hash(tmp_path / "f.mcap") == truth_hash(tmp_path / "clean.mcap")
        rejected = _rejected(result)
        cmd = keys.command(run_id, 2)
        assert rejected("world", cmd, "undecodable") > steps  # a flood, not a few messages
        assert rejected("recorder", cmd, "undecodable") > steps
        assert "the recorder is still running" not in (logs / "world.log").read_text()
        recorder_log = (logs / "recorder.log").read_text().splitlines()
        assert not [line for line in recorder_log if "ended at its limit" in line]
        # the first 10 rejections, then one line a second (not one per 100 rejections)
        logged = [line for line in recorder_log if "recorder rejected a payload" in line]
        assert len(logged) <= 10 + math.ceil(summary.wall_time_s) + 2
    finally:
        shutil.rmtree(logs, ignore_errors=True)


RECOVERY_STEPS = 200
"""The attacked flights that must recover: 1 s of attack (10 steps from step 20), then 17 s.

Which forgeries win the race with agent 2's real commands decides the disturbance, and the
saturated inputs make the flight after it differ for every pattern of wins. At 150 steps a
pattern of 9 wins in 10 (a CI run's) left a last-5-s error of 0.024-0.033 m against the
unattacked 0.014 m; with swarm sim and the forgeries injected for 71 patterns, every one had
settled at 200 steps (0.0067-0.0069 m against 0.0068 m)."""


@pytest.fixture(scope="module")
def unattacked(tmp_path_factory: pytest.TempPathFactory) -> SimResult:
    """swarm sim of paper-straight, RECOVERY_STEPS steps (in process): the unattacked flight
    read by test_an_impersonated_agent_is_a_conflict_and_the_flight_recovers and
    test_attacks_on_a_realtime_run_disable_no_agent_and_the_flight_recovers."""
    out = tmp_path_factory.mktemp("unattacked") / "clean.mcap"
    return run_sim(scenario("paper-straight", steps=RECOVERY_STEPS), out=out)


def test_an_impersonated_agent_is_a_conflict_and_the_flight_recovers(
    tmp_path: Path, unattacked: SimResult
) -> None:
    """Forged commands for agent 2's current step, each sent before the real one, for 10
    steps: every one is a conflict (the run ends degraded, exit 3, naming agent 2's command
    key); the lockstep never waits for a timeout; once the attack stops the real agents fly
    the formation back (last-5-s error within 2x of the unattacked run)."""
    steps, clean = RECOVERY_STEPS, unattacked
    run_id = "rogue2"
    result, rogue = _attacked(
        tmp_path / "b.mcap", run_id, steps, ["--at", "20", "--attack", "impersonate", "--for", "10"]
    )
    assert "fired impersonate" in rogue.stdout
    summary = result.summary
    assert result.exit_code == 3, summary.exit
    assert summary.degraded is True
    assert summary.conflicts == [keys.command(run_id, 2)]
    conflicts = _rejected(result)("world", keys.command(run_id, 2), "conflict")
    assert 1 <= conflicts <= 10
    assert summary.steps == steps and summary.events is not None
    assert "command_timeout" not in summary.events
    attacked, unattacked = summary.metrics, clean.summary.metrics
    assert attacked is not None and unattacked is not None
    assert attacked.formation_rms_last5_m <= 2 * unattacked.formation_rms_last5_m
    strict_json_loads(dumps(summary))


def test_attacks_on_a_realtime_run_disable_no_agent_and_the_flight_recovers(
    tmp_path: Path, unattacked: SimResult
) -> None:
    """The attacks of the two tests above on one ``--time realtime`` open run (folded,
    tests/README.md "Suite time": the single messages are rejected as in lockstep and none of
    them is a conflict, so the impersonation's conflicts are its own). Far-future steps, a huge
    seq, forged truth, clocks and events disable no agent: agent 2 acts on every real bundle
    after the far-future one, no agent is lost, the forged "failed" clock ends nothing; the
    impersonated steps are conflicts (degraded, exit 3); after the attack the real agents fly
    the formation back (last-5-s error within 2x of the unattacked run: swarm sim's, which a
    realtime run with every command on time flies; docs/admission.md "Realtime"); the summary is
    strict JSON."""
    steps, clean = RECOVERY_STEPS, unattacked
    run_id = "rogue3"
    attacks = [a for name in SINGLE for a in ("--attack", name)]
    args = ["--at", "20", *attacks, "--attack", "impersonate", "--for", "10"]
    result, rogue = _attacked(tmp_path / "rt.mcap", run_id, steps, args, realtime=True)
    assert sorted(rogue.stdout.split()[1::2][: len(SINGLE) + 1]) == sorted(
        [*SINGLE, "impersonate"]
    ), rogue.stdout
    summary = result.summary
    assert result.exit_code == 3, summary.exit
    assert summary.degraded is True and summary.conflicts == [keys.command(run_id, 2)]
    assert summary.complete is True and summary.steps == steps and summary.lost_agents == []
    rejected = _rejected(result)
    cmd, sensors, p = keys.command(run_id, 2), keys.sensors(run_id, 2), f"swarm/{run_id}"
    assert 1 <= rejected("world", cmd, "conflict") <= 10
    assert rejected("agent/2", sensors, "far_future") == 1
    assert rejected("agent/2", sensors, "stale") == 0  # no real bundle refused after it
    assert rejected("world", cmd, "far_future") == 1
    assert rejected("world", cmd, "out_of_bounds") == 1
    assert rejected("world", cmd, "stale") >= 1  # the forged one, and any real late command
    assert rejected("recorder", f"{p}/world/clock", "undecodable") == 1
    assert rejected("analysis", f"{p}/world/clock", "impostor") == 1
    assert rejected("analysis", f"{p}/events", "impostor") == 1
    assert summary.messages.lost == 0 and summary.seq_jumps >= 1
    attacked, unattacked = summary.metrics, clean.summary.metrics
    assert attacked is not None and unattacked is not None
    late = summary.commands  # what a loaded machine did to the commands' timing
    assert attacked.formation_rms_last5_m <= 2 * unattacked.formation_rms_last5_m, late
    assert strict_json_loads(dumps(summary))["conflicts"] == [cmd]
