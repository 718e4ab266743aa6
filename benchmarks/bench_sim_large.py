"""``swarm sim`` of a large generated formation: steps/s, CPU per step, startup and memory per
agent (issue 16: ``swarm sim --agents 1000`` at least 2 steps/s).

``python -m benchmarks.bench_sim_large --agents 1000 --steps 20``: ``run_sim`` of paper-straight
with N agents and the DMPC (the recorder included, as ``swarm sim`` runs it: in a process of its
own from 256 UAVs on; ``--recorder inline|process`` forces either). Startup is the time to the
first step's progress (building the world, the agents and their controllers); steps/s and CPU
per step (user + system time of this process and of its recorder process, from /proc, robust to
a shared machine's load; the recorder's is read at the same progress marks, so it lags by at
most one step's batch) are measured between the first and the last step; memory is the peak
RSS of this process, and per agent that peak over N (the recorder process's own peak printed
beside). ``--reference TREE --reps K`` alternates the measurement between TREE and this tree,
each run in a fresh interpreter with its tree first on ``PYTHONPATH`` (benchmarks/trees.py),
and prints the medians.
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

from benchmarks.process_watch import process_cpu_s
from benchmarks.runtime_layouts import scenario_for
from benchmarks.trees import json_in, median, trees
from swarm.run.sim import records_in_a_process, run_sim


def _children_cpu_s() -> float:
    """CPU time of this process's running children (the recorder process), from /proc:
    ``os.times`` counts a child only once it has been waited for."""
    pids = [
        int(pid)
        for children in Path("/proc/self/task").glob("*/children")
        for pid in children.read_text().split()
    ]
    return sum(process_cpu_s(pid) or 0.0 for pid in pids)  # None: it has just ended


def measure(
    agents: int, steps: int, controller: str = "dmpc", recorder: str = "auto"
) -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller=controller)
    requested = {"auto": None, "process": True, "inline": False}[recorder]
    in_a_process = records_in_a_process(agents, requested)
    marks: dict[int, tuple[float, float, float]] = {}

    def progress(step: int, _total: int) -> None:
        times = os.times()
        marks.setdefault(step, (time.perf_counter(), times.user + times.system, _children_cpu_s()))

    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        started = time.perf_counter()
        result = run_sim(
            scenario,
            out=Path(tmp) / "sim.mcap",
            progress=progress,
            recorder_process=requested,
        )
        wall_s = time.perf_counter() - started
    first, last = min(marks), max(marks)
    (t0, c0, r0), (t1, c1, r1) = marks[first], marks[last]
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {
        "agents": agents,
        "steps": last - first,
        "startup_s": t0 - started,
        "steps_per_s": (last - first) / (t1 - t0),
        "cpu_ms_per_step": (c1 - c0 + r1 - r0) / (last - first) * 1e3,
        "main_cpu_ms_per_step": (c1 - c0) / (last - first) * 1e3,
        "recorder_process": in_a_process,
        # the largest waited-for child's: the recorder process (None when it records inline)
        "recorder_peak_rss_mb": (
            resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024 if in_a_process else None
        ),
        "wall_s": wall_s,
        "peak_rss_mb": peak_mb,
        "rss_per_agent_mb": peak_mb / agents,
        "published": result.summary.messages.published,
        "load_1min": os.getloadavg()[0],
    }


def side_by_side(reference: Path, agents: int, steps: int, reps: int) -> None:
    """The reference tree and this one alternately, ``reps`` runs each; the medians."""
    argv = ["-m", "benchmarks.bench_sim_large", "--agents", str(agents), "--steps", str(steps)]
    rows: dict[str, list[dict[str, Any]]] = {}
    print(f"swarm sim, N={agents}, dmpc, side by side ({reps} runs each, alternately)")
    print("tree       rep  steps/s  CPU ms/step  startup s  peak RSS MB  load")
    for rep in range(reps):
        for name, tree in trees(reference):
            m = json_in(tree, [*argv, "--json"])
            rows.setdefault(name, []).append(m)
            print(
                f"{name:9s}  {rep:3d}  {m['steps_per_s']:7.3f}  {m['cpu_ms_per_step']:11.0f}"
                f"  {m['startup_s']:9.1f}  {m['peak_rss_mb']:11.0f}  {m['load_1min']:4.1f}"
            )
    for name, ms in rows.items():
        print(
            f"{name}: median {median([m['steps_per_s'] for m in ms]):.3f} steps/s,"
            f" {median([m['cpu_ms_per_step'] for m in ms]):.0f} ms CPU per step,"
            f" startup {median([m['startup_s'] for m in ms]):.1f} s,"
            f" peak RSS {median([m['peak_rss_mb'] for m in ms]):.0f} MB"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--reference", type=Path, help="a tree to alternate with this one")
    parser.add_argument("--reps", type=int, default=1, help="with --reference: runs per tree")
    parser.add_argument(
        "--recorder",
        choices=["auto", "process", "inline"],
        default="auto",
        help="record in a process of its own, in the sim's, or as swarm sim chooses (auto)",
    )
    args = parser.parse_args(argv)
    if args.agents < 1 or args.steps < 3:
        parser.error("--agents >= 1 and --steps >= 3")
    if args.reference is not None:
        side_by_side(args.reference, args.agents, args.steps, args.reps)
        return
    m = measure(args.agents, args.steps, recorder=args.recorder)
    if args.json:
        print(json.dumps(m))
        return
    where = (
        f"in a process of its own (peak RSS {m['recorder_peak_rss_mb']:.0f} MB)"
        if m["recorder_process"]
        else "in the sim's process"
    )
    print(
        f"swarm sim, N={m['agents']}, dmpc, recorder {where}, {m['steps']} steps measured:"
        f" {m['steps_per_s']:.2f} steps/s, {m['cpu_ms_per_step']:.0f} ms CPU per step"
        f" ({m['main_cpu_ms_per_step']:.0f} in the sim's process), startup"
        f" {m['startup_s']:.1f} s, peak RSS {m['peak_rss_mb']:.0f} MB"
        f" ({m['rss_per_agent_mb']:.3f} MB per agent), {m['published']} messages,"
        f" load {m['load_1min']:.1f}"
    )
    target = 2.0
    print(f"  target >= {target:g} steps/s: {'ok' if m['steps_per_s'] >= target else 'MISSED'}")


if __name__ == "__main__":
    main()
