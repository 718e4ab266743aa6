"""A sweep on a Dask LocalCluster against the local process pool: ``--cluster local:2`` vs
``--jobs 2`` (docs/sweeps.md).

Run ``python -m benchmarks.bench_sweep_cluster`` (``--json`` for one JSON object, ``--quick``
for 8 runs of 10 steps, one rep). The sweep is ``swarm sweep paper-straight --grid
dropout=0,0.05,...,0.25 --seeds 8 --steps 100`` (48 runs of 10 s of flight; ``--steps N``
for longer runs), each as a
``python -m cli`` child process in a fresh directory, ``--reps`` times per mode in turn (jobs,
cluster, jobs, cluster, ...: a drift in the machine's load hits both alike). The figure is the
wall time of the whole command (imports, the pool's or the cluster's start and stop, the runs,
the summary and the plots), the median per mode, and the ratio cluster / jobs; also each
pair's ratio, and the CPU time of the command with its workers (less sensitive than wall time
to the other work of a shared machine). Target (issue 15): within 10 % (ratio <= 1.10). Each
sweep must finish with no failed run, and the two modes must give every run the same metrics
(the same trajectories). numba's kernels are compiled once before (``python -m
swarm.run.kernels``). Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

SCENARIO = "paper-straight"
TARGET_RATIO = 1.10
MODES: dict[str, tuple[str, ...]] = {"jobs": ("--jobs", "2"), "cluster": ("--cluster", "local:2")}
METRICS = ("formation_rms_m", "formation_rms_last5_m", "iae_m_s", "control_tv")
"""Columns that depend on the trajectory alone (not on timing)."""
_REPO = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    path = os.pathsep.join([str(_REPO), os.environ.get("PYTHONPATH", "")])
    return os.environ | {"PYTHONPATH": path}


def _children_cpu_s() -> float:
    """User + system CPU of every finished descendant waited for (the command, and the pool's
    or the cluster's workers, which it waits for)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _sweep(
    mode: str, *, dropouts: list[float], seeds: int, steps: int, out: Path
) -> dict[str, Any]:
    grid = "dropout=" + ",".join(f"{d:g}" for d in dropouts)
    args = [sys.executable, "-m", "cli", "sweep", SCENARIO, "--grid", grid]
    args += ["--seeds", str(seeds), "--steps", str(steps), "--out", str(out), "--json"]
    started = time.perf_counter()
    cpu_before = _children_cpu_s()
    done = subprocess.run(
        [*args, *MODES[mode]], cwd=_REPO, env=_env(), capture_output=True, text=True, check=False
    )
    wall_s = time.perf_counter() - started
    cpu_s = _children_cpu_s() - cpu_before
    if done.returncode != 0:
        raise SystemExit(f"{mode}: swarm sweep exited {done.returncode}:\n{done.stderr}")
    report = json.loads(done.stdout)
    rows = json.loads((out / "summary.json").read_text())
    metrics = {r["run"]: [r.get(m) for m in METRICS] for r in rows}
    load = os.getloadavg()[0]
    print(
        f"  {mode:<8} {report['runs']} runs in {wall_s:6.1f} s, CPU {cpu_s:6.1f} s "
        f"(load average {load:.1f})",
        file=sys.stderr,
    )
    return {
        "mode": mode,
        "wall_s": wall_s,
        "cpu_s": cpu_s,
        "load_1min": load,
        "failed": report["failed"],
        "metrics": metrics,
    }


def run(*, runs_per_seed: int, seeds: int, steps: int, reps: int) -> dict[str, Any]:
    dropouts = [round(0.05 * i, 2) for i in range(runs_per_seed)]
    subprocess.run([sys.executable, "-m", "swarm.run.kernels"], cwd=_REPO, env=_env(), check=True)
    trials: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench-sweep-cluster-") as tmp:
        for rep in range(reps):
            for mode in MODES:
                out = Path(tmp) / f"{mode}-{rep}"
                trials.append(_sweep(mode, dropouts=dropouts, seeds=seeds, steps=steps, out=out))
    wall = {m: statistics.median(t["wall_s"] for t in trials if t["mode"] == m) for m in MODES}
    cpu = {m: statistics.median(t["cpu_s"] for t in trials if t["mode"] == m) for m in MODES}
    pairs = [trials[i + 1]["wall_s"] / trials[i]["wall_s"] for i in range(0, len(trials) - 1, 2)]
    reference = trials[0]["metrics"]
    return {
        "scenario": SCENARIO,
        "runs": len(dropouts) * seeds,
        "steps": steps,
        "reps": reps,
        "wall_s": [{k: t[k] for k in ("mode", "wall_s", "cpu_s", "load_1min")} for t in trials],
        "jobs_median_s": wall["jobs"],
        "cluster_median_s": wall["cluster"],
        "ratio": wall["cluster"] / wall["jobs"],
        "pair_ratios": pairs,
        "jobs_cpu_median_s": cpu["jobs"],
        "cluster_cpu_median_s": cpu["cluster"],
        "cpu_ratio": cpu["cluster"] / cpu["jobs"],
        "target_ratio": TARGET_RATIO,
        "all_ok": all(t["failed"] == 0 for t in trials),
        "metrics_equal": all(t["metrics"] == reference for t in trials),
    }


def _print(result: dict[str, Any]) -> None:
    print(
        f"swarm sweep {result['scenario']}: {result['runs']} runs of {result['steps']} steps, "
        f"median of {result['reps']} per mode"
    )
    print(
        f"  --jobs 2           {result['jobs_median_s']:7.1f} s wall "
        f"{result['jobs_cpu_median_s']:7.1f} s CPU"
    )
    print(
        f"  --cluster local:2  {result['cluster_median_s']:7.1f} s wall "
        f"{result['cluster_cpu_median_s']:7.1f} s CPU"
    )
    pairs = " ".join(f"{r:.3f}" for r in result["pair_ratios"])
    print(f"  cluster/jobs of each pair (wall): {pairs}")
    print(f"  ratio cluster/jobs (CPU) {result['cpu_ratio']:7.3f}")
    print(
        f"  ratio cluster/jobs {result['ratio']:7.3f} (target <= {result['target_ratio']:.2f}); "
        f"every run ok: {'yes' if result['all_ok'] else 'NO'}; "
        f"same metrics: {'yes' if result['metrics_equal'] else 'NO'}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument("--steps", type=int, default=100, help="steps per run (default 100)")
    parser.add_argument("--quick", action="store_true", help="8 runs of 10 steps, 1 rep")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.quick:
        result = run(runs_per_seed=2, seeds=4, steps=10, reps=1)
    else:
        result = run(runs_per_seed=6, seeds=8, steps=args.steps, reps=args.reps)
    if args.json:
        print(json.dumps(result))
    else:
        _print(result)


if __name__ == "__main__":
    main()
