"""Crash consistency of the recorder: SIGKILL it at random moments of real runs, measure the loss.

Each trial is a real ``swarm run`` (``swarm.run.launcher.run_distributed``: world, recorder and
agent processes over zenoh on loopback). A thread waits until the launcher's observer - a second
subscriber on the same router - has seen the first step, then a random delay, then SIGKILLs the
recorder's PID (that PID only). ``swarm log recover`` (swarm/recording/recover.py) then reads
the killed file, and the trial measures what the recovered file lacks:

- ``sim_loss_s``: flight time between the last step the observer had seen at the kill and the
  last clock in the recovered file (the bound of a realtime run: 1 s of flight at any speed);
- ``wall_loss_s``: wall clock between the kill and the recorder's log time of the last message
  in the recovered file, or, when no message survived (or only ones from before the run), the
  moment the observer saw the first step - the recorder cannot have received the run before the
  world published it (the bound of a lockstep run: 1 s of wall time).

Both over-estimate the loss: the observer may be ahead of the recorder (nice 10), and a
recorder that had nothing to receive in the last moments still counts them. The bound is the
recorder's guarantee (docs/architecture.md, the recorder; docs/decisions.md).

``python -m benchmarks.bench_recorder_kill`` runs 20 trials at N = 8 (realtime, speeds 1 and 2
alternately) and 5 at N = 64 (lockstep) and prints each trial's loss; the integration test
(tests/integration/test_recorder_kill.py) runs a few of the same trials.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import tempfile
import threading
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from mcap.records import Channel
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader

from swarm.core import config as cfg
from swarm.core import keys
from swarm.recording.recover import recover
from swarm.run.launcher import Child, RunOptions, run_distributed

SCENARIO = "paper-straight"
BOUND_S = 1.0
"""The guarantee: at most 1 s lost (flight time in realtime, wall clock in lockstep)."""


@dataclass(frozen=True)
class Trial:
    agents: int
    time_mode: str
    speed: float
    kill_after_s: float
    """Wall clock from the first step the observer saw to the SIGKILL."""
    observed_step: int
    """The last step the observer had seen at the kill."""
    recovered_step: int | None
    """The last clock step in the recovered file (None: no clock survived)."""
    recovered_messages: int
    sim_loss_s: float
    wall_loss_s: float
    recorder_killed: bool

    @property
    def loss_s(self) -> float:
        """The loss the bound applies to: flight time in realtime, wall clock in lockstep."""
        return self.sim_loss_s if self.time_mode == "realtime" else self.wall_loss_s

    @property
    def within_bound(self) -> bool:
        return self.recorder_killed and self.loss_s <= BOUND_S


def scenario_for(agents: int, *, steps: int, controller: str = "dmpc") -> cfg.Scenario:
    return cfg.apply_overrides(
        cfg.load_scenario(SCENARIO),
        source=SCENARIO,
        agents=agents,
        steps=steps,
        controller=controller,
    )


def _recovered_tail(path: Path, clock_key: str) -> tuple[int | None, int | None, int]:
    """(last clock step, last message's wall clock of receipt ns, messages) of a recovered file
    (its publish_time: log_time is simulated time, swarm/recording/writer.py)."""
    channels: dict[int, str] = {}
    last_step: int | None = None
    last_log_ns: int | None = None
    count = 0
    with open(path, "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
            elif isinstance(record, McapMessage):
                count += 1
                last_log_ns = (
                    record.publish_time
                    if last_log_ns is None
                    else max(last_log_ns, record.publish_time)
                )
                if channels.get(record.channel_id) == clock_key:
                    last_step = int(json.loads(record.data)["step"])
    return last_step, last_log_ns, count


def kill_trial(
    agents: int,
    *,
    time_mode: str,
    speed: float,
    kill_after_s: float,
    steps: int,
    work: Path,
    controller: str = "dmpc",
) -> Trial:
    """One run whose recorder is SIGKILLed ``kill_after_s`` after the first step."""
    scenario = scenario_for(agents, steps=steps, controller=controller)
    run_id = f"kill{os.getpid()}-{time.monotonic_ns() % 10**9}"
    out = work / f"{run_id}.mcap"
    spawned: list[Child] = []
    lock = threading.Lock()
    last_step = [-1]
    started = threading.Event()
    finished = threading.Event()
    kill: dict[str, int] = {}

    def progress(step: int, _total: int) -> None:
        with lock:
            last_step[0] = max(last_step[0], step)
            kill.setdefault("first_ns", time.time_ns())
        started.set()

    def killer() -> None:
        while not started.wait(0.05):
            if finished.is_set():
                return
        if finished.wait(kill_after_s):
            return  # the run ended first
        recorder = next(c for c in spawned if c.role == "recorder")
        with lock:
            kill["step"] = last_step[0]
            kill["wall_ns"] = time.time_ns()
        with contextlib.suppress(ProcessLookupError):
            os.kill(recorder.pid, signal.SIGKILL)  # that PID only, never by name

    thread = threading.Thread(target=killer, name="killer", daemon=True)
    thread.start()
    try:
        run_distributed(
            scenario,
            out=out,
            options=RunOptions(
                time_mode=time_mode, speed=speed, run_id=run_id, startup_timeout_s=180.0
            ),
            progress=progress,
            on_spawned=spawned.extend,
        )
    finally:
        finished.set()
        thread.join()
    recorder = next(c for c in spawned if c.role == "recorder")
    killed = "wall_ns" in kill and recorder.process.returncode == -signal.SIGKILL
    fixed = work / f"{run_id}-recovered.mcap"
    recover(out, fixed)
    step, log_ns, count = _recovered_tail(fixed, keys.clock(run_id))
    observed = kill.get("step", -1)
    ts_s = scenario.time.ts_s
    sim_loss_s = (observed - (step if step is not None else -1)) * ts_s
    kept_ns = max(log_ns if log_ns is not None else 0, kill.get("first_ns", 0))
    wall_loss_s = (kill.get("wall_ns", 0) - kept_ns) / 1e9
    for path in (out, fixed):
        path.unlink(missing_ok=True)
    return Trial(
        agents=agents,
        time_mode=time_mode,
        speed=speed,
        kill_after_s=kill_after_s,
        observed_step=observed,
        recovered_step=step,
        recovered_messages=count,
        sim_loss_s=round(sim_loss_s, 3),
        wall_loss_s=round(wall_loss_s, 3),
        recorder_killed=killed,
    )


def _row(i: int, t: Trial) -> str:
    return (
        f"{i:>3}  N={t.agents:<3} {t.time_mode:<8} x{t.speed:<4g} kill {t.kill_after_s:6.2f} s"
        f"  step seen {t.observed_step:>4}  recovered {t.recovered_step!s:>4}"
        f"  flight lost {t.sim_loss_s:6.3f} s  wall lost {t.wall_loss_s:6.3f} s"
        f"  {'ok' if t.within_bound else 'OVER'}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--small", type=int, default=8, help="N of the realtime trials (8)")
    parser.add_argument("--small-trials", type=int, default=20, help="(20)")
    parser.add_argument("--large", type=int, default=64, help="N of the lockstep trials (64)")
    parser.add_argument("--large-trials", type=int, default=5, help="(5)")
    parser.add_argument("--max-kill-s", type=float, default=12.0, help="kill within (12) s")
    parser.add_argument("--seed", type=int, default=1, help="of the kill moments (1)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    plan = [
        (args.small, "realtime", 1.0 if i % 2 == 0 else 2.0) for i in range(args.small_trials)
    ] + [(args.large, "lockstep", 1.0)] * args.large_trials
    trials: list[Trial] = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-recorder-kill-") as tmp:
        for i, (agents, mode, speed) in enumerate(plan):
            kill_after_s = round(rng.uniform(0.0, args.max_kill_s), 2)
            steps = int((args.max_kill_s + 5.0) * max(speed, 1.0) * 10) + 100
            trial = kill_trial(
                agents,
                time_mode=mode,
                speed=speed,
                kill_after_s=kill_after_s,
                steps=steps if mode == "realtime" else 3000,
                work=Path(tmp),
            )
            trials.append(trial)
            if not args.json:
                print(_row(i + 1, trial), flush=True)
    within = sum(t.within_bound for t in trials)
    elapsed = time.perf_counter() - started
    if args.json:
        print(json.dumps({"trials": [asdict(t) for t in trials], "within": within}))
        return
    for n, mode in ((args.small, "realtime"), (args.large, "lockstep")):
        group = [t for t in trials if t.agents == n and t.time_mode == mode]
        if group:
            print(
                f"N={n} {mode}: {sum(t.within_bound for t in group)}/{len(group)} within "
                f"{BOUND_S:g} s, worst {max(t.loss_s for t in group):.3f} s "
                f"({'flight' if mode == 'realtime' else 'wall'})"
            )
    print(f"benchmark time {elapsed:.0f} s")


if __name__ == "__main__":
    main()
