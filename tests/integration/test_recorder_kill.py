"""The recorder SIGKILLed at random moments of real runs loses at most 1 s (issue: crash
consistency; swarm/recording/chunk_policy.py, docs/architecture.md, the recorder).

A few trials of benchmarks/bench_recorder_kill.py (the benchmark runs 20 at N = 8 and 5 at
N = 64), and a recorder killed as soon as it is up, before its first chunk.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from conftest import scenario

from benchmarks.bench_recorder_kill import BOUND_S, kill_trial
from swarm.core import config as cfg
from swarm.core import keys
from swarm.recording.recover import recover
from swarm.recording.scan import scan
from swarm.run.launcher import free_port
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions


@pytest.mark.parametrize("trial", range(2))  # speeds 1 and 2; 20 trials: bench_recorder_kill
def test_a_realtime_recorder_killed_at_random_loses_at_most_one_second_of_flight(
    tmp_path: Path, trial: int
) -> None:
    speed = (1.0, 2.0)[trial % 2]
    kill_after_s = random.Random(trial).uniform(0.0, 3.0)
    result = kill_trial(
        4,
        time_mode="realtime",
        speed=speed,
        kill_after_s=kill_after_s,
        steps=200,
        work=tmp_path,
        controller="backstepping",
    )
    assert result.recorder_killed, result
    assert result.recovered_step is not None, result  # some flight is always on disk
    assert result.sim_loss_s <= BOUND_S, result


def test_a_lockstep_recorder_killed_mid_run_loses_at_most_one_second_of_wall_time(
    tmp_path: Path,
) -> None:
    result = kill_trial(
        16,
        time_mode="lockstep",
        speed=1.0,
        kill_after_s=random.Random(99).uniform(1.0, 4.0),
        steps=3000,
        work=tmp_path,
        controller="backstepping",
    )
    assert result.recorder_killed, result
    assert result.recovered_step is not None and result.recovered_step > 0, result
    assert result.wall_loss_s <= BOUND_S, result


def _stop(process: subprocess.Popen[bytes]) -> None:
    """SIGINT, SIGTERM, SIGKILL: that process only."""
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            process.send_signal(sig)
        with contextlib.suppress(subprocess.TimeoutExpired):
            process.wait(timeout=5.0)


def test_a_recorder_killed_as_soon_as_it_is_up_leaves_an_empty_valid_recording(
    tmp_path: Path,
) -> None:
    s = scenario("paper-straight", steps=50, controller="backstepping")
    config_path = tmp_path / "scenario.json"
    config_path.write_bytes(cfg.to_json(s))
    run_id = f"killup{os.getpid()}"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = tmp_path / "up.mcap"
    base = [sys.executable, "-m", "cli"]
    common = [str(config_path), "--run-id", run_id]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    # No agents: the world waits for them (and the recorder) until its startup timeout.
    world = subprocess.Popen(
        [*base, "world", *common, "--startup-timeout", "120", "--listen", endpoint],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    recorder: subprocess.Popen[bytes] | None = None
    try:
        up = threading.Event()
        with ZenohBus(
            ZenohOptions(mode="client", connect=(endpoint,), connect_timeout_s=60.0)
        ) as bus:

            def on_recorder(_key: str, alive: bool) -> None:
                if alive:
                    up.set()

            bus.watch_alive(keys.recorder_alive(run_id), on_recorder)
            recorder = subprocess.Popen(
                [*base, "record", *common, "--out", str(out), "--connect", endpoint],
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=env,
            )
            assert up.wait(120.0), "the recorder never came up"
            os.kill(recorder.pid, signal.SIGKILL)  # that PID only
            recorder.wait(timeout=10.0)
        assert recorder.returncode == -signal.SIGKILL
    finally:
        for process in (recorder, world):
            if process is not None:
                _stop(process)
    assert out.stat().st_size > 0
    fixed = tmp_path / "fixed.mcap"
    result = recover(out, fixed)
    assert result.messages == 0 and result.attachments == 1 and result.metadata == 1
    check = scan(fixed)
    assert not check.damaged and check.indexed
    assert check.config_json == cfg.to_json(s)
