"""Fault injection end to end: link loss and delay, command faults, crash/restart and freeze,
in the in-process runner and over real zenoh (processes on loopback), and bad fault specs.

The recording is the witness: every impairment applied is in it (``agent/<i>/faults``,
``world/faults``, process-fault events), and it must match what the configuration asks for.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import PAPER_8_V1, truth_states
from typer.testing import CliRunner

from cli import app
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Clock, Event, Faults, Impairment, Sensors, encode
from swarm.core.metrics import formation_errors
from swarm.faults.links import LinkTable
from swarm.faults.options import FaultOptions, fault_fields
from swarm.recording.writer import read_recording
from swarm.run.launcher import Child, RunOptions, run_distributed
from swarm.run.sim import run_sim
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions


def _faulted(name: str, *, steps: int, **options: Any) -> cfg.Scenario:
    base = cfg.apply_overrides(cfg.load_scenario(name), source=name, steps=steps)
    fields = fault_fields(FaultOptions(**options), base, source=name)
    return cfg.set_fields(base, fields, source=name)


def _messages(path: Path, suffix: str) -> list[Any]:
    return [m for k, _t, m in read_recording(path).messages if k.endswith(suffix)]


def _impairments(path: Path) -> list[Impairment]:
    return [i for m in _messages(path, "/faults") if isinstance(m, Faults) for i in m.impairments]


LINK_FAULTS = {
    "dropout": 0.3,
    "latency_s": 0.2,
    "jitter_s": 0.05,
    "fault": ("command.loss_p=0.1", "command.latency_s=0.1"),
}


def test_faulted_sim_replays_and_differs_from_the_clean_run(tmp_path: Path) -> None:
    s = _faulted("paper-straight", steps=60, **LINK_FAULTS)
    a = run_sim(s, out=tmp_path / "a.mcap")
    b = run_sim(s, out=tmp_path / "b.mcap")
    clean = run_sim(
        cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=60),
        out=tmp_path / "clean.mcap",
    )
    np.testing.assert_array_equal(a.states, b.states)
    assert not np.array_equal(a.states, clean.states)
    run_sim(cfg.apply_overrides(s, source="x", seed=1), out=tmp_path / "c.mcap")
    assert _impairments(tmp_path / "a.mcap") != _impairments(tmp_path / "c.mcap")


def test_recorded_impairments_are_the_configured_links_decisions(tmp_path: Path) -> None:
    """Replaying every link's generator from the seed gives exactly the recorded impairments,
    and the loss rate and delays are those configured."""
    s = _faulted("paper-straight", steps=150, **LINK_FAULTS)
    out = tmp_path / "run.mcap"
    run_sim(s, out=out)
    recorded = _impairments(out)
    table = LinkTable(s.faults, seed=s.seed)
    expected: list[Impairment] = []
    sent = 0
    for bundle in sorted(_messages(out, "/sensors"), key=lambda m: (m.step, m.agent)):
        assert isinstance(bundle, Sensors)
        for m in bundle.vision:
            sent += 1
            verdict = table.link("vision", m.target, bundle.agent).decide(m.t_s)
            if verdict.delivered and verdict.delay_s == 0:
                continue
            expected.append(
                Impairment(
                    link="vision",
                    source=m.target,
                    target=bundle.agent,
                    made_step=bundle.step,
                    action="delayed" if verdict.delivered else "lost",
                    delay_s=verdict.delay_s,
                )
            )
    vision = [i for i in recorded if i.link == "vision"]
    key = lambda i: (i.made_step, i.target, i.source)  # noqa: E731
    assert sorted(vision, key=key) == sorted(expected, key=key)
    lost = sum(i.action == "lost" for i in vision)
    assert sent == 150 * len(s.formation.sensing)  # every edge, every step
    assert abs(lost / sent - 0.3) < 0.07  # 600 Bernoulli(0.3) draws: 3.7 standard deviations
    delays = [i.delay_s for i in vision if i.action == "delayed"]
    assert delays and all(0.15 - 1e-12 <= d <= 0.25 + 1e-12 for d in delays)
    commands = [i for i in recorded if i.link == "command"]
    assert {i.action for i in commands} == {"lost", "delayed"}
    assert all(i.delay_s == pytest.approx(0.1) for i in commands if i.action == "delayed")


@pytest.mark.integration
def test_link_faults_over_zenoh_record_the_trajectory_and_impairments_of_sim(
    tmp_path: Path,
) -> None:
    s = _faulted("paper-straight", steps=40, **LINK_FAULTS)
    sim = run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(startup_timeout_s=120)
    )
    assert result.exit_code == 0, result.summary.exit
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")
    key = lambda i: (i.link, i.made_step, i.target, i.source)  # noqa: E731
    run_impairments = sorted(_impairments(tmp_path / "run.mcap"), key=key)
    assert run_impairments == sorted(_impairments(tmp_path / "sim.mcap"), key=key)
    assert run_impairments
    assert result.summary.messages.lost == 0
    assert result.summary.metrics.formation_rms_m == sim.summary.metrics.formation_rms_m


def _agent_error_m(states: list[Any], scenario: cfg.Scenario, agent: int) -> np.ndarray:
    x = np.asarray(states, dtype=np.float64)[:, :, :3]
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    errors: np.ndarray = formation_errors(x, np.zeros((x.shape[0], 3)), offsets)[:, agent - 1]
    return errors


@pytest.mark.integration
@pytest.mark.parametrize("secure", [True, False], ids=["secure", "open-pinned"])
def test_killed_agent_restarts_rejoins_and_recovers_over_zenoh(
    tmp_path: Path, secure: bool
) -> None:
    """Issue 4: killed at 5 s, restarted at 7 s, back below 1 m within 5 s of rejoining; the
    same trajectory as the in-process emulation of the same faults. Secure, and open with
    pinned sessions: the restarted process joins with its certificate, or with the session id
    of the process it replaces (docs/security.md, "Open runs: pinned sessions")."""
    s = _faulted("paper-straight", steps=150, kill=("3@5",), restart=("3@7",))
    sim = run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(startup_timeout_s=120, secure=secure)
    )
    assert result.exit_code == 0, result.summary.exit
    processes = result.summary.exit.processes
    assert processes["agent-3"] == -9  # really SIGKILLed
    assert processes["agent-3-restarted"] == 0
    events = result.summary.events
    assert events["fault_kill"] == 1 and events["fault_restart"] == 1
    assert events["agent_killed"] == 1 and events["agent_joined"] == 1
    assert result.summary.lost_agents == []  # an injected crash is not an unexpected loss
    states = truth_states(tmp_path / "run.mcap")
    assert states == truth_states(tmp_path / "sim.mcap")
    error = _agent_error_m(states, s, 3)
    ts = s.time.ts_s
    rejoin = round(7.0 / ts)
    assert error[rejoin - 1] > error[round(5.0 / ts)]  # the crash did hurt
    assert np.all(error[rejoin + round(5.0 / ts) :] < 1.0)
    commands = [m for m in _messages(tmp_path / "run.mcap", "agent/3/cmd")]
    steps = sorted(m.step for m in commands)
    assert not any(round(5.0 / ts) <= k < rejoin for k in steps)  # silent while dead
    assert {m.publisher for m in commands} == {"agent/3", "agent/3~1"}
    assert sim.summary.metrics.formation_rms_m == result.summary.metrics.formation_rms_m


@pytest.mark.integration
def test_forged_fault_requests_over_zenoh_are_rejected_and_change_nothing(tmp_path: Path) -> None:
    """A forged `fault_kill` (not in the schedule) and six forged `fault_restart`s (one is
    scheduled, later): nothing is killed early, nothing extra is spawned, the trajectory is the
    emulation's, and each forged request is counted and recorded (swarm/run/supervisor.py)."""
    s = _faulted("paper-straight", steps=100, kill=("3@5",), restart=("3@7",))
    run_sim(s, out=tmp_path / "sim.mcap")
    endpoint: list[str] = []
    injected = threading.Event()

    def spawned(children: list[Child]) -> None:
        world = next(c for c in children if c.role == "world")
        endpoint.append(world.argv[world.argv.index("--listen") + 1])

    def forge(step: int) -> None:
        with ZenohBus(ZenohOptions(mode="client", connect=(endpoint[0],))) as bus:
            for kind, times in (("fault_kill", 1), ("fault_restart", 6)):
                for _ in range(times):
                    event = Event(
                        publisher="world",
                        step=step,
                        seq=0,
                        t_s=step * 0.1,
                        kind=kind,
                        detail="agent 3",
                        source="agent/3",
                    )
                    bus.publish(keys.events("forged"), encode(event))
            time.sleep(0.5)

    def progress(step: int, _total: int) -> None:
        if step >= 10 and not injected.is_set():
            injected.set()
            threading.Thread(target=forge, args=(step,), daemon=True).start()

    result = run_distributed(
        s,
        out=tmp_path / "run.mcap",
        # open and unpinned: the forger has neither a certificate nor a session id of the run
        options=RunOptions(
            run_id="forged", startup_timeout_s=120, secure=False, pin_sessions=False
        ),
        progress=progress,
        on_spawned=spawned,
    )
    assert injected.is_set()
    assert result.exit_code == 0, result.summary.exit
    assert result.summary.exit.rejected_fault_requests == 7
    assert result.summary.events["fault_rejected"] == 7
    assert result.summary.events["fault_done"] == 2  # the scheduled kill and restart only
    processes = result.summary.exit.processes
    assert [r for r in processes if r.startswith("agent-3")] == ["agent-3", "agent-3-restarted"]
    assert processes["agent-3"] == -9
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")


@pytest.mark.integration
def test_frozen_agent_over_zenoh_equals_the_emulation(tmp_path: Path) -> None:
    s = cfg.set_fields(
        cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=80),
        {"faults.freeze": [{"agent": 2, "at_s": 3.0, "duration_s": 1.0}]},
        source="x",
    )
    run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(startup_timeout_s=120)
    )
    assert result.exit_code == 0, result.summary.exit
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")
    events = result.summary.events
    assert events["fault_freeze"] == 1 and events["fault_thaw"] == 1
    # The thawed agent answered the 10 bundles it missed: too late, each rejected.
    # Counted per key and reason (docs/admission.md): one event at once, then the running count.
    stale = [(r.receiver, r.reason, r.count) for r in result.summary.rejections]
    assert stale == [("world", "stale", 10)]


@pytest.mark.parametrize(
    ("args", "field"),
    [
        (["--dropout", "1.5"], "faults.vision.loss_p"),
        (["--latency", "-0.1"], "faults.vision.latency_s"),
        (["--kill", "9@5"], "faults.crash[0].agent"),
        (["--kill", "3"], "--kill"),
        (["--kill", "3@5", "--restart", "3@4"], "faults.crash[0].restart_s"),
        (["--restart", "3@7"], "--restart"),
        (["--burst", "0.5", "--dropout", "0.2"], "--burst"),
        (["--fault", "vision.jiter=0.1"], "faults.vision.jiter"),
        (["--fault", 'command.loss="ge"'], "faults.command.loss"),
        (["--fault", "link_down=[{start_s=3.0, end_s=2.0}]"], "faults.link_down[0].end_s"),
        (["--fault", "freeze=[{agent=2, at_s=1.0, duration_s=0}]"], "faults.freeze[0].duration_s"),
        (["--fault", "nonsense"], "--fault"),
    ],
)
def test_bad_fault_specs_exit_2_naming_the_field(args: list[str], field: str) -> None:
    result = CliRunner().invoke(app, ["validate", "paper-straight", *args])
    assert result.exit_code == 2, result.output
    assert f": {field}:" in result.output.replace("\n", " ")


WORLD_FAULTS = {
    "faults.sensor": [
        {"agent": 2, "sensor": "nav", "kind": "bias", "value": [2.0, 0.0, 0.0],
         "start_s": 3.0, "end_s": 6.0},
        {"agent": 3, "sensor": "vision", "kind": "noise", "value": [0.5, 0.02, 0.02],
         "start_s": 2.0, "end_s": 8.0},
        {"agent": 4, "sensor": "vision", "kind": "stuck", "start_s": 4.0, "end_s": 5.0},
    ],
    "faults.topology": [{"at_s": 6.0, "sensing": [[2, 1], [3, 1], [4, 1]]}],
    "faults.gust": [{"start_s": 8.0, "duration_s": 2.0, "amplitude_mps": [0.0, 3.0, 0.0]}],
    "faults.link_down": [{"kind": "vision", "target": 2, "start_s": 9.0, "end_s": 10.0}],
}  # fmt: skip


def _world_faulted(steps: int) -> cfg.Scenario:
    base = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=steps)
    return cfg.set_fields(base, WORLD_FAULTS, source="x")


def test_sensor_faults_transform_the_bundles_and_are_recorded(tmp_path: Path) -> None:
    s = _world_faulted(120)
    clean = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=120)
    run_sim(s, out=tmp_path / "f.mcap")
    run_sim(clean, out=tmp_path / "c.mcap")

    def bundles(path: Path, agent: int) -> dict[int, Sensors]:
        return {m.step: m for m in _messages(path, f"agent/{agent}/sensors")}

    faulted, reference = bundles(tmp_path / "f.mcap", 2), bundles(tmp_path / "c.mcap", 2)
    # Up to the fault the worlds are the same; during it agent 2 reads its x 2 m off.
    assert faulted[29].nav.pos_m == reference[29].nav.pos_m
    for k in range(30, 60):
        truth_x = next(m for m in _messages(tmp_path / "f.mcap", "world/truth") if m.step == k)
        assert faulted[k].nav.pos_m[0] == pytest.approx(truth_x.states[1][0] + 2.0)
    stuck = bundles(tmp_path / "f.mcap", 4)
    readings = {(m.range_m, m.azimuth_rad, m.elevation_rad) for k in range(40, 50)
                for m in stuck[k].vision if m.target == 2}  # fmt: skip
    assert len(readings) == 1  # the reading of 4 s, repeated
    assert len({m.t_s for k in range(40, 50) for m in stuck[k].vision}) == 10  # fresh stamps
    world = [i for m in _messages(tmp_path / "f.mcap", "world/faults") for i in m.impairments]
    assert sum(i.link == "nav" and i.action == "bias" for i in world) == 30
    assert {i.action for i in world if i.link == "vision"} == {"noise", "stuck"}
    down = [i for i in _impairments(tmp_path / "f.mcap") if i.action == "link_down"]
    assert {(i.target, i.made_step) for i in down} == {(2, k) for k in range(90, 100)}


def test_topology_change_and_gust_act_on_world_and_agents(tmp_path: Path) -> None:
    s = _world_faulted(120)
    run_sim(s, out=tmp_path / "f.mcap")
    vision_4 = {m.step: {v.target for v in m.vision}
                for m in _messages(tmp_path / "f.mcap", "agent/4/sensors")}  # fmt: skip
    assert vision_4[59] == {2, 3} and vision_4[60] == {1}  # 4 now watches the leader
    telemetry_4 = {m.step: m for m in _messages(tmp_path / "f.mcap", "agent/4/telemetry")}
    assert telemetry_4[70].neighbours_seen == 1
    wind = {m.step: m.wind_mps[0] for m in _messages(tmp_path / "f.mcap", "world/truth")}
    clean = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=120)
    run_sim(clean, out=tmp_path / "c.mcap")
    calm = {m.step: m.wind_mps[0] for m in _messages(tmp_path / "c.mcap", "world/truth")}
    assert wind[90][1] - calm[90][1] == pytest.approx(3.0)  # the gust's peak at 9 s


@pytest.mark.integration
def test_world_faults_over_zenoh_equal_the_sim(tmp_path: Path) -> None:
    s = _world_faulted(110)
    run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s, out=tmp_path / "run.mcap", options=RunOptions(startup_timeout_s=120)
    )
    assert result.exit_code == 0, result.summary.exit
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")
    assert result.summary.events["topology_changed"] == 1


def test_an_agent_that_hears_nobody_for_a_while_flies_on_straight_then_rejoins(
    tmp_path: Path,
) -> None:
    """Degraded operation: neighbours older than estimator.lost_after_s (3 s) are dropped; with
    none left the agent commands zero input; when the link comes back it returns to formation."""
    base = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="x", steps=150)
    s = cfg.set_fields(
        base,
        {"faults.link_down": [{"kind": "vision", "target": 4, "start_s": 3.0, "end_s": 9.0}]},
        source="x",
    )
    result = run_sim(s, out=tmp_path / "f.mcap")
    telemetry = {m.step: m for m in _messages(tmp_path / "f.mcap", "agent/4/telemetry")}
    seen = [telemetry[k].neighbours_seen for k in range(150)]
    # Predicted forward while younger than 3 s (the last sighting was at step 29) ...
    assert all(seen[k] == 2 for k in range(30, 59))
    # ... then nobody is followed and the input is zero, until the link is back at 9 s.
    assert all(seen[k] == 0 for k in range(60, 90))
    assert all(telemetry[k].u_mps2 == (0.0, 0.0, 0.0) for k in range(60, 90))
    assert all(seen[k] == 2 for k in range(90, 150))
    error = _agent_error_m([row.tolist() for row in result.states], s, 4)
    assert error[89] > 1.0  # the outage did cost
    assert np.all(error[140:] < 0.5)  # and the formation is back


@pytest.mark.integration
def test_faults_in_realtime_mode_are_applied_and_recorded_and_the_run_is_paced(
    tmp_path: Path,
) -> None:
    """Link faults in a realtime run are applied and recorded; and the run is paced by the
    clock (one realtime start-up for both claims, tests/README.md "Suite time")."""
    s = _faulted("paper-straight", steps=30, **LINK_FAULTS)
    result = run_distributed(
        s,
        out=tmp_path / "run.mcap",
        options=RunOptions(time_mode="realtime", speed=4.0, startup_timeout_s=120),
    )
    assert result.exit_code == 0, result.summary.exit
    impairments = _impairments(tmp_path / "run.mcap")
    assert {i.link for i in impairments} == {"vision", "command"}
    assert {i.action for i in impairments} == {"lost", "delayed"}
    assert result.summary.messages.lost == 0
    clocks = [
        m
        for k, _t, m in read_recording(tmp_path / "run.mcap").messages
        if isinstance(m, Clock) and m.state == "running"
    ]
    walls = np.array([c.wall_s for c in sorted(clocks, key=lambda c: c.step)])
    # Paced: step k is published no earlier than k * Ts / speed (the world sleeps to deadlines).
    assert np.all(walls[1:] >= np.arange(1, len(walls)) * (s.time.ts_s / 4.0) - 1e-3)
    assert result.summary.steps == 30
    assert all(np.isfinite(v) for v in np.ravel(truth_states(tmp_path / "run.mcap")))


def _last5_rms_m(states: np.ndarray, scenario: cfg.Scenario) -> float:
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    x = states[:, :, :3]
    errors = formation_errors(x, np.zeros((x.shape[0], 3)), offsets)[:, 1:]
    window = round(5.0 / scenario.time.ts_s) + 1
    return float(np.sqrt(np.mean(errors[-window:] ** 2)))


def test_late_measurements_are_read_with_the_pose_and_wind_of_their_time(tmp_path: Path) -> None:
    """paper-8 (as docs/faults.md measured it: the frozen PAPER_8_V1), Algorithm I, 0.2 s
    vision latency: the formation holds as well as without it. Reading a late measurement with
    the current pose diverged (9.8 m); with the current wind it cost 0.21 m (docs/faults.md)."""
    base = cfg.apply_overrides(cfg.load_scenario(PAPER_8_V1), source="x", controller="backstepping")
    late = _faulted(PAPER_8_V1, steps=base.time.steps, latency_s=0.2)
    late = cfg.apply_overrides(late, source="x", controller="backstepping")
    clean = _last5_rms_m(run_sim(base, out=tmp_path / "c.mcap").states, base)
    faulted = _last5_rms_m(run_sim(late, out=tmp_path / "f.mcap").states, late)
    assert faulted < 0.1
    assert faulted < 1.5 * clean
