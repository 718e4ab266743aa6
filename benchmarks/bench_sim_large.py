"""``swarm sim`` of a large generated formation in one process: steps/s, CPU per step, startup
and memory per agent (issue 16: ``swarm sim --agents 1000`` at least 2 steps/s).

``python -m benchmarks.bench_sim_large --agents 1000 --steps 20``: ``run_sim`` of paper-straight
with N agents and the DMPC (the recorder included, as ``swarm sim`` runs it). Startup is the time
to the first step's progress (building the world, the agents and their controllers); steps/s and
CPU per step (this process's user + system time, robust to a shared machine's load) are measured
between the first and the last step; memory is the peak RSS, and per agent that peak over N.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.runtime_layouts import scenario_for
from swarm.run.sim import run_sim


def measure(agents: int, steps: int, controller: str = "dmpc") -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller=controller)
    marks: dict[int, tuple[float, float]] = {}

    def progress(step: int, _total: int) -> None:
        times = os.times()
        marks.setdefault(step, (time.perf_counter(), times.user + times.system))

    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        started = time.perf_counter()
        result = run_sim(scenario, out=Path(tmp) / "sim.mcap", progress=progress)
        wall_s = time.perf_counter() - started
    first, last = min(marks), max(marks)
    (t0, c0), (t1, c1) = marks[first], marks[last]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "agents": agents,
        "steps": last - first,
        "startup_s": t0 - started,
        "steps_per_s": (last - first) / (t1 - t0),
        "cpu_ms_per_step": (c1 - c0) / (last - first) * 1e3,
        "wall_s": wall_s,
        "peak_rss_mb": peak_mb,
        "rss_per_agent_mb": peak_mb / agents,
        "published": result.summary.messages.published,
        "load_1min": float(open("/proc/loadavg").read().split()[0]),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.agents < 1 or args.steps < 3:
        parser.error("--agents >= 1 and --steps >= 3")
    m = measure(args.agents, args.steps)
    if args.json:
        print(json.dumps(m))
        return
    print(
        f"swarm sim, N={m['agents']}, dmpc, {m['steps']} steps measured: {m['steps_per_s']:.2f}"
        f" steps/s, {m['cpu_ms_per_step']:.0f} ms CPU per step, startup {m['startup_s']:.1f} s,"
        f" peak RSS {m['peak_rss_mb']:.0f} MB ({m['rss_per_agent_mb']:.3f} MB per agent),"
        f" {m['published']} messages, load {m['load_1min']:.1f}"
    )
    target = 2.0
    cpu_rate = 1e3 / m["cpu_ms_per_step"]
    print(
        f"  target >= {target:g} steps/s: wall {'ok' if m['steps_per_s'] >= target else 'MISSED'};"
        f" one free core would give {cpu_rate:.2f} steps/s (1 / CPU per step)"
    )


if __name__ == "__main__":
    main()
