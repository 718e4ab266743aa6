"""Watching the processes of one benchmarked ``swarm run``: when each exits, its CPU time per
step, and one launch of the runtime with both watches (used by :mod:`benchmarks.bench_runtime`)."""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.problems import progress_printer
from swarm.core import config as cfg
from swarm.results.summary import MessageCounts, RunSummary
from swarm.run.launcher import Child, RunOptions, run_distributed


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


def process_cpu_s(pid: int) -> float | None:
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
                {c.role: process_cpu_s(c.pid) for c in self._children},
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


def launch(scenario: cfg.Scenario, *, out: Path, options: RunOptions, label: str) -> Launched:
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


def cleanup(out: Path, launched: Launched, *, keep_logs: bool) -> None:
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
