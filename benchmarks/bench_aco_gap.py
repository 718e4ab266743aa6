"""Optimality gap of the ACO (Algorithm II) on recorded problems, and its distance to the QP.

Run ``python -m benchmarks.bench_aco_gap`` (``--json`` for one JSON object, ``--quick`` for a
short version, ``--instances N`` for a deterministic sample). The instances are the problems the
agents of paper-straight, paper-turn and paper-8 (150 steps, DMPC in the loop) handed to their
controllers (benchmarks/problems.py: 2400 of them).

- Reference optimum, over the ACO's own decision variables: one (k1, k2) pair repeated over the
  horizon in the box [gain_min, gain_max]^2 of the scenario's DmpcConfig, with exactly the cost
  the DmpcController minimises (eq. 12 along ``rollout`` of the nonlinear prediction). A dense
  grid in one batched rollout, then Nelder-Mead (bounded) from the best few grid points; the
  best point found is the reference.
- ACO, two ways: 'closed-loop' is the cost the controller returned when it ran (warm-started
  from the previous step's best); 'cold' is a fresh DmpcController per instance (its warm start
  is then only the fixed backstepping gains), seeded per instance. The fixed gains themselves
  (Algorithm I) are shown for scale.
- Gap = (J - J_ref) / max(J_ref, tiny). Negative gaps mean the "reference" was not optimal.
- Against the QP: J_qp = CondensedQp.cost(U_qp), the exact optimum of the linearised condensed
  model over all input sequences, and J_lin(U) = CondensedQp.cost(U) of the plans above on the
  same quadratic; ratio (J_lin(U) - J_qp) / J_qp.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from agents.controllers import cost_weights, make_controller
from agents.prediction import CostWeights, Prediction, Rollout, TrackingProblem, predict, rollout
from agents.qp import CondensedQp, QpError, condense, solve_condensed
from benchmarks.problems import (
    PAPER_SCENARIOS,
    RecordedProblem,
    progress_printer,
    record,
    sample,
)
from swarm.core.config import DmpcConfig
from swarm.core.frames import FloatArray

GRID = 160
"""Grid points per gain of the reference search (GRID^2 rollouts in one batch). The cost is
rugged near the box's edges (saturation, the heading wrap): on 600 instances 80 x 80 with 3
starts left 7 references more than 0.1 % above the best point any setting found, 160 x 160
with 5 starts none."""
STARTS = 5
"""Nelder-Mead polishes from this many of the best grid points."""
TINY = 1e-9
"""Floor of the denominator of relative gaps (costs are O(1e-3) to O(1e3))."""
TIE = 1e-9
"""A relative gap below -TIE counts as beating the reference. Smaller differences are
rounding: the law uses only k1 + k2 and k1 k2, so (k1, k2) and (k2, k1) tie up to an ulp."""
FEASIBLE_TOL = 1e-9
"""Slack on the QP's constraints when checking whether a plan satisfies them."""
WITHIN = (0.01, 0.05)
TARGET_WITHIN_5PCT = 0.90
WORST = 8
"""Instances with the largest closed-loop gaps listed in the output."""
QUICK_STEPS = 10
QUICK_SCENARIOS = ("paper-straight",)
QP_NOTE = (
    "The QP is optimal on the linearised model over all input sequences; the ACO searches only"
    " the input sequences the backstepping law generates from one (k1, k2) pair, on the"
    " nonlinear prediction. J_lin(U_aco) > J_qp is the price of the paper's parametrisation"
    " plus model mismatch, not a solver error."
)


def pair_rollout(
    problem: TrackingProblem, prediction: Prediction, weights: CostWeights, pairs: FloatArray
) -> Rollout:
    """Rollout of (m, 2) gain pairs, each repeated over the horizon.

    The same sequences as DmpcController._gain_sequences builds with gains_per_step = False,
    so the cost is bit for bit the one the ACO minimises.
    """
    horizon = prediction.ref_each.shape[0] - 1
    k1 = np.repeat(pairs[:, 0:1], horizon, axis=1)
    k2 = np.repeat(pairs[:, 1:2], horizon, axis=1)
    return rollout(problem, prediction, weights, k1, k2)


@dataclass(frozen=True)
class Reference:
    gains: FloatArray  # (2,) best (k1, k2)
    cost: float  # its cost, the reference optimum J_ref
    grid_cost: float  # the best grid point's cost (before polishing)
    plan_mps2: FloatArray  # (N, 3) the inputs the best pair generates


def reference_optimum(
    problem: TrackingProblem,
    dmpc: DmpcConfig,
    weights: CostWeights,
    *,
    grid: int = GRID,
    starts: int = STARTS,
) -> Reference:
    """Best (k1, k2) in [gain_min, gain_max]^2: dense grid, then bounded Nelder-Mead polishes."""
    prediction = predict(problem, dmpc.horizon)
    axis = np.linspace(dmpc.gain_min, dmpc.gain_max, grid)
    pairs = np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    grid_cost = pair_rollout(problem, prediction, weights, pairs).cost
    order = np.argsort(grid_cost, kind="stable")
    best_x, best_cost = pairs[order[0]], float(grid_cost[order[0]])
    bounds = [(dmpc.gain_min, dmpc.gain_max)] * 2

    def cost(x: FloatArray) -> float:
        return float(pair_rollout(problem, prediction, weights, x[None, :]).cost[0])

    for i in order[:starts]:
        found = minimize(
            cost,
            pairs[i],
            method="Nelder-Mead",
            bounds=bounds,
            options={"xatol": 1e-6, "fatol": 1e-12, "maxiter": 400},
        )
        x = np.clip(np.asarray(found.x, dtype=np.float64), dmpc.gain_min, dmpc.gain_max)
        c = cost(x)
        if c < best_cost:
            best_x, best_cost = x, c
    plan = pair_rollout(problem, prediction, weights, best_x[None, :]).inputs_mps2[0]
    return Reference(
        gains=best_x, cost=best_cost, grid_cost=float(grid_cost[order[0]]), plan_mps2=plan
    )


def _instance_rng(r: RecordedProblem) -> np.random.Generator:
    """A generator per instance for the cold ACO (stream 3 of the run seed)."""
    return np.random.default_rng(
        np.random.SeedSequence(r.scenario.seed, spawn_key=(3, r.agent, r.step))
    )


def relative(values: FloatArray, reference: FloatArray) -> FloatArray:
    result: FloatArray = (values - reference) / np.maximum(reference, TINY)
    return result


def gap_stats(gap: FloatArray) -> dict[str, float | int]:
    stats: dict[str, float | int] = {"n": int(gap.size)}
    for w in WITHIN:
        stats[f"within_{round(100 * w)}pct"] = float(np.mean(gap <= w))
    stats.update(
        median=float(np.median(gap)),
        p90=float(np.percentile(gap, 90)),
        max=float(gap.max()),
        min=float(gap.min()),
        beat_reference=int(np.sum(gap < -TIE)),
    )
    return stats


def ratio_stats(ratio: FloatArray, feasible: FloatArray) -> dict[str, float | int]:
    """Distribution of (J_lin(U) - J_qp) / J_qp; ``feasible`` (0/1) marks plans meeting every
    QP constraint, so a plan below J_qp that is feasible would be a QP solver error."""
    below = ratio < -TIE
    return {
        "n": int(ratio.size),
        "median": float(np.median(ratio)),
        "p90": float(np.percentile(ratio, 90)),
        "max": float(ratio.max()),
        "min": float(ratio.min()),
        "infeasible": int(np.sum(feasible == 0.0)),
        "below_qp": int(np.sum(below)),
        "below_qp_feasible": int(np.sum(below & (feasible == 1.0))),
    }


def satisfies(qp: CondensedQp, U: FloatArray) -> bool:
    """True when U meets every row of the QP, the soft speed and pitch rows included."""
    rows = np.concatenate([U, qp.A @ U])
    return bool(np.all(rows <= qp.upper + FEASIBLE_TOL) and np.all(rows >= qp.lower - FEASIBLE_TOL))


@dataclass(frozen=True)
class Evaluation:
    columns: dict[str, FloatArray]  # per instance (n,); NaN in the QP columns where it failed
    reproduced: int  # recorded ACO costs the benchmark's cost function reproduces exactly
    qp_failures: int


def evaluate(recorded: Sequence[RecordedProblem], *, grid: int, starts: int) -> Evaluation:
    """Per-instance costs: reference, ACO closed-loop and cold, fixed gains, QP and J_lin.

    Columns: ref, grid (reference before polishing), closed, cold, fixed (eq. 12 on the
    nonlinear prediction); qp (J_qp), lin_closed, lin_cold, lin_ref, lin_fixed (J_lin of each
    plan on the condensed QP), feas_closed, ... (1 where that plan meets every QP row), and the
    gains: k1_closed, k2_closed, k1_ref, k2_ref.
    """
    n = len(recorded)
    cols = (
        "ref",
        "grid",
        "closed",
        "cold",
        "fixed",
        "qp",
        "lin_closed",
        "lin_cold",
        "lin_ref",
        "lin_fixed",
        "feas_closed",
        "feas_cold",
        "feas_ref",
        "feas_fixed",
        "k1_closed",
        "k2_closed",
        "k1_ref",
        "k2_ref",
    )
    out = {c: np.full(n, np.nan) for c in cols}
    reproduced = 0
    qp_failures = 0
    report = progress_printer("aco gap", n)
    for i, r in enumerate(recorded):
        config = r.scenario.controller
        dmpc = config.dmpc
        if dmpc.gains_per_step:
            raise ValueError(
                f"{r.scenario.name}: the reference assumes one gain pair (gains_per_step = false)"
            )
        weights = cost_weights(dmpc)
        problem = r.problem
        ref = reference_optimum(problem, dmpc, weights, grid=grid, starts=starts)
        prediction = predict(problem, dmpc.horizon)
        fixed_pair = np.array([[config.backstepping.k1, config.backstepping.k2]])
        fixed = pair_rollout(problem, prediction, weights, fixed_pair)
        again = pair_rollout(problem, prediction, weights, r.result.gains[:1])
        reproduced += int(float(again.cost[0]) == r.result.cost)
        cold = make_controller(config, rng=_instance_rng(r)).solve(problem)
        out["ref"][i], out["grid"][i] = ref.cost, ref.grid_cost
        out["k1_ref"][i], out["k2_ref"][i] = ref.gains
        out["k1_closed"][i], out["k2_closed"][i] = r.result.gains[0]
        out["closed"][i], out["cold"][i] = r.result.cost, cold.cost
        out["fixed"][i] = float(fixed.cost[0])
        qp = condense(problem, weights, dmpc.horizon)
        try:
            U = solve_condensed(qp)
        except QpError:
            qp_failures += 1
        else:
            out["qp"][i] = qp.cost(U)
            plans = {
                "closed": r.result.plan_mps2,
                "cold": cold.plan_mps2,
                "ref": ref.plan_mps2,
                "fixed": fixed.inputs_mps2[0],
            }
            for name, plan in plans.items():
                out[f"lin_{name}"][i] = qp.cost(plan.ravel())
                out[f"feas_{name}"][i] = float(satisfies(qp, plan.ravel()))
        report(i + 1)
    return Evaluation(columns=out, reproduced=reproduced, qp_failures=qp_failures)


def run(*, quick: bool, instances: int | None, grid: int, starts: int) -> dict[str, Any]:
    """All figures of the benchmark as one JSON-ready object."""
    started = time.perf_counter()
    scenarios = QUICK_SCENARIOS if quick else PAPER_SCENARIOS
    recorded_all = record(scenarios, steps=QUICK_STEPS if quick else None, progress=True)
    chosen = sample(recorded_all, instances)
    data = evaluate(chosen, grid=grid, starts=starts)
    col = data.columns.__getitem__
    ref = col("ref")
    gap = {
        "closed_loop": gap_stats(relative(col("closed"), ref)),
        "cold": gap_stats(relative(col("cold"), ref)),
        "fixed_gains": gap_stats(relative(col("fixed"), ref)),
    }
    ok = np.isfinite(col("qp"))
    qp_ref = col("qp")[ok]
    qp = {
        name: ratio_stats(relative(col(f"lin_{column}")[ok], qp_ref), col(f"feas_{column}")[ok])
        for name, column in (
            ("closed_loop", "closed"),
            ("cold", "cold"),
            ("reference_gains", "ref"),
            ("fixed_gains", "fixed"),
        )
    }
    mismatch = np.abs(relative(col("lin_closed")[ok], col("closed")[ok]))
    grid_gap = relative(col("grid"), ref)
    closed_gap = relative(col("closed"), ref)
    worst = [
        {
            "scenario": chosen[i].scenario.name,
            "agent": chosen[i].agent,
            "step": chosen[i].step,
            "gap": float(closed_gap[i]),
            "aco_gains": [float(col("k1_closed")[i]), float(col("k2_closed")[i])],
            "ref_gains": [float(col("k1_ref")[i]), float(col("k2_ref")[i])],
            "aco_cost": float(col("closed")[i]),
            "ref_cost": float(ref[i]),
        }
        for i in np.argsort(-closed_gap, kind="stable")[:WORST]
    ]
    return {
        "benchmark": "aco_gap",
        "quick": quick,
        "scenarios": list(scenarios),
        "recorded": len(recorded_all),
        "instances": len(chosen),
        "grid": grid,
        "starts": starts,
        "tiny": TINY,
        "reference": {
            "grid_gap_median": float(np.median(grid_gap)),
            "grid_gap_max": float(grid_gap.max()),
            "polish_improved_share": float(np.mean(col("ref") < col("grid"))),
            "cost_median": float(np.median(ref)),
            "cost_min": float(ref.min()),
            "cost_max": float(ref.max()),
        },
        "aco_cost_reproduced": data.reproduced,
        "gap": gap,
        "worst_closed_loop": worst,
        "qp": {"failures": data.qp_failures, **qp},
        "model_mismatch": {
            "median": float(np.median(mismatch)),
            "p90": float(np.percentile(mismatch, 90)),
        },
        "targets": {"within_5pct_share": TARGET_WITHIN_5PCT},
        "checks": {
            "closed_loop_within_5pct": gap["closed_loop"]["within_5pct"] >= TARGET_WITHIN_5PCT,
            "cold_within_5pct": gap["cold"]["within_5pct"] >= TARGET_WITHIN_5PCT,
        },
        "note": QP_NOTE,
        "wall_time_s": time.perf_counter() - started,
    }


def _pct(x: float) -> str:
    return f"{100.0 * x:7.2f}%"


def _print_table(out: dict[str, Any]) -> None:
    ref = out["reference"]
    print(
        f"ACO optimality gap on {out['instances']} of {out['recorded']} recorded problems"
        f" ({', '.join(out['scenarios'])})"
    )
    print(
        f"reference: {out['grid']}x{out['grid']} grid over [gain_min, gain_max]^2 + Nelder-Mead"
        f" from the best {out['starts']}; polishing improved the grid on"
        f" {100 * ref['polish_improved_share']:.1f}% (grid gap median {ref['grid_gap_median']:.2e},"
        f" max {ref['grid_gap_max']:.2e}); J_ref median {ref['cost_median']:.3g}"
        f" [{ref['cost_min']:.3g}, {ref['cost_max']:.3g}]"
    )
    print(
        f"recorded ACO costs reproduced by the benchmark's cost function:"
        f" {out['aco_cost_reproduced']}/{out['instances']}"
    )
    print("gap = (J - J_ref) / max(J_ref, 1e-9); beat ref: gap < -1e-9 (J_ref was not optimal)")
    print(
        f"{'solution':<22} {'n':>5} {'<=1%':>8} {'<=5%':>8} {'median':>10} {'p90':>10}"
        f" {'max':>10} {'min':>10} {'beat ref':>8}"
    )
    labels = {
        "closed_loop": "ACO closed-loop",
        "cold": "ACO cold",
        "fixed_gains": "fixed gains (Alg. I)",
    }
    for key, label in labels.items():
        g = out["gap"][key]
        print(
            f"{label:<22} {g['n']:>5} {_pct(g['within_1pct']):>8} {_pct(g['within_5pct']):>8}"
            f" {g['median']:10.2e} {g['p90']:10.2e} {g['max']:10.2e} {g['min']:10.2e}"
            f" {g['beat_reference']:>8}"
        )
    c = out["checks"]
    print(
        f"target: >= {100 * out['targets']['within_5pct_share']:.0f}% within 5%:"
        f" closed-loop {'ok' if c['closed_loop_within_5pct'] else 'MISSED'},"
        f" cold {'ok' if c['cold_within_5pct'] else 'MISSED'}"
    )
    print(f"largest closed-loop gaps (of {len(out['worst_closed_loop'])} listed):")
    for w in out["worst_closed_loop"]:
        a, b = w["aco_gains"], w["ref_gains"]
        print(
            f"  {w['scenario']:<15} UAV {w['agent']} step {w['step']:>3}: gap {w['gap']:.3f},"
            f" ACO (k1, k2) = ({a[0]:.3f}, {a[1]:.3f}) J = {w['aco_cost']:.4g},"
            f" reference ({b[0]:.3f}, {b[1]:.3f}) J = {w['ref_cost']:.4g}"
        )
    print()
    q = out["qp"]
    print(
        f"against the QP: (J_lin(U) - J_qp) / J_qp on the condensed linearised model"
        f" ({q['failures']} QP failures)"
    )
    print(
        f"{'plan U':<22} {'n':>5} {'median':>10} {'p90':>10} {'max':>10} {'min':>10}"
        f" {'infeas':>7} {'<J_qp':>6} {'<J_qp&feas':>10}"
    )
    qlabels = {
        "closed_loop": "ACO closed-loop",
        "cold": "ACO cold",
        "reference_gains": "reference gains",
        "fixed_gains": "fixed gains (Alg. I)",
    }
    for key, label in qlabels.items():
        s = q[key]
        print(
            f"{label:<22} {s['n']:>5} {s['median']:10.3f} {s['p90']:10.3f} {s['max']:10.3f}"
            f" {s['min']:10.3f} {s['infeasible']:>7} {s['below_qp']:>6}"
            f" {s['below_qp_feasible']:>10}"
        )
    m = out["model_mismatch"]
    print(
        f"model mismatch |J_lin(U_aco) - J_aco| / J_aco (closed-loop plan): median"
        f" {m['median']:.3f}, p90 {m['p90']:.3f}"
    )
    print(
        "infeas: plans violating a QP row (all hard rows hold by construction, so these break"
        " the soft speed/pitch rows of the linearised model, e.g. braking below v_min, which the"
        " nonlinear prediction clamps); <J_qp: below the QP optimum, possible only for those"
    )
    print(f"note: {out['note']}")
    print(f"wall time {out['wall_time_s']:.1f} s")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"{', '.join(QUICK_SCENARIOS)} at {QUICK_STEPS} steps, coarser grid",
    )
    parser.add_argument(
        "--instances", type=int, default=None, help="deterministic sample size (default all)"
    )
    parser.add_argument("--grid", type=int, default=None, help=f"grid points per gain ({GRID})")
    parser.add_argument("--starts", type=int, default=STARTS, help="Nelder-Mead starts")
    args = parser.parse_args(argv)
    grid = args.grid if args.grid is not None else (40 if args.quick else GRID)
    out = run(quick=args.quick, instances=args.instances, grid=grid, starts=args.starts)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return
    _print_table(out)


if __name__ == "__main__":
    main()
