"""The DMPC over gains or inputs (``controller.dmpc.search``): solve time and closed-loop error.

Run ``python -m benchmarks.bench_dmpc_search`` (``--json`` for one JSON object, ``--quick`` for
a short version). For paper-straight and paper-8, each variant flies the whole run in process
(``swarm.run.sim.run_sim``, as ``swarm sim`` does) with the DMPC in the loop:

- ``gains``: the default, ACO_R over the backstepping gains (agents/gain_search.py);
- ``inputs``: ACO_R over the input sequence at the same budget (agents/input_search.py);
- ``inputs, 20 iterations``: the same with four times the iterations (15 dimensions need more
  search than 2).

Printed per run: the agents' solve times (estimation + control wall time per agent-step, from
the recorded telemetry) p50 and p95, ms; the followers' last-5-s formation error RMS, m
(``formation_rms_last5_m`` of the run summary); and, for the gain search, the mean over agents of
the total variation of k1 and k2 (docs/model.md section 7.5; docs/benchmarks.md, "The DMPC over
gains or inputs"). Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from typing import Any, Final

import numpy as np

from benchmarks.problems import scenario_for
from swarm.core import config as cfg
from swarm.core.messages import Telemetry
from swarm.recording.writer import read_recording
from swarm.run.sim import run_sim

SCENARIOS: Final = ("paper-straight", "paper-8")
QUICK_STEPS: Final = 20
VARIANTS: Final = (
    ("gains", {"controller.dmpc.search": "gains"}),
    ("inputs", {"controller.dmpc.search": "inputs"}),
    (
        "inputs, 20 iterations",
        {"controller.dmpc.search": "inputs", "controller.dmpc.iterations": 20},
    ),
)
"""(name, fields set on the scenario) of each variant."""


def fly_variant(
    name: str, fields: dict[str, object], variant: str, *, steps: int | None
) -> dict[str, Any]:
    """One closed-loop run of ``name`` with ``fields`` set: its solve-time percentiles, its
    last-5-s error and its gains' total variation."""
    scenario = cfg.set_fields(
        scenario_for(name, controller="dmpc", steps=steps), fields, source=name
    )
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        summary = run_sim(scenario, out=out).summary
        telemetry = [m for _k, _t, m in read_recording(out).messages if isinstance(m, Telemetry)]
    if summary.metrics is None:
        raise RuntimeError(f"{name}: no truth recorded")
    solve = np.array([m.solve_ms for m in telemetry])
    gains: dict[int, list[list[float]]] = {}
    for m in telemetry:
        if len(m.gains) >= 2:
            gains.setdefault(m.agent, []).append(list(m.gains[:2]))
    variation = [
        np.abs(np.diff(np.asarray(series), axis=0)).sum(axis=0) for series in gains.values()
    ]
    return {
        "scenario": name,
        "variant": variant,
        "solves": int(solve.size),
        "p50_ms": float(np.percentile(solve, 50)),
        "p95_ms": float(np.percentile(solve, 95)),
        "formation_rms_last5_m": summary.metrics.formation_rms_last5_m,
        "k1_tv_mean": float(np.mean([v[0] for v in variation])) if variation else None,
        "k2_tv_mean": float(np.mean([v[1] for v in variation])) if variation else None,
    }


def run(*, quick: bool) -> dict[str, Any]:
    steps = QUICK_STEPS if quick else None
    rows = [
        fly_variant(name, fields, variant, steps=steps)
        for name in SCENARIOS
        for variant, fields in VARIANTS
    ]
    return {"benchmark": "dmpc_search", "steps": steps, "results": rows}


def _print_table(out: dict[str, Any]) -> None:
    print(
        "DMPC search: gains vs inputs, closed loop (run_sim), solve = agent step (ms),"
        " e5 = followers' last-5-s formation RMS (m), TV = mean total variation of the gains"
    )
    print(
        f"{'scenario':<15} {'variant':<22} {'p50':>7} {'p95':>7} {'e5':>7}"
        f" {'TV k1':>7} {'TV k2':>7}"
    )
    for r in out["results"]:
        tv1 = "-" if r["k1_tv_mean"] is None else f"{r['k1_tv_mean']:7.2f}"
        tv2 = "-" if r["k2_tv_mean"] is None else f"{r['k2_tv_mean']:7.2f}"
        print(
            f"{r['scenario']:<15} {r['variant']:<22} {r['p50_ms']:7.3f} {r['p95_ms']:7.3f}"
            f" {r['formation_rms_last5_m']:7.3f} {tv1:>7} {tv2:>7}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_STEPS} steps per run")
    args = parser.parse_args(argv)
    out = run(quick=args.quick)
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return
    _print_table(out)


if __name__ == "__main__":
    main()
