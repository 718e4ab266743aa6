"""Where a ``swarm run``'s startup goes: the CPU each process has spent when the first step
begins (issue 16: ``swarm run --agents 64`` started in under 5 s).

``python -m benchmarks.startup_costs --agents 64 --reps 2``: lockstep paper-straight with the
DMPC and the launcher's default packing, a few steps; at the world's first step the CPU time
(user + system, every thread, from /proc) of each child and of this process (the launcher) is
read. ``--reference TREE`` alternates the run between TREE and this tree (each in a fresh
interpreter with its tree first on ``PYTHONPATH``, as :mod:`benchmarks.bench_ab`). Startup is
launch to step 0 as the run summary counts it; "CPU / 2 cores" is what the
processes' start costs on this machine at best, the rest of the startup is waiting (presence,
the load of other work).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import benchmarks.process_watch as watch
from benchmarks.runtime_layouts import cores, scenario_for
from swarm.run.launcher import Child, RunOptions, run_distributed


def measure(agents: int, steps: int, controller: str) -> dict[str, Any]:
    """One run: its startup and each role's CPU at the first step."""
    # The tree under test's reader of /proc (a reference tree from before its rename has it
    # under its private name).
    process_cpu_s = getattr(watch, "process_cpu_s", None) or getattr(watch, "_process_cpu_s", None)
    scenario = scenario_for(agents, steps=steps, controller=controller)
    children: list[Child] = []
    at_first: dict[str, float | None] = {}
    own0 = sum(os.times()[:2])

    def progress(step: int, _total: int) -> None:
        if not at_first:
            at_first.update({c.role: process_cpu_s(c.pid) for c in children})
            at_first["launcher"] = sum(os.times()[:2]) - own0

    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        result = run_distributed(
            scenario,
            out=Path(tmp) / "run.mcap",
            options=RunOptions(time_mode="lockstep", run_id=f"st-{uuid.uuid4().hex[:8]}"),
            progress=progress,
            on_spawned=children.extend,
        )
    agents_cpu = [v for role, v in at_first.items() if role.startswith("agent") and v is not None]
    return {
        "startup_s": result.summary.startup_s,
        "exit": result.exit_code,
        "world": at_first.get("world"),
        "recorder": at_first.get("recorder"),
        "agent_procs": len(agents_cpu),
        "agent_mean": statistics.fmean(agents_cpu) if agents_cpu else None,
        "agents": sum(agents_cpu),
        "launcher": at_first.get("launcher"),
        "load": os.getloadavg()[0],
    }


def measure_in(tree: Path, args: argparse.Namespace) -> dict[str, Any]:
    """One :func:`measure` in a fresh interpreter importing ``tree`` first (this file, the
    rest from ``tree``: a reference tree need not have it, nor benchmarks/trees.py)."""
    from benchmarks.trees import json_in

    argv = [str(Path(__file__).resolve()), "--agents", str(args.agents), "--steps", str(args.steps)]
    return json_in(tree, [*argv, "--controller", args.controller, "--json"])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agents", type=int, default=64)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--controller", default="dmpc")
    parser.add_argument("--reps", type=int, default=1)
    parser.add_argument("--reference", type=Path, help="a tree to alternate with this one")
    parser.add_argument("--json", action="store_true", help="one run, one JSON object")
    args = parser.parse_args(argv)
    if args.json:
        print(json.dumps(measure(args.agents, args.steps, args.controller)))
        return
    from benchmarks.trees import median, trees

    order = trees(args.reference)
    print(
        f"swarm run startup, N={args.agents}, {args.controller}, default packing; CPU s spent by"
        " each process at the first step"
    )
    print(
        "tree       rep  startup s  exit   world  recorder  agents (procs, mean)  launcher"
        "  CPU/cores  load"
    )
    startups: dict[str, list[float]] = {name: [] for name, _ in order}
    for rep in range(args.reps):
        for name, tree in order:
            began = time.perf_counter()
            m = measure_in(tree, args)
            startups[name].append(m["startup_s"] or float("nan"))
            total = sum(m[k] or 0.0 for k in ("world", "recorder", "agents", "launcher"))
            print(
                f"{name:9s}  {rep:3d}  {m['startup_s'] or float('nan'):9.2f}  {m['exit']:4d}"
                f"  {m['world'] or 0:6.2f}"
                f"  {m['recorder'] or 0:8.2f}  {m['agents']:6.2f} ({m['agent_procs']}, "
                f"{m['agent_mean'] or 0:.2f})      {m['launcher'] or 0:8.2f}"
                f"  {total / cores():9.2f}"
                f"  {m['load']:4.1f}   ({time.perf_counter() - began:.0f} s)"
            )
    for name, values in startups.items():
        print(f"{name}: median startup {median(values):.2f} s over {len(values)} runs")


if __name__ == "__main__":
    main()
