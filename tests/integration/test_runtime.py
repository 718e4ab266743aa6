"""The distributed runtime over real zenoh on loopback: processes, lockstep, supervision.

Every run here starts real world, recorder and agent processes (zenoh, multicast scouting off,
an endpoint on a port the kernel picked, so concurrent runs cannot collide) and stops them all.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from conftest import scenario, truth_states

from benchmarks.bench_interrupts import pids_of_run
from swarm.core import keys
from swarm.core.messages import Command, encode
from swarm.recording.writer import read_recording
from swarm.run.launcher import Child, RunOptions, run_distributed
from swarm.run.sim import run_sim
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

pytestmark = pytest.mark.integration


@pytest.mark.parametrize(
    ("name", "controller", "agents", "per_process"),
    [
        ("paper-straight", "dmpc", None, 1),
        ("paper-straight", "backstepping", None, 2),
        ("paper-straight", "qp", None, 4),
        ("paper-straight", "dmpc", 16, 4),
        # paper-8 (8 agents, and packed 2 per process): tests/integration/test_golden.py
    ],
)
def test_lockstep_run_records_exactly_the_trajectory_of_sim(
    tmp_path: Path, name: str, controller: str, agents: int | None, per_process: int
) -> None:
    s = scenario(name, steps=25, controller=controller, agents=agents)
    sim = run_sim(s, out=tmp_path / "sim.mcap")
    result = run_distributed(
        s,
        out=tmp_path / "run.mcap",
        options=RunOptions(agents_per_process=per_process, startup_timeout_s=120),
    )
    assert result.exit_code == 0, result.summary.exit
    summary = result.summary
    assert summary.steps == 25
    assert summary.messages.lost == 0
    assert summary.messages.duplicated == 0
    assert summary.messages.published == summary.messages.recorded
    assert truth_states(tmp_path / "run.mcap") == truth_states(tmp_path / "sim.mcap")
    ran, simulated = summary.metrics, sim.summary.metrics
    assert ran is not None and simulated is not None
    for key in ("formation_rms_m", "iae_m_s", "control_tv", "settling_time_s"):
        assert getattr(ran, key) == getattr(simulated, key), key
    assert summary.startup_s is not None and summary.startup_s > 0
    assert summary.steps_per_s is not None and summary.steps_per_s > 0
    assert summary.exit is not None and set(summary.exit.processes.values()) == {0}


def test_agent_killed_mid_run_is_reported_and_the_run_finishes_degraded(tmp_path: Path) -> None:
    # 150 steps (15 s of flight): the kill at step 20 and 130 steps after it; the lockstep
    # waits at step 21 until the world has noticed the loss, so more steps prove no more.
    s = scenario("paper-straight", steps=150)
    spawned: list[Child] = []
    killed = threading.Event()

    def progress(step: int, _total: int) -> None:
        if step >= 20 and not killed.is_set():
            killed.set()
            victim = next(c for c in spawned if c.role == "agent-3")
            os.kill(victim.pid, signal.SIGKILL)

    result = run_distributed(
        s,
        out=tmp_path / "kill.mcap",
        options=RunOptions(agents_per_process=1),  # agent 3 in a process of its own
        progress=progress,
        on_spawned=spawned.extend,
    )
    assert killed.is_set()
    assert result.exit_code == 3  # degraded
    assert result.summary.degraded is True
    assert result.summary.lost_agents == [3]
    assert result.summary.events.get("agent_lost") == 1
    assert result.summary.steps == 150  # the world went on without it
    rec = read_recording(tmp_path / "kill.mcap")
    assert rec.metadata["run_end"]["status"] == "ok"
    lost = next(m for _k, _t, m in rec.messages if getattr(m, "kind", "") == "agent_lost")
    # Noticed through liveliness within a second of the kill (< 10 steps at ~200 steps/s is
    # not asserted: that is speed); after it, agent 3 holds its last command.
    truth = sorted(
        (m for k, _t, m in rec.messages if k.endswith("world/truth")), key=lambda m: m.step
    )
    after = [t.inputs_mps2[2] for t in truth if t.step > lost.step + 1]  # type: ignore[attr-defined]
    assert after and all(u == after[0] for u in after)


def test_bad_input_from_the_network_is_rejected_and_changes_nothing(tmp_path: Path) -> None:
    s = scenario("paper-straight", steps=60)
    sim = run_sim(s, out=tmp_path / "sim.mcap")
    run_id = "badinput"
    endpoint_holder: dict[str, str] = {}
    injected = threading.Event()

    def spawned(children: list[Child]) -> None:
        world = next(c for c in children if c.role == "world")
        endpoint_holder["endpoint"] = world.argv[world.argv.index("--listen") + 1]

    def progress(step: int, _total: int) -> None:
        if step >= 10 and not injected.is_set():
            injected.set()
            threading.Thread(target=inject, args=(step,), daemon=True).start()

    def inject(step: int) -> None:
        with ZenohBus(ZenohOptions(mode="client", connect=(endpoint_holder["endpoint"],))) as bus:
            cmd = keys.command(run_id, 1)
            bus.publish(cmd, b"\x00\xff garbage")
            bus.publish(cmd, json.dumps({"hello": "world"}).encode())
            bus.publish(
                cmd, b'{"publisher":"agent/1","step":1,"seq":1,"agent":1,"u_mps2":[NaN,0,0]}'
            )
            for bad_step in (0, 10_000):  # from the past, from the future
                bus.publish(
                    cmd,
                    encode(
                        Command(
                            publisher="x", step=bad_step, seq=0, agent=1, u_mps2=(5.0, 5.0, 5.0)
                        )
                    ),
                )
            bus.publish(
                keys.command(run_id, 2),
                encode(Command(publisher="x", step=step, seq=0, agent=1, u_mps2=(1.0, 1.0, 1.0))),
            )
            bus.publish(keys.sensors(run_id, 2), b"not sensors")
            bus.publish(f"swarm/{run_id}/agent/7/nonsense", b"?")
            time.sleep(0.5)

    result = run_distributed(
        s,
        out=tmp_path / "bad.mcap",
        # open, unpinned: the injector has no certificate, nor a session id the world admits
        options=RunOptions(run_id=run_id, secure=False, pin_sessions=False),
        progress=progress,
        on_spawned=spawned,
    )
    assert injected.is_set()
    assert result.exit_code == 0, result.summary.exit
    rejected = result.summary.events.get("rejected_message", 0)
    assert rejected >= 7
    assert truth_states(tmp_path / "bad.mcap") == truth_states(tmp_path / "sim.mcap")
    assert result.summary.metrics.iae_m_s == sim.summary.metrics.iae_m_s


def test_two_runs_at_once_do_not_cross_talk(tmp_path: Path) -> None:
    s = scenario("paper-straight", steps=40)
    results: dict[str, Any] = {}

    def one(name: str) -> None:
        results[name] = run_distributed(
            s, out=tmp_path / f"{name}.mcap", options=RunOptions(run_id=name, agents_per_process=2)
        )

    threads = [threading.Thread(target=one, args=(n,)) for n in ("runa", "runb")]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    for name in ("runa", "runb"):
        result = results[name]
        assert result.exit_code == 0, result.summary.exit
        rec = read_recording(tmp_path / f"{name}.mcap")
        assert all(k.startswith(f"swarm/{name}/") for k in rec.channels)
        assert result.summary.messages.lost == 0
    assert truth_states(tmp_path / "runa.mcap") == truth_states(tmp_path / "runb.mcap")


# A realtime run paced by the clock: tests/integration/test_faults.py,
# test_faults_in_realtime_mode_are_applied_and_recorded_and_the_run_is_paced (one realtime
# start-up for both claims).


def _long_run(out: Path, run_id: str, *, stdout: int) -> subprocess.Popen[bytes]:
    """`swarm run` of a run too long to finish during the test, as a user would start it."""
    argv = [sys.executable, "-m", "cli", "run", "--steps", "100000", "-o", str(out)]
    argv += ["--agents-per-process", "1"]  # a process per agent: the tests count them
    argv += ["--run-id", run_id] + (["--json"] if stdout == subprocess.PIPE else [])
    return subprocess.Popen(argv, stdout=stdout, stderr=subprocess.DEVNULL)


def _wait_until_recording(out: Path, timeout_s: float = 60.0) -> None:
    """Until the run has started (its recording has grown past its header)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not (out.exists() and out.stat().st_size > 20_000):
        time.sleep(0.1)


def test_a_killed_launcher_leaves_no_orphans(tmp_path: Path) -> None:
    out = tmp_path / "orphans.mcap"
    run_id = f"orphan{os.getpid()}"
    launcher = _long_run(out, run_id, stdout=subprocess.DEVNULL)
    try:
        _wait_until_recording(out)
        assert len(pids_of_run(run_id)) >= 6
        launcher.kill()  # SIGKILL: no chance to clean up; the children must notice by themselves
        launcher.wait(timeout=5)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and pids_of_run(run_id):
            time.sleep(0.1)
        assert pids_of_run(run_id) == []
    finally:
        if launcher.poll() is None:
            launcher.kill()
    # The recorder got SIGTERM from the kernel and still finalised its file.
    assert read_recording(out).metadata["run_end"]["status"] == "interrupted"


def test_a_process_that_never_comes_up_fails_the_start_within_the_timeout(tmp_path: Path) -> None:
    from swarm.run.launcher import free_port

    started = time.monotonic()
    world = subprocess.run(
        [
            sys.executable,
            "-m",
            "cli",
            "world",
            "--run-id",
            "lonely",
            "--startup-timeout",
            "1",
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        timeout=60,
    )
    assert world.returncode == 4
    assert b"startup timeout: agents missing [1, 2, 3, 4], recorder missing" in world.stderr
    assert time.monotonic() - started < 30


def _wait_for(condition: Callable[[], bool], limit_s: float = 120.0) -> None:
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline and not condition():
        time.sleep(0.02)


@pytest.mark.parametrize("moment", ["first child", "1.8 s", "running"])
def test_sigint_at_any_moment_stops_the_run_cleanly(tmp_path: Path, moment: str) -> None:
    """Ctrl-C to a real `swarm run` during startup (before the recorder is up) or mid-run:
    every process stops, the recording is finalised and says so, no traceback, exit 130."""
    out = tmp_path / "sigint.mcap"
    run_id = f"sigint{os.getpid()}{moment[0]}"
    argv = [sys.executable, "-m", "cli", "run", "paper-8", "--steps", "100000", "-o", str(out)]
    argv += ["--run-id", run_id, "--json", "--agents-per-process", "1"]  # 8 agent processes
    launcher = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        if moment == "first child":
            _wait_for(lambda: any(p != launcher.pid for p in pids_of_run(run_id)))
        elif moment == "1.8 s":
            time.sleep(1.8)
        else:
            _wait_until_recording(out)
        children = [p for p in pids_of_run(run_id) if p != launcher.pid]
        launcher.send_signal(signal.SIGINT)
        sent = time.monotonic()
        stdout, stderr = launcher.communicate(timeout=30)  # a hang, not a speed, fails here
        stopped_s = time.monotonic() - sent
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
    left = [p for p in children if Path(f"/proc/{p}").exists()]
    for pid in left:  # only the PIDs this run started
        os.kill(pid, signal.SIGKILL)
    output = (stdout + stderr).decode(errors="replace")
    assert launcher.returncode == 130, output
    assert "Traceback" not in output
    assert left == [] and pids_of_run(run_id) == []
    if moment == "running":  # every process was up: the world, the recorder, 8 agents
        assert len(children) >= 10, children
    assert json.loads(stdout)["status"] == "interrupted"  # --json: the summary, strict JSON
    rec = read_recording(out)
    assert rec.metadata["run_end"]["status"] == "interrupted"
    assert rec.config_json is not None
    print(f"{moment}: {len(children)} children, stopped {stopped_s:.2f} s after SIGINT")


def test_a_run_that_does_not_start_says_why_and_keeps_its_logs(
    unstarted_run: tuple[subprocess.CompletedProcess[str], Path],
) -> None:
    """Startup failure of a real `swarm run`: exit 4, no metrics table, the missing processes
    with their likely cause, the log directory (kept, and there), a finalised recording.

    Agent 2 never comes: an external agent nobody starts (a timeout of 0.01 s alone is a race
    that a quick machine can win: every process may be up within it). The run is
    tests/conftest.py's ``unstarted_run``, read by test_external_agent.py too."""
    done, out = unstarted_run
    output = done.stdout + done.stderr
    assert done.returncode == 4, output
    assert "Traceback" not in output
    assert "no results: the run ended before step 1 (startup_failed" in output
    assert "formation error RMS" not in output  # no metrics of nothing
    # The missing process is named with its likely cause (and any other still starting, or the
    # world if its own startup timeout hit first, depending on the machine's load).
    assert re.search(r"^\s*external-agent-2: \S", output, re.MULTILINE), output
    logs = Path(next(line for line in output.splitlines() if "logs: " in line).split("logs: ")[1])
    assert logs.is_dir() and (logs / "world.log").exists()
    # Finalised by whoever got there first: the recorder (the world's "failed" clock, or the
    # stop signal) or the launcher (no recorder file at all).
    status = read_recording(out).metadata["run_end"]["status"]
    assert status in ("failed", "interrupted", "startup_failed")
