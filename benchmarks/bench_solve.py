"""Controller solve time per agent-step: backstepping, ACO DMPC and QP on recorded problems.

Run ``python -m benchmarks.bench_solve`` (``--json`` for one JSON object, ``--quick`` for a short
version). Two measurements:

1. ``controller.solve(problem)`` alone, on every problem the agents of paper-straight,
   paper-turn and paper-8 (150 steps, DMPC in the loop) handed to their controllers
   (benchmarks/problems.py: 2400 instances). Each controller is built as AgentLogic builds it
   (``make_controller`` with the scenario's ControllerConfig and the agent's seeded generator),
   one fresh controller per agent, fed that agent's problems in step order, so the DMPC replays
   its closed-loop warm starts exactly; a few untimed solves warm up each controller kind first.
2. The whole ``AgentLogic.step`` (estimation + problem + solve), from the telemetry of
   ``swarm.run.sim.run_sim`` (``summary.metrics.solve_ms``) on paper-straight and paper-8 with
   each controller in the loop.

Wall-clock ms on this machine, with whatever else it is running; the garbage collector is left on.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from agents.agent import agent_rng
from agents.controllers import make_controller
from agents.interface import Controller
from benchmarks.problems import (
    PAPER_SCENARIOS,
    RecordedProblem,
    progress_printer,
    record,
    scenario_for,
)
from swarm.core import config as cfg
from swarm.run.sim import run_sim

CONTROLLERS = ("backstepping", "dmpc", "qp")
SIM_SCENARIOS = ("paper-straight", "paper-8")
QUICK_STEPS = 10
TS_BUDGET_MS = 100.0
"""The paper's control period Ts: the hard real-time budget of one agent step."""
TARGETS_MS = {"p50": 1.0, "p99": 3.0}
"""ACO DMPC per agent-step targets."""
AIM_P50_MS = 0.5


def _controller(scenario: cfg.Scenario, kind: str, agent: int) -> Controller:
    """The controller ``kind`` as AgentLogic would build it for ``agent`` of ``scenario``."""
    config = msgspec.structs.replace(scenario.controller, kind=kind)
    return make_controller(config, rng=agent_rng(scenario.seed, agent))


def stats_ms(samples_ms: Sequence[float]) -> dict[str, float | int]:
    a = np.asarray(samples_ms, dtype=np.float64)
    return {
        "n": int(a.size),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


def time_solves(
    recorded: Sequence[RecordedProblem], kind: str, *, warmup: int, passes: int
) -> tuple[list[float], int]:
    """Solve time (ms) of each recorded problem, and how many results replay exactly.

    Each of ``passes`` passes builds fresh controllers and solves every agent's problems in step
    order; an instance's time is its median over the passes (which keeps a scheduler hiccup of
    this shared machine out of p99 and max unless it recurs). A result replays exactly when its
    cost equals the one recorded in closed loop (expected for every instance when ``kind`` is
    the controller that ran, since the fresh DMPC sees the same problems with the same
    generator).
    """
    groups: dict[tuple[str, int], list[int]] = {}
    for i, r in enumerate(recorded):
        groups.setdefault((r.scenario.name, r.agent), []).append(i)
    warmed: set[str] = set()
    for r in recorded:
        if r.scenario.name not in warmed:
            warmed.add(r.scenario.name)
            throwaway = _controller(r.scenario, kind, r.agent)
            for _ in range(warmup):
                throwaway.solve(r.problem)
    times = np.zeros((passes, len(recorded)))
    identical = 0
    report = progress_printer(f"solve {kind}", passes * len(recorded))
    done = 0
    for p in range(passes):
        for indices in groups.values():
            first = recorded[indices[0]]
            controller = _controller(first.scenario, kind, first.agent)
            for i in indices:
                r = recorded[i]
                started = time.perf_counter()
                result = controller.solve(r.problem)
                times[p, i] = (time.perf_counter() - started) * 1e3
                if p == 0:
                    identical += int(result.cost == r.result.cost)
                done += 1
                report(done)
    return [float(t) for t in np.median(times, axis=0)], identical


def agent_step_times(scenario_name: str, kind: str, *, steps: int | None) -> dict[str, Any]:
    """run_sim of one scenario with ``kind`` in the loop: its AgentLogic.step percentiles."""
    scenario = scenario_for(scenario_name, controller=kind, steps=steps)
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_sim(scenario, out=Path(tmp) / "bench.mcap").summary
    if summary.metrics is None:
        raise RuntimeError(f"{scenario_name}: no truth recorded")
    solve = summary.metrics.solve_ms
    return {
        "scenario": scenario_name,
        "controller": kind,
        "n": scenario.n_agents * scenario.time.steps,
        "p50_ms": solve.p50,
        "p99_ms": solve.p99,
        "max_ms": solve.max,
        "wall_time_s": summary.wall_time_s,
    }


def run(*, quick: bool, warmup: int, passes: int) -> dict[str, Any]:
    """All figures of the benchmark as one JSON-ready object."""
    scenarios = SIM_SCENARIOS if quick else PAPER_SCENARIOS
    steps = QUICK_STEPS if quick else None
    recorded = record(scenarios, controller="dmpc", steps=steps, progress=True)
    solve: dict[str, Any] = {}
    by_scenario: dict[str, dict[str, Any]] = {name: {} for name in scenarios}
    replay: dict[str, int] = {}
    for kind in CONTROLLERS:
        times, identical = time_solves(recorded, kind, warmup=warmup, passes=passes)
        solve[kind] = stats_ms(times)
        replay[kind] = identical
        for name in scenarios:
            own = [t for t, r in zip(times, recorded, strict=True) if r.scenario.name == name]
            by_scenario[name][kind] = stats_ms(own)
    agent_step = []
    for name in SIM_SCENARIOS:
        for kind in CONTROLLERS:
            print(f"run_sim {name} {kind}", file=sys.stderr)
            agent_step.append(agent_step_times(name, kind, steps=steps))
    dmpc_steps = [row for row in agent_step if row["controller"] == "dmpc"]
    worst_step = {f"{q}_ms": max(row[f"{q}_ms"] for row in dmpc_steps) for q in ("p50", "p99")}
    checks = {
        "solve_p50_le_1ms": solve["dmpc"]["p50_ms"] <= TARGETS_MS["p50"],
        "solve_p99_le_3ms": solve["dmpc"]["p99_ms"] <= TARGETS_MS["p99"],
        "solve_p50_le_aim_0.5ms": solve["dmpc"]["p50_ms"] <= AIM_P50_MS,
        "agent_step_p50_le_1ms": worst_step["p50_ms"] <= TARGETS_MS["p50"],
        "agent_step_p99_le_3ms": worst_step["p99_ms"] <= TARGETS_MS["p99"],
        "agent_step_p50_le_aim_0.5ms": worst_step["p50_ms"] <= AIM_P50_MS,
        "all_max_within_ts": max(
            [s["max_ms"] for s in solve.values()] + [row["max_ms"] for row in agent_step]
        )
        <= TS_BUDGET_MS,
    }
    return {
        "benchmark": "controller_solve",
        "quick": quick,
        "scenarios": list(scenarios),
        "problems": len(recorded),
        "warmup": warmup,
        "passes": passes,
        "solve": solve,
        "solve_by_scenario": by_scenario,
        "dmpc_replay_identical": replay["dmpc"],
        "agent_step": agent_step,
        "dmpc_agent_step_worst": worst_step,
        "targets": {
            "dmpc_p50_ms": TARGETS_MS["p50"],
            "dmpc_p99_ms": TARGETS_MS["p99"],
            "dmpc_aim_p50_ms": AIM_P50_MS,
            "ts_budget_ms": TS_BUDGET_MS,
        },
        "checks": checks,
    }


def _print_table(out: dict[str, Any]) -> None:
    names = ", ".join(out["scenarios"])
    print(
        f"controller.solve per agent-step, ms: {out['problems']} recorded problems ({names}),"
        f" fresh controllers per agent, median of {out['passes']} passes,"
        f" {out['warmup']} warm-up solves"
    )
    print(
        f"{'controller':<13} {'scenario':<15} {'n':>5} {'p50':>8} {'p99':>8} {'max':>8} {'mean':>8}"
    )
    rows: list[tuple[str, str, dict[str, Any]]] = []
    for kind in CONTROLLERS:
        rows.append((kind, "all", out["solve"][kind]))
        rows.extend((kind, name, out["solve_by_scenario"][name][kind]) for name in out["scenarios"])
    for kind, name, s in rows:
        print(
            f"{kind:<13} {name:<15} {s['n']:>5} {s['p50_ms']:8.3f} {s['p99_ms']:8.3f}"
            f" {s['max_ms']:8.3f} {s['mean_ms']:8.3f}"
        )
    print(
        f"dmpc replay of the recorded closed loop: {out['dmpc_replay_identical']}/{out['problems']}"
        " costs identical"
    )
    print()
    print("AgentLogic.step (estimation + solve) per agent-step, ms, from swarm.run.sim.run_sim")
    head = f"{'scenario':<15} {'controller':<13} {'n':>5} {'p50':>8} {'p99':>8} {'max':>8}"
    print(f"{head} {'wall s':>7}")
    for row in out["agent_step"]:
        print(
            f"{row['scenario']:<15} {row['controller']:<13} {row['n']:>5} {row['p50_ms']:8.3f}"
            f" {row['p99_ms']:8.3f} {row['max_ms']:8.3f} {row['wall_time_s']:7.2f}"
        )
    print()
    t, c = out["targets"], out["checks"]
    solve, step = out["solve"]["dmpc"], out["dmpc_agent_step_worst"]

    def verdict(ok: bool) -> str:
        return "ok" if ok else "MISSED"

    print("targets, ACO DMPC per agent-step (agent step: the worse of the run_sim scenarios)")
    print(f"{'target':<20} {'solve ms':>9} {'':<6} {'agent step ms':>13}")
    for prefix, q, limit, key in (
        ("", "p50", t["dmpc_p50_ms"], "p50_le_1ms"),
        ("", "p99", t["dmpc_p99_ms"], "p99_le_3ms"),
        ("aim: ", "p50", t["dmpc_aim_p50_ms"], "p50_le_aim_0.5ms"),
    ):
        label = f"{prefix}{q} <= {limit:g} ms"
        print(
            f"{label:<20} {solve[f'{q}_ms']:9.3f} {verdict(c[f'solve_{key}']):<6}"
            f" {step[f'{q}_ms']:13.3f} {verdict(c[f'agent_step_{key}'])}"
        )
    print(
        f"budget: the paper's Ts = {t['ts_budget_ms']:g} ms; every max above is within it:"
        f" {verdict(c['all_max_within_ts'])}"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"paper-straight and paper-8 at {QUICK_STEPS} steps only",
    )
    parser.add_argument("--warmup", type=int, default=None, help="untimed solves per kind")
    parser.add_argument(
        "--passes", type=int, default=None, help="timed passes; each instance's median is kept"
    )
    args = parser.parse_args(argv)
    warmup = args.warmup if args.warmup is not None else (3 if args.quick else 20)
    passes = args.passes if args.passes is not None else (1 if args.quick else 3)
    out = run(quick=args.quick, warmup=warmup, passes=passes)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return
    _print_table(out)


if __name__ == "__main__":
    main()
