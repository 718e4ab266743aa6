"""How the DMPC degrades under the issue's faults, and why: paper-8, 30 % vision loss + 0.2 s.

Run ``python -m benchmarks.bench_faults`` (``--seeds K``, default 12; ``--jobs J``; ``--steps S``,
default the scenario's 150; ``--quick`` for two seeds, three configurations and 80 steps, a smoke
run; ``--json``). Every figure of docs/faults.md, sections
"A delay-aware DMPC" and "Plans as a record", is printed here:

1. For each DMPC configuration, the last-5-s formation RMS (``formation_rms_last5_m``, as
   ``swarm sweep`` computes it) fault-free and under 30 % Bernoulli vision loss with 0.2 s of
   latency, over seeds 0..K-1: mean, median, min-max, and the ratio of the means (issue 4 asks
   for at most 2).
2. The two causes, on seed 0, fault-free: the followers' mean gain step |k(t) - k(t - Ts)|, and
   the leader's input - its change per step, and the RMS error of holding it (what the paper's
   estimator does with a late neighbour) or extrapolating it with its trend, over 3 steps (a
   0.2 s late measurement is about 3 steps old by the time it is used).
3. Why a record of the applied inputs and not the plans' predictions (seed 0, fault-free,
   communication mode): the RMS difference between the input an agent's plan of step k predicts
   for step k + 1 and the one it applies then, beside the change of its applied input per step.

Runs in-process (``swarm sim``'s runner, lockstep), in parallel worker processes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

SCENARIO = "paper-8"
FAULTS = {"faults.vision.loss_p": 0.3, "faults.vision.latency_s": 0.2}
CONFIGS: dict[str, dict[str, object]] = {
    "paper (w=0, difference, N=5)": {},
    "w=1": {"controller.dmpc.gain_change_weight": 1.0},
    "w=1, polynomial": {
        "controller.dmpc.gain_change_weight": 1.0,
        "estimator.method": "polynomial",
    },
    "w=1, N=10": {"controller.dmpc.gain_change_weight": 1.0, "controller.dmpc.horizon": 10},
    "w=1, polynomial, N=10": {
        "controller.dmpc.gain_change_weight": 1.0,
        "estimator.method": "polynomial",
        "controller.dmpc.horizon": 10,
    },
    "paper + plan record": {"controller.communication": True, "controller.plan_use": "record"},
    "w=1, poly, N=10 + record": {
        "controller.dmpc.gain_change_weight": 1.0,
        "estimator.method": "polynomial",
        "controller.dmpc.horizon": 10,
        "controller.communication": True,
        "controller.plan_use": "record",
    },
    "paper + record, plans late": {
        "controller.communication": True,
        "controller.plan_use": "record",
    },
}
PLANS_FAULTED_TOO = {"paper + record, plans late": {"faults.plan.loss_p": 0.3,
                                                    "faults.plan.latency_s": 0.2}}  # fmt: skip
"""Configurations whose faulted runs impair the plan links as well (as ``--dropout 0.3
--latency 0.2`` does): the record then never covers a measurement's age."""
QUICK_CONFIGS = ("paper (w=0, difference, N=5)", "w=1, polynomial, N=10", "paper + plan record")
DELAY_STEPS = 3
"""Steps over which the leader's input is held or extrapolated in part 2."""
LAST_STEPS = 50
"""Parts 2 and 3 look at the last 5 s of the flight (50 steps of Ts = 0.1 s), as the last-5-s
RMS of part 1 does."""
QUICK_STEPS = 80
"""``--quick``'s flights: long enough for a last 5 s after the first 3 s of settling."""


def _scenario(fields: dict[str, object], steps: int | None = None) -> Any:
    """paper-8 with the DMPC and ``fields``; ``steps`` of flight (None: the scenario's)."""
    from swarm.core import config as cfg

    length = {} if steps is None else {"time.steps": steps}
    return cfg.set_fields(
        cfg.load_scenario(SCENARIO),
        {"controller.kind": "dmpc", **length, **fields},
        source="bench",
    )


def _last5(job: tuple[dict[str, object], int | None, str]) -> float:
    """formation_rms_last5_m of one run (in a worker process)."""
    from swarm.run.sim import run_sim

    fields, steps, out = job
    metrics = run_sim(_scenario(fields, steps), out=Path(out)).summary.metrics
    Path(out).unlink()
    if metrics is None:
        raise RuntimeError(f"{out}: no truth recorded")
    return metrics.formation_rms_last5_m


def robustness(
    configs: list[str], seeds: int, jobs: int, tmp: Path, steps: int | None = None
) -> list[dict[str, Any]]:
    """Part 1: one row per configuration."""
    jobs_list: list[tuple[dict[str, object], int | None, str]] = []
    for name in configs:
        for seed in range(seeds):
            for faulted in (False, True):
                faults = {**FAULTS, **PLANS_FAULTED_TOO.get(name, {})} if faulted else {}
                fields = {**CONFIGS[name], "seed": seed, **faults}
                jobs_list.append((fields, steps, str(tmp / f"run{len(jobs_list)}.mcap")))
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        values = list(pool.map(_last5, jobs_list))
    rows = []
    for c, name in enumerate(configs):
        block = values[c * 2 * seeds : (c + 1) * 2 * seeds]
        free, fault = block[0::2], block[1::2]
        rows.append(
            {
                "config": name,
                "fault_free_m": _stats(free),
                "faulted_m": _stats(fault),
                "ratio_of_means": statistics.mean(fault) / statistics.mean(free),
            }
        )
    return rows


def _stats(values: list[float]) -> dict[str, Any]:
    return {
        "mean": statistics.mean(values),
        "median": statistics.median(values),
        "min": min(values),
        "max": max(values),
        "values": values,
    }


def causes(tmp: Path, steps: int | None = None) -> list[dict[str, Any]]:
    """Part 2, on seed 0 without faults, for the paper's DMPC and with w = 1."""
    from swarm.core.messages import Telemetry, Truth
    from swarm.recording.writer import read_recording
    from swarm.run.sim import run_sim

    rows = []
    for name in ("paper (w=0, difference, N=5)", "w=1"):
        out = tmp / "causes.mcap"
        run_sim(_scenario({**CONFIGS[name], "seed": 0}, steps), out=out)
        messages = [m for _, _, m in read_recording(out).messages]
        gains: dict[int, list[list[float]]] = {}
        for m in messages:
            if isinstance(m, Telemetry) and m.agent != 1 and m.gains:
                gains.setdefault(m.agent, []).append(list(m.gains[:2]))
        gain_step = float(
            np.mean([np.abs(np.diff(np.asarray(g), axis=0)).mean() for g in gains.values()])
        )
        u = np.array([m.inputs_mps2[0] for m in messages if isinstance(m, Truth)])[
            _last_5s_start(steps) :
        ]
        d = DELAY_STEPS
        held = u[d:] - u[:-d]  # u(k - d) held as the estimate of u(k)
        trend = u[d + 1 :] - (u[1:-d] + d * (u[1:-d] - u[: -d - 1]))  # extrapolated linearly
        rows.append(
            {
                "config": name,
                "follower_gain_step": gain_step,
                "leader_du_rms_mps2": _rms(np.diff(u, axis=0)),
                "leader_hold_error_mps2": _rms(held),
                "leader_extrapolation_error_mps2": _rms(trend),
            }
        )
        out.unlink()
    return rows


def plan_consistency(tmp: Path, steps: int | None = None) -> list[dict[str, Any]]:
    """Part 3: for the leader and a follower of each row, the plan's one-step prediction error."""
    from swarm.core.messages import Plan
    from swarm.recording.writer import read_recording
    from swarm.run.sim import run_sim

    out = tmp / "plans.mcap"
    run_sim(_scenario({**CONFIGS["paper + plan record"], "seed": 0}, steps), out=out)
    plans = {
        (m.agent, m.step): np.asarray(m.inputs_mps2)
        for _, _, m in read_recording(out).messages
        if isinstance(m, Plan)
    }
    out.unlink()
    window = range(_last_5s_start(steps), max(step for _, step in plans))  # the last 5 s
    rows = []
    for agent in (1, 3, 6):
        ahead = [plans[agent, k][1] - plans[agent, k + 1][0] for k in window]
        change = [plans[agent, k + 1][0] - plans[agent, k][0] for k in window]
        rows.append(
            {"agent": agent, "plan_ahead_error_mps2": _rms(np.array(ahead)),
             "applied_change_mps2": _rms(np.array(change))}
        )  # fmt: skip
    return rows


def _last_5s_start(steps: int | None) -> int:
    """The first step of the flight's last 5 s (step 100 of paper-8's 150)."""
    return (steps if steps is not None else _scenario({}).time.steps) - LAST_STEPS


def _rms(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.sqrt(np.mean(x**2, axis=0))]


def _print(
    robust: list[dict[str, Any]],
    why: list[dict[str, Any]],
    plans: list[dict[str, Any]],
    seeds: int,
) -> None:
    print(
        f"{SCENARIO}, dmpc: last-5-s formation RMS (m), seeds 0-{seeds - 1}; faulted = 30 % "
        "Bernoulli vision loss + 0.2 s latency"
    )
    head = f"{'configuration':<30} {'':>8} {'mean':>7} {'median':>7} {'min':>7} {'max':>7}"
    print(head + f" {'ratio':>6}")
    for row in robust:
        for key, label in (("fault_free_m", "free"), ("faulted_m", "faulted")):
            s = row[key]
            ratio = f" {row['ratio_of_means']:6.2f}" if key == "faulted_m" else ""
            name = row["config"] if key == "fault_free_m" else ""
            print(
                f"{name:<30} {label:>8} {s['mean']:7.4f} {s['median']:7.4f} {s['min']:7.4f} "
                f"{s['max']:7.4f}{ratio}"
            )
    print("(ratio = mean faulted / mean fault-free; issue 4 asks for <= 2)")
    print()
    print(
        f"why, seed 0 fault-free: followers' mean gain step; leader input (x, y, z) m/s^2: its "
        f"change per step, the RMS error of holding it / extrapolating it over {DELAY_STEPS} steps"
    )
    for row in why:
        fmt = " ".join(f"{v:.3f}" for v in row["leader_du_rms_mps2"])
        hold = " ".join(f"{v:.3f}" for v in row["leader_hold_error_mps2"])
        trend = " ".join(f"{v:.3f}" for v in row["leader_extrapolation_error_mps2"])
        print(
            f"{row['config']:<30} gain step {row['follower_gain_step']:.3f} | du {fmt} | "
            f"hold {hold} | extrapolate {trend}"
        )
    print()
    print(
        "plans, seed 0 fault-free, paper + plan record (x, y, z) m/s^2: the plan of step k's "
        "input for k + 1 minus the one applied then | the applied input's change per step"
    )
    for row in plans:
        ahead = " ".join(f"{v:.3f}" for v in row["plan_ahead_error_mps2"])
        change = " ".join(f"{v:.3f}" for v in row["applied_change_mps2"])
        print(f"agent {row['agent']}: plan ahead {ahead} | applied change {change}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.bench_faults", description=(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("--seeds", type=int, default=12, help="seeds 0..K-1 (default 12)")
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--steps", type=int, default=None, help="steps of each flight")
    parser.add_argument(
        "--quick", action="store_true", help=f"2 seeds, 3 configurations, {QUICK_STEPS} steps"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    seeds = 2 if args.quick else args.seeds
    configs = list(QUICK_CONFIGS) if args.quick else list(CONFIGS)
    steps = args.steps if args.steps is not None or not args.quick else QUICK_STEPS
    if steps is not None and steps <= LAST_STEPS:
        parser.error(f"--steps must be above {LAST_STEPS} (the last 5 s are measured)")
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench-faults-") as tmp:
        robust = robustness(configs, seeds, max(args.jobs, 1), Path(tmp), steps)
        why = causes(Path(tmp), steps)
        plans = plan_consistency(Path(tmp), steps)
    wall = time.perf_counter() - started
    if args.json:
        json.dump(
            {"benchmark": "faults", "seeds": seeds, "steps": steps, "robustness": robust,
             "causes": why, "plans": plans, "wall_s": wall},
            sys.stdout,
        )  # fmt: skip
        sys.stdout.write("\n")
        return
    _print(robust, why, plans, seeds)
    print(f"({len(configs) * seeds * 2 + 3} runs, {wall:.0f} s)")


if __name__ == "__main__":
    main()
