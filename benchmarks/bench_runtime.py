"""Distributed runtime: lockstep throughput, startup and realtime pacing over zenoh on loopback.

Run ``python -m benchmarks.bench_runtime`` (``--json`` for one JSON object, ``--quick`` for a
short version). Every run is ``swarm.run.launcher.run_distributed``: real world, recorder and agent
processes over zenoh on loopback, one run at a time (two at once would share the cores and skew
both). Measured:

1. Lockstep throughput of generated paper-straight formations (N = 8 and N = 64, one agent per
   process, and N = 64 packed 8 agents per process), each with the DMPC in the loop and with the
   no-work floor (controller ``none``: the same messages, zero input, no solve): steps/s,
   startup (launch to step 0), wall time, message counts and the agents' solve_ms, all from the
   run summary, which is computed from the recording.
2. Where the time goes, per step: the solve time as a lower bound (the sum over agents of each
   agent's solve_ms p50, divided by the cores), the floor's step time (transport, encode/decode,
   world model and waiting), and what neither explains. Beside them, in-process timings of the
   same work: the world model's step, the world's own encode/decode, the recorder's decoding and
   the encode/decode of all processes, timed on the real messages of one recorded step; and the
   CPU cost of starting one process, against which startup is compared.
3. Realtime pacing at speed 1: the step-period error |diff(wall_s) - Ts / speed| of the world's
   running ``Clock`` messages in the recording.

Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.problems import progress_printer
from swarm.core import config as cfg
from swarm.core.messages import (
    Clock,
    Command,
    Event,
    Message,
    Plan,
    Sensors,
    Telemetry,
    Truth,
    decode,
    encode,
)
from swarm.recording.writer import read_recording
from swarm.results.strict_json import to_builtins
from swarm.results.summary import MessageCounts, RunSummary
from swarm.run.launcher import Child, RunOptions, run_distributed
from world.simulation import WorldModel

SCENARIO = "paper-straight"
SIZES = (8, 64)
QUICK_SIZES = (4, 8)
PACK = 8
"""Agents per process of the packed run of the large formation."""
QUICK_PACK = 4
STEPS = 500
QUICK_STEPS = 50
REALTIME_STEPS = 100
QUICK_REALTIME_STEPS = 20
STARTUP_TIMEOUT_S = 180.0
"""Generous, so that a slow startup is measured rather than failed."""
CONTROLLERS = ("dmpc", "none")
"""The controller in the loop, and the no-work floor."""

TARGETS = {
    "small_steps_per_s": 200.0,
    "small_steps_per_s_aim": 400.0,
    "large_steps_per_s": 25.0,
    "large_steps_per_s_aim": 50.0,
    "large_startup_s": 10.0,
    "realtime_period_error_p99_ms": 5.0,
}
"""Issue 3: N = 8 and N = 64 lockstep throughput, N = 64 startup, realtime pacing."""

CODEC_REPS = 20
WORLD_REPS = 20
WORLD_WARMUP = 3


def cores() -> int:
    """CPUs this process may run on (the processes of a run share them)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class Layout:
    """One configuration of the lockstep benchmark."""

    label: str
    role: str  # "small", "large" or "packed": which targets apply
    agents: int
    per_process: int

    @property
    def processes(self) -> int:
        """Agent processes plus the world and the recorder."""
        return -(-self.agents // self.per_process) + 2


def layouts(sizes: Sequence[int], pack: int) -> list[Layout]:
    small, large = sizes
    out = [Layout(f"N={small}", "small", small, 1), Layout(f"N={large}", "large", large, 1)]
    if pack > 1:
        out.append(Layout(f"N={large} x{pack}/proc", "packed", large, pack))
    return out


def scenario_for(agents: int, *, steps: int, controller: str) -> cfg.Scenario:
    return cfg.apply_overrides(
        cfg.load_scenario(SCENARIO),
        source=SCENARIO,
        agents=agents,
        steps=steps,
        controller=controller,
    )


# -- one distributed run -----------------------------------------------------------------------


@dataclass
class Run:
    row: dict[str, Any]
    messages: list[tuple[str, int, Message]]


class ExitWatch:
    """When each child of a run exits (monotonic s), polled on a thread: the shutdown order."""

    def __init__(self) -> None:
        self.exited: dict[str, float] = {}
        self.world_exit_ns: int | None = None
        """Wall clock (time.time_ns, as the recorder's log times) of the world's exit."""
        self._children: list[Child] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="exit-watch", daemon=True)

    def spawned(self, children: list[Child]) -> None:
        self._children = children
        self._thread.start()

    def _poll(self) -> None:
        # poll() answers None while the launcher's own wait() holds the child's lock: a child
        # may be seen a little late, never early.
        for child in self._children:
            if child.role not in self.exited and child.process.poll() is not None:
                self.exited[child.role] = time.monotonic()
                if child.role == "world":
                    self.world_exit_ns = time.time_ns()

    def _loop(self) -> None:
        while not self._stop.is_set() and len(self.exited) < len(self._children):
            self._poll()
            self._stop.wait(0.01)

    def shutdown(self) -> dict[str, Any]:
        """Exit times after the world's: the recorder's and the last agent process's, s."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        self._poll()
        world = self.exited.get("world")
        if world is None:
            return {"recorder_after_world_s": None, "last_agent_after_world_s": None}
        agents = [t for role, t in self.exited.items() if role.startswith("agent")]
        recorder = self.exited.get("recorder")
        return {
            "recorder_after_world_s": recorder - world if recorder is not None else None,
            "last_agent_after_world_s": max(agents) - world if agents else None,
            "world_exit_ns": self.world_exit_ns,
        }


_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _process_cpu_s(pid: int) -> float | None:
    """CPU time (user + system, every thread) of a running process, s; None without /proc."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / _TICKS_PER_S


class CpuWatch:
    """CPU time per step of every process of a run, between two steps of its steady state
    (from 20 % of the steps to 90 %: startup and shutdown excluded), from /proc.

    The progress callback samples each child's CPU time and the launcher's own (this process:
    the observer session and the supervision loop) when the world announces those steps.
    """

    def __init__(self, steps: int) -> None:
        self.first = steps // 5
        self.last = max(steps - steps // 10, self.first + 1)
        self._children: list[Child] = []
        self._marks: dict[int, tuple[float, dict[str, float | None], float]] = {}

    def spawned(self, children: list[Child]) -> None:
        self._children = children

    def progress(self, step: int) -> None:
        if step in (self.first, self.last) and step not in self._marks:
            times = os.times()
            self._marks[step] = (
                time.perf_counter(),
                {c.role: _process_cpu_s(c.pid) for c in self._children},
                times.user + times.system,
            )

    def result(self) -> dict[str, Any] | None:
        """ms of CPU per step: world, recorder, agents (all agent processes), launcher, total;
        and the wall time per step over the same window."""
        if self.first not in self._marks or self.last not in self._marks:
            return None
        (t0, cpu0, own0), (t1, cpu1, own1) = self._marks[self.first], self._marks[self.last]
        steps = self.last - self.first
        per_role: dict[str, float] = {}
        for role, before in cpu0.items():
            after = cpu1.get(role)
            if before is None or after is None:
                return None
            per_role[role] = (after - before) / steps * 1e3
        agents = [v for role, v in per_role.items() if role.startswith("agent")]
        out = {
            "world": per_role.get("world"),
            "recorder": per_role.get("recorder"),
            "agents": float(sum(agents)),
            "agent_mean": float(np.mean(agents)) if agents else None,
            "launcher": (own1 - own0) / steps * 1e3,
            "wall": (t1 - t0) / steps * 1e3,
        }
        parts = ("world", "recorder", "agents", "launcher")
        out["total"] = float(sum(out[k] or 0.0 for k in parts))
        return out


@dataclass(frozen=True)
class Launched:
    """One launch: its summary (None if the launcher raised), exit code (-1 then), wall time,
    ``shutdown`` (when the recorder and the last agent process exited, after the world) and
    ``cpu`` (CPU time per step of each process, :class:`CpuWatch`)."""

    summary: RunSummary | None
    exit_code: int
    wall_time_s: float
    error: str | None = None
    shutdown: dict[str, Any] = field(default_factory=dict)
    cpu: Any = None

    @property
    def messages(self) -> MessageCounts:
        if self.summary is None:
            return MessageCounts(published=0, recorded=0, lost=0, duplicated=0)
        return self.summary.messages

    @property
    def logs(self) -> str | None:
        ended = None if self.summary is None else self.summary.exit
        return None if ended is None else ended.logs


def _launch(scenario: cfg.Scenario, *, out: Path, options: RunOptions, label: str) -> Launched:
    """Run ``scenario`` as processes; a launcher error becomes a failed launch."""
    report = progress_printer(f"  {label}", scenario.time.steps)
    started = time.perf_counter()
    watch = ExitWatch()
    cpu = CpuWatch(scenario.time.steps)

    def progress(step: int, _total: int) -> None:
        cpu.progress(step)
        report(step + 1)

    def spawned(children: list[Child]) -> None:
        cpu.spawned(children)
        watch.spawned(children)

    try:
        result = run_distributed(
            scenario,
            out=out,
            options=options,
            progress=progress,
            on_spawned=spawned,
        )
    except Exception as exc:  # e.g. no readable recording: measure the rest regardless
        watch.shutdown()
        print(f"  {label}: launcher raised {type(exc).__name__}: {exc}", file=sys.stderr)
        return Launched(None, -1, time.perf_counter() - started, error=str(exc))
    launched = Launched(
        result.summary,
        result.exit_code,
        result.summary.wall_time_s,
        shutdown=watch.shutdown(),
        cpu=cpu.result(),
    )
    print(
        f"  {label}: exit {result.exit_code}, {time.perf_counter() - started:.1f} s",
        file=sys.stderr,
    )
    return launched


def _lost_detail(messages: list[tuple[str, int, Message]]) -> list[str]:
    """Each lost or duplicated (publisher, seq), with the keys of its recorded neighbours."""
    by_publisher: dict[str, dict[int, list[str]]] = {}
    for key, _t, m in messages:
        if m.publisher != "recorder":
            by_publisher.setdefault(m.publisher, {}).setdefault(m.seq, []).append(key)
    out: list[str] = []
    for publisher, seqs in sorted(by_publisher.items()):
        for seq in range(max(seqs) + 1):
            keys = seqs.get(seq, [])
            if len(keys) == 1:
                continue
            before = seqs.get(seq - 1, ["?"])[0].split("/", 2)[-1]
            after = seqs.get(seq + 1, ["?"])[0].split("/", 2)[-1]
            what = "lost" if not keys else f"duplicated x{len(keys)}"
            out.append(f"{publisher} seq {seq} {what} (between {before} and {after})")
    return out


def run_lockstep(layout: Layout, controller: str, *, steps: int, tmp: Path) -> Run:
    """One lockstep run of ``layout`` with ``controller`` in the loop."""
    scenario = scenario_for(layout.agents, steps=steps, controller=controller)
    name = f"{layout.label.replace(' ', '').replace('/', '-')}-{controller}"
    out = tmp / f"{name}.mcap"
    options = RunOptions(
        time_mode="lockstep",
        agents_per_process=layout.per_process,
        startup_timeout_s=STARTUP_TIMEOUT_S,
        run_id=f"bench-{uuid.uuid4().hex[:8]}",
    )
    launched = _launch(scenario, out=out, options=options, label=f"{layout.label} {controller}")
    exit_code = launched.exit_code
    messages = read_recording(out).messages if exit_code >= 0 and out.exists() else []
    row = _row(layout, controller, steps, launched, messages)
    _cleanup(out, launched, keep_logs=not row["clean"])
    return Run(row=row, messages=messages)


def _row(
    layout: Layout,
    controller: str,
    steps: int,
    launched: Launched,
    messages: list[tuple[str, int, Message]],
) -> dict[str, Any]:
    summary, exit_code = launched.summary, launched.exit_code
    solve_by_agent: dict[int, list[float]] = {}
    for _k, _t, m in messages:
        if isinstance(m, Telemetry):
            solve_by_agent.setdefault(m.agent, []).append(m.solve_ms)
    p50_by_agent = [float(np.percentile(v, 50)) for v in solve_by_agent.values()]
    steps_per_s = None if summary is None else summary.steps_per_s
    startup_s = None if summary is None else summary.startup_s
    wall_s = launched.wall_time_s
    steps_done = 0 if summary is None else summary.steps
    stepping_s = steps_done / steps_per_s if steps_per_s else None
    stop_s = (
        wall_s - startup_s - stepping_s
        if startup_s is not None and stepping_s is not None
        else None
    )
    counts = launched.messages
    metrics = None if summary is None else summary.metrics
    solve = None if metrics is None else metrics.solve_ms
    ended = None if summary is None else summary.exit
    processes: dict[str, int | None] = {} if ended is None else ended.processes
    signalled = sorted(role for role, code in processes.items() if code is not None and code < 0)
    failed = sorted(role for role, code in processes.items() if code is None or code > 0)
    shutdown = launched.shutdown
    final_clock_ns = [
        t for _k, t, m in messages if isinstance(m, Clock) and m.state in ("done", "failed")
    ]
    world_exit_ns = shutdown.get("world_exit_ns")
    world_exit_s = (
        (world_exit_ns - final_clock_ns[-1]) / 1e9
        if world_exit_ns is not None and final_clock_ns
        else None
    )
    clean = exit_code == 0 and counts.lost == 0 and counts.duplicated == 0 and steps_done == steps
    return {
        "config": layout.label,
        "role": layout.role,
        "controller": controller,
        "agents": layout.agents,
        "agents_per_process": layout.per_process,
        "processes": layout.processes,
        "steps": steps_done,
        "steps_requested": steps,
        "steps_per_s": steps_per_s,
        "startup_s": startup_s,
        "wall_time_s": wall_s,
        "stop_s": stop_s,
        "messages": to_builtins(counts),
        "lost_detail": _lost_detail(messages) if counts.lost or counts.duplicated else [],
        "solve_p50_ms": None if solve is None else solve.p50,
        "solve_p99_ms": None if solve is None else solve.p99,
        "solve_p50_sum_over_agents_ms": float(sum(p50_by_agent)),
        "exit_code": exit_code,
        "final_state": f"error: {launched.error}" if ended is None else ended.final_state,
        "status": None if summary is None else summary.status,
        "events": {} if summary is None else summary.events or {},
        "world_exit": processes.get("world"),
        "recorder_exit": processes.get("recorder"),
        "signalled_at_stop": signalled,
        "failed_processes": failed,
        "world_exit_after_final_clock_s": world_exit_s,
        "recorder_after_world_s": shutdown.get("recorder_after_world_s"),
        "last_agent_after_world_s": shutdown.get("last_agent_after_world_s"),
        "clean": clean,
        "cpu_ms_per_step": launched.cpu,
    }


def _cleanup(out: Path, launched: Launched, *, keep_logs: bool) -> None:
    """Delete the recording, and the launcher's work directory (logs) unless the run was bad."""
    out.unlink(missing_ok=True)
    logs = launched.logs
    if not logs:
        return
    if keep_logs:
        print(f"  kept the run's logs: {logs}", file=sys.stderr)
    else:
        shutil.rmtree(logs, ignore_errors=True)


# -- in-process timings of the same work --------------------------------------------------------


def _median_s(fn: Callable[[], object], reps: int) -> float:
    times = []
    for _ in range(reps):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def codec_costs(
    messages: list[tuple[str, int, Message]], *, processes: int, reps: int = CODEC_REPS
) -> dict[str, float]:
    """Encode/decode cost (ms) of the real messages of one recorded step (the middle one).

    ``world``: what the world process encodes (clock, truth, sensors) and decodes (commands);
    ``recorder``: decoding every message; ``all``: every process, each message encoded once
    and decoded by each receiver (recorder, addressee, and the clock by the launcher and every
    agent process). ``decode`` is the validating :func:`swarm.core.messages.decode`.
    """
    stamped = [m for _k, _t, m in messages if not isinstance(m, Event)]
    if not stamped:
        return {}
    steps = sorted({m.step for m in stamped})
    middle = steps[len(steps) // 2]
    step = [m for m in stamped if m.step == middle]
    payloads = [(type(m), encode(m)) for m in step]
    receivers: dict[type[Message], int] = {
        Clock: processes,  # the recorder, the launcher and one watcher per agent process
        Truth: 1,
        Sensors: 2,
        Command: 2,
        Telemetry: 1,
        Plan: 2,
    }

    def enc(types: tuple[type[Message], ...]) -> float:
        chosen = [m for m in step if isinstance(m, types)]
        return _median_s(lambda: [encode(m) for m in chosen], reps)

    def dec(types: tuple[type[Message], ...], weighted: bool = False) -> float:
        chosen = [(t, p) for t, p in payloads if issubclass(t, types)]
        work = [(t, p) for t, p in chosen for _ in range(receivers[t] if weighted else 1)]
        return _median_s(lambda: [decode(p, t) for t, p in work], reps)

    every = tuple(receivers)
    world = enc((Clock, Truth, Sensors)) + dec((Command,))
    return {
        "step": float(middle),
        "messages": float(len(step)),
        "bytes": float(sum(len(p) for _t, p in payloads)),
        "world_ms": 1e3 * world,
        "recorder_ms": 1e3 * dec(every),
        "all_ms": 1e3 * (enc(every) + dec(every, weighted=True)),
    }


def world_model_ms(agents: int, *, reps: int = WORLD_REPS, warmup: int = WORLD_WARMUP) -> float:
    """The world process's model work per step (sensor bundles + integration), ms, p50."""
    model = WorldModel(scenario_for(agents, steps=reps + warmup + 1, controller="none"))
    zero = np.zeros((agents, 3))
    times = []
    for k in range(warmup + reps):
        started = time.perf_counter()
        model.sensor_bundles()
        model.advance(zero)
        if k >= warmup:
            times.append(time.perf_counter() - started)
    return 1e3 * float(np.median(times))


_PROBE = textwrap.dedent(
    """
    import sys, time
    import cli, swarm.run.runtime
    from agents.agent import AgentLogic
    from swarm.core import config as cfg
    from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions
    s = cfg.apply_overrides(
        cfg.load_scenario(sys.argv[1]), source=sys.argv[1], agents=int(sys.argv[2])
    )
    AgentLogic(s, 2)
    bus = ZenohBus(ZenohOptions())
    print(time.process_time())
    bus.close()
    """
)


def process_start_cpu_s(agents: int, reps: int = 2) -> float:
    """CPU seconds (user + sys) one agent process spends before it can run a step.

    A fresh interpreter imports the runtime, loads the scenario, builds one agent (numba kernel
    from its cache included) and opens a zenoh session, then reports its own CPU time (its
    shutdown is not counted); the least of ``reps``.
    """
    costs = []
    for _ in range(reps):
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, SCENARIO, str(agents)],
            check=True,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
        )
        costs.append(float(done.stdout.split()[-1]))
    return min(costs)


# -- realtime pacing ----------------------------------------------------------------------------


def run_realtime(agents: int, *, steps: int, speed: float, tmp: Path) -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller="dmpc")
    out = tmp / "realtime.mcap"
    options = RunOptions(
        time_mode="realtime",
        speed=speed,
        startup_timeout_s=STARTUP_TIMEOUT_S,
        run_id=f"bench-{uuid.uuid4().hex[:8]}",
    )
    launched = _launch(scenario, out=out, options=options, label=f"realtime N={agents} x{speed:g}")
    exit_code = launched.exit_code
    messages = read_recording(out).messages if exit_code >= 0 and out.exists() else []
    clocks = sorted(
        (m for _k, _t, m in messages if isinstance(m, Clock) and m.state == "running"),
        key=lambda m: m.step,
    )
    wall = np.array([m.wall_s for m in clocks], dtype=np.float64)
    period_s = scenario.time.ts_s / speed
    errors_ms = 1e3 * np.abs(np.diff(wall) - period_s)
    counts = launched.messages
    result: dict[str, Any] = {
        "agents": agents,
        "steps": steps,
        "speed": speed,
        "period_ms": 1e3 * period_s,
        "periods": int(errors_ms.size),
        "error_p50_ms": float(np.percentile(errors_ms, 50)) if errors_ms.size else None,
        "error_p99_ms": float(np.percentile(errors_ms, 99)) if errors_ms.size else None,
        "error_max_ms": float(errors_ms.max()) if errors_ms.size else None,
        "mean_period_ms": float(1e3 * np.mean(np.diff(wall))) if errors_ms.size else None,
        "startup_s": None if launched.summary is None else launched.summary.startup_s,
        "messages": to_builtins(counts),
        "events": {} if launched.summary is None else launched.summary.events or {},
        "exit_code": exit_code,
    }
    clean = exit_code == 0 and not counts.lost and not counts.duplicated
    _cleanup(out, launched, keep_logs=not clean)
    return result


# -- the whole benchmark ------------------------------------------------------------------------


def _per_step_ms(steps_per_s: float | None) -> float | None:
    return 1e3 / steps_per_s if steps_per_s else None


def breakdown(
    layout: Layout,
    work: dict[str, Any],
    floor: dict[str, Any],
    solve_rows: tuple[dict[str, Any], dict[str, Any]],
    codec: dict[str, float],
    world_ms: float,
    start_cpu_s: float,
    n_cores: int,
) -> dict[str, Any]:
    """Where one configuration's step time goes, ms (lower bounds: CPU work / cores).

    ``solve_rows``: the (dmpc, none) runs whose agents' solve_ms give the solve work. For a
    packed layout these are the one-agent-per-process runs of the same N: an agent thread's
    solve_ms also counts the time it waits for the GIL held by the other agents of its process,
    so the packed run's own solve_ms overstates the work.
    """
    step = _per_step_ms(work["steps_per_s"])
    floor_step = _per_step_ms(floor["steps_per_s"])
    solve = solve_rows[0]["solve_p50_sum_over_agents_ms"] / n_cores
    floor_solve = solve_rows[1]["solve_p50_sum_over_agents_ms"] / n_cores
    rest = (
        step - floor_step - (solve - floor_solve)
        if step is not None and floor_step is not None
        else None
    )
    return {
        "config": layout.label,
        "role": layout.role,
        "step_ms": step,
        "floor_step_ms": floor_step,
        "solve_ms": solve,
        "floor_solve_ms": floor_solve,
        "solve_from": solve_rows[0]["config"],
        "rest_ms": rest,
        "world_model_ms": world_ms,
        "world_codec_ms": codec.get("world_ms"),
        "recorder_decode_ms": codec.get("recorder_ms"),
        "codec_all_per_core_ms": codec["all_ms"] / n_cores if codec else None,
        "step_messages": codec.get("messages"),
        "step_bytes": codec.get("bytes"),
        "startup_s": work["startup_s"],
        "floor_startup_s": floor["startup_s"],
        "startup_cpu_bound_s": layout.processes * start_cpu_s / n_cores,
    }


def _ge(value: float | None, bound: float) -> bool:
    return value is not None and value >= bound


def _le(value: float | None, bound: float) -> bool:
    return value is not None and value <= bound


def checks(rows: list[dict[str, Any]], realtime: dict[str, Any] | None) -> dict[str, bool]:
    out: dict[str, bool] = {}
    t = TARGETS
    for row in rows:
        role = row["role"]
        if row["controller"] == "dmpc":
            rate = row["steps_per_s"]
            size = "small" if role == "small" else "large"
            out[f"{role}_steps_per_s_ge_{t[f'{size}_steps_per_s']:g}"] = _ge(
                rate, t[f"{size}_steps_per_s"]
            )
            out[f"{role}_aim_steps_per_s_ge_{t[f'{size}_steps_per_s_aim']:g}"] = _ge(
                rate, t[f"{size}_steps_per_s_aim"]
            )
            if role != "small":
                out[f"{role}_startup_le_{t['large_startup_s']:g}s"] = _le(
                    row["startup_s"], t["large_startup_s"]
                )
    for role in ("large", "packed"):
        mine = [row for row in rows if row["role"] == role]
        if mine:
            out[f"{role}_no_lost_no_duplicated"] = all(
                row["messages"]["lost"] == 0
                and row["messages"]["duplicated"] == 0
                and row["steps"] == row["steps_requested"]
                for row in mine
            )
    out["all_runs_exit_0"] = all(row["exit_code"] == 0 for row in rows) and (
        realtime is None or realtime["exit_code"] == 0
    )
    if realtime is not None:
        out["realtime_period_error_p99_le_5ms"] = _le(
            realtime["error_p99_ms"], t["realtime_period_error_p99_ms"]
        )
    return out


def run(
    *,
    quick: bool,
    sizes: Sequence[int],
    pack: int,
    steps: int,
    realtime_steps: int,
    speed: float = 1.0,
) -> dict[str, Any]:
    """Every figure of the benchmark as one JSON-ready object."""
    started = time.perf_counter()
    n_cores = cores()
    plan = layouts(sizes, pack)
    rows: list[dict[str, Any]] = []
    parts: list[dict[str, Any]] = []
    solve_by_n: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
    world_by_n: dict[int, float] = {}
    print("process start cost probe", file=sys.stderr)
    start_cpu_s = process_start_cpu_s(max(sizes))
    with tempfile.TemporaryDirectory(prefix="bench-runtime-") as tmp_name:
        tmp = Path(tmp_name)
        for layout in plan:
            runs = {c: run_lockstep(layout, c, steps=steps, tmp=tmp) for c in CONTROLLERS}
            work, floor = runs["dmpc"].row, runs["none"].row
            rows.extend((work, floor))
            if layout.per_process == 1 or layout.agents not in solve_by_n:
                solve_by_n[layout.agents] = (work, floor)
            if layout.agents not in world_by_n:
                world_by_n[layout.agents] = world_model_ms(layout.agents)
            codec = codec_costs(runs["dmpc"].messages, processes=layout.processes)
            runs.clear()  # the recordings' messages are large; keep only the figures
            parts.append(
                breakdown(
                    layout,
                    work,
                    floor,
                    solve_by_n[layout.agents],
                    codec,
                    world_by_n[layout.agents],
                    start_cpu_s,
                    n_cores,
                )
            )
        realtime = (
            run_realtime(min(sizes), steps=realtime_steps, speed=speed, tmp=tmp)
            if realtime_steps > 1
            else None
        )
    return {
        "benchmark": "runtime",
        "quick": quick,
        "scenario": SCENARIO,
        "steps": steps,
        "cores": n_cores,
        "process_start_cpu_s": start_cpu_s,
        "runs": rows,
        "breakdown": parts,
        "realtime": realtime,
        "targets": dict(TARGETS),
        "checks": checks(rows, realtime),
        "seconds": time.perf_counter() - started,
    }


# -- the table ------------------------------------------------------------------------------


def _f(value: float | None, spec: str, width: int, sign: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return f"{'-':>{width}}"
    return f"{value:{sign}{width}{spec}}"


def _verdict(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def _print_table(out: dict[str, Any]) -> None:
    n_cores = out["cores"]
    print(
        f"distributed runtime, lockstep, zenoh on loopback: {out['scenario']} generated"
        f" formations, {out['steps']} steps, one run at a time, {n_cores} cores"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'procs':>5} {'steps':>5} {'steps/s':>8} {'startup':>8}"
        f" {'wall':>7} {'stop':>5} {'publ':>7} {'rec':>7} {'lost':>4} {'dup':>4}"
        f" {'solve p50':>9} {'p99':>7}  exit"
    )
    for r in out["runs"]:
        m = r["messages"]
        exit_note = str(r["exit_code"])
        notes = [
            f"{role} {code}"
            for role, code in (("world", r["world_exit"]), ("recorder", r["recorder_exit"]))
            if code
        ]
        agents_signalled = [x for x in r["signalled_at_stop"] if x.startswith("agent")]
        agents_failed = [x for x in r["failed_processes"] if x.startswith("agent")]
        if agents_signalled:
            notes.append(f"{len(agents_signalled)} agent procs signalled")
        if agents_failed:
            notes.append(f"{len(agents_failed)} agent procs failed")
        if notes:
            exit_note += f" ({'; '.join(notes)})"
        print(
            f"{r['config']:<15} {r['controller']:<5} {r['processes']:>5} {r['steps']:>5}"
            f" {_f(r['steps_per_s'], '.1f', 8)} {_f(r['startup_s'], '.2f', 8)}"
            f" {_f(r['wall_time_s'], '.1f', 7)} {_f(r['stop_s'], '.1f', 5)}"
            f" {m['published']:>7} {m['recorded']:>7} {m['lost']:>4} {m['duplicated']:>4}"
            f" {_f(r['solve_p50_ms'], '.3f', 9)} {_f(r['solve_p99_ms'], '.2f', 7)}  {exit_note}"
        )
    print("(s: startup = launch to step 0, stop = wall - startup - stepping; solve: ms)")
    print()
    print(
        "shutdown, s: the world's exit after its final clock was recorded (it waits for the"
        " recorder to finish);\nthe recorder's and the last agent process's exit after the"
        " world's (the agents leave with the world;\nthe launcher signals whoever is left once"
        " the recorder is done)"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'world':>6} {'recorder':>8} {'last agent proc':>15}"
        "  signalled"
    )
    for r in out["runs"]:
        print(
            f"{r['config']:<15} {r['controller']:<5}"
            f" {_f(r['world_exit_after_final_clock_s'], '.2f', 6, '+')}"
            f" {_f(r['recorder_after_world_s'], '.2f', 8, '+')}"
            f" {_f(r['last_agent_after_world_s'], '.2f', 15, '+')}"
            f"  {len(r['signalled_at_stop'])}/{r['processes']}"
        )
    for r in out["runs"]:
        for line in r["lost_detail"][:10]:
            print(f"  {r['config']} {r['controller']}: {line}")
        if len(r["lost_detail"]) > 10:
            print(f"  {r['config']} {r['controller']}: ... {len(r['lost_detail']) - 10} more")
        if r["events"]:
            print(f"  {r['config']} {r['controller']}: events {r['events']}")
    print()
    print(
        f"where the time goes, ms per step; solve = sum over agents of solve_ms p50 / {n_cores}"
        " cores (a lower bound)"
    )
    print(
        f"{'config':<15} {'step':>7} {'floor':>7} {'solve':>7} {'in floor':>8} {'rest':>7}"
        f" | {'world model':>11} {'world codec':>11} {'rec decode':>10}"
        f" {f'codec/{n_cores}':>8} {'msgs':>5} {'kB':>6}"
    )
    for b in out["breakdown"]:
        print(
            f"{b['config']:<15} {_f(b['step_ms'], '.2f', 7)} {_f(b['floor_step_ms'], '.2f', 7)}"
            f" {_f(b['solve_ms'], '.2f', 6)}{'*' if b['solve_from'] != b['config'] else ' '}"
            f" {_f(b['floor_solve_ms'], '.2f', 8)}"
            f" {_f(b['rest_ms'], '.2f', 7)}"
            f" | {_f(b['world_model_ms'], '.2f', 11)} {_f(b['world_codec_ms'], '.2f', 11)}"
            f" {_f(b['recorder_decode_ms'], '.2f', 10)}"
            f" {_f(b['codec_all_per_core_ms'], '.2f', 8)} {_f(b['step_messages'], '.0f', 5)}"
            f" {_f((b['step_bytes'] or 0) / 1e3, '.1f', 6)}"
        )
    print(
        "step = 1 / steps/s with dmpc; floor = the same with controller none (transport,"
        " encode/decode, world, waiting);\n"
        "in floor = the floor's own agent work (estimation, no solve) by the same bound;"
        " rest = step - floor - (solve - in floor).\n"
        "In-process, on one recorded step's real messages: world model = sensor bundles +"
        " integration; world codec = the\n"
        "world's encode + decode; rec decode = the recorder's; codec = every process's encode"
        " + decode, per core.\n"
        "* packed: solve from the one-agent-per-process runs of the same N (a packed agent's"
        " solve_ms also counts\n  its wait for the GIL held by the other agents of its process)."
    )
    print()
    print(
        f"CPU per step by process, ms (from /proc, steps {CpuWatch(out['steps']).first} to"
        f" {CpuWatch(out['steps']).last}; every thread, zenoh's included); total / {n_cores}"
        " cores against the wall time"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'world':>6} {'recorder':>8} {'agents':>7} {'each':>6}"
        f" {'launcher':>8} {'total':>6} {f'/{n_cores}':>6} {'wall':>6}"
    )
    for r in out["runs"]:
        c = r.get("cpu_ms_per_step")
        if not c:
            continue
        print(
            f"{r['config']:<15} {r['controller']:<5} {_f(c['world'], '.2f', 6)}"
            f" {_f(c['recorder'], '.2f', 8)} {_f(c['agents'], '.2f', 7)}"
            f" {_f(c['agent_mean'], '.2f', 6)} {_f(c['launcher'], '.2f', 8)}"
            f" {_f(c['total'], '.2f', 6)} {_f(c['total'] / n_cores, '.2f', 6)}"
            f" {_f(c['wall'], '.2f', 6)}"
        )
    print()
    print(
        f"startup (launch to step 0), s: one process costs {out['process_start_cpu_s']:.2f} s CPU"
        " to start (import, scenario, agent, zenoh session);\nthe processes start together, so"
        f" startup needs about procs x CPU / {n_cores} cores"
    )
    print(f"{'config':<15} {'procs':>5} {'dmpc':>7} {'none':>7} {f'procs x CPU / {n_cores}':>16}")
    procs = {r["config"]: r["processes"] for r in out["runs"]}
    for b in out["breakdown"]:
        print(
            f"{b['config']:<15} {procs[b['config']]:>5} {_f(b['startup_s'], '.2f', 7)}"
            f" {_f(b['floor_startup_s'], '.2f', 7)} {_f(b['startup_cpu_bound_s'], '.2f', 16)}"
        )
    rt = out["realtime"]
    if rt is not None:
        print()
        print(
            f"realtime pacing, speed {rt['speed']:g}, N={rt['agents']}, {rt['steps']} steps"
            f" (period {rt['period_ms']:g} ms): |diff(wall_s) - Ts/speed|, ms"
        )
        print(f"{'periods':>7} {'p50':>7} {'p99':>7} {'max':>7} {'mean period':>12}  messages")
        m = rt["messages"]
        print(
            f"{rt['periods']:>7} {_f(rt['error_p50_ms'], '.3f', 7)}"
            f" {_f(rt['error_p99_ms'], '.3f', 7)} {_f(rt['error_max_ms'], '.3f', 7)}"
            f" {_f(rt['mean_period_ms'], '.3f', 12)}  {m['published']} published,"
            f" {m['lost']} lost, {m['duplicated']} duplicated, exit {rt['exit_code']}"
        )
    print()
    _print_targets(out)


def _print_targets(out: dict[str, Any]) -> None:
    t, c = out["targets"], out["checks"]
    dmpc = {r["role"]: r for r in out["runs"] if r["controller"] == "dmpc"}
    print("targets (issue 3)" + (" - quick run: not the issue's sizes" if out["quick"] else ""))
    lines: list[tuple[str, str, bool]] = []
    for role, r in dmpc.items():
        size = "small" if role == "small" else "large"
        for aim in ("", "_aim"):
            bound = t[f"{size}_steps_per_s{aim}"]
            key = f"{role}{aim}_steps_per_s_ge_{bound:g}"
            label = f"{'aim: ' if aim else ''}{r['config']} steps/s >= {bound:g}"
            lines.append((label, _f(r["steps_per_s"], ".1f", 9), c[key]))
        if role != "small":
            key = f"{role}_startup_le_{t['large_startup_s']:g}s"
            label = f"{r['config']} startup <= {t['large_startup_s']:g} s"
            lines.append((label, _f(r["startup_s"], ".2f", 9), c[key]))
    for role in ("large", "packed"):
        key = f"{role}_no_lost_no_duplicated"
        if key in c:
            mine = [r for r in out["runs"] if r["role"] == role]
            lost = sum(r["messages"]["lost"] for r in mine)
            dup = sum(r["messages"]["duplicated"] for r in mine)
            label = f"{mine[0]['config']} 0 lost, 0 dup"
            lines.append((f"{label} ({len(mine)} runs)", f"{lost}/{dup}", c[key]))
    runs = [*out["runs"], *([out["realtime"]] if out["realtime"] is not None else [])]
    bad = sum(1 for r in runs if r["exit_code"] != 0)
    lines.append((f"every run exits 0 ({len(runs)} runs)", f"{bad} not", c["all_runs_exit_0"]))
    rt = out["realtime"]
    if rt is not None:
        bound = t["realtime_period_error_p99_ms"]
        label = f"realtime N={rt['agents']} period error p99 <= {bound:g} ms"
        lines.append(
            (label, _f(rt["error_p99_ms"], ".3f", 9), c["realtime_period_error_p99_le_5ms"])
        )
    for label, value, ok in lines:
        print(f"  {label:<44} {value:>9}  {_verdict(ok)}")
    print(f"benchmark time {out['seconds']:.0f} s")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"N = {QUICK_SIZES}, {QUICK_STEPS} steps, realtime {QUICK_REALTIME_STEPS} steps",
    )
    parser.add_argument("--steps", type=int, default=None, help=f"lockstep steps ({STEPS})")
    parser.add_argument(
        "--sizes", type=int, nargs=2, default=None, metavar=("SMALL", "LARGE"), help=f"{SIZES}"
    )
    parser.add_argument(
        "--pack",
        type=int,
        default=None,
        help=f"agents per process of the packed large run ({PACK}; 1 skips it)",
    )
    parser.add_argument(
        "--realtime-steps",
        type=int,
        default=None,
        help=f"steps of the realtime run ({REALTIME_STEPS}; 0 skips it)",
    )
    args = parser.parse_args(argv)
    quick: bool = args.quick

    def pick(value: Any, full: Any, short: Any) -> Any:
        return value if value is not None else (short if quick else full)

    out = run(
        quick=quick,
        sizes=tuple(pick(args.sizes, SIZES, QUICK_SIZES)),
        pack=int(pick(args.pack, PACK, QUICK_PACK)),
        steps=int(pick(args.steps, STEPS, QUICK_STEPS)),
        realtime_steps=int(pick(args.realtime_steps, REALTIME_STEPS, QUICK_REALTIME_STEPS)),
    )
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return
    _print_table(out)


if __name__ == "__main__":
    main()
