"""The controller API's cost: the built-in DMPC's agent step, this tree against a reference tree.

Issue 12's number: "the API costs nothing measurable: the built-in DMPC's agent step p50 within
5 % of today's figure, side by side in one run". The reference is a checkout of the code before
the public controller API (docs/controllers.md), e.g. ``git worktree add /tmp/api-ref
5e69afd^1``; each rep runs :func:`benchmarks.bench_solve.agent_step_times` (one in-process
``swarm sim`` flight; the agents' step - estimation, controller, checks - percentiles from the
recorded telemetry) in a fresh process of each tree, alternating which goes first, and the
figures are the medians over the reps of each tree's p50 and p99 and their ratio.

``python -m benchmarks.bench_api_overhead --reference DIR`` (not in ``python -m benchmarks``'s
plan: it needs the reference checkout). The scenario defaults to paper-straight, whose file is
the same in both trees (paper-8 changed with issue 14).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path
from typing import Any

from benchmarks.trees import json_in

TREE = Path(__file__).resolve().parents[1]

_PROBE = (
    "import json, sys\n"
    "from benchmarks.bench_solve import agent_step_times\n"
    "print(json.dumps(agent_step_times(sys.argv[1], 'dmpc', steps=None)))\n"
)


def step_times(tree: Path, scenario: str) -> dict[str, Any]:
    """One flight in a fresh interpreter whose imports come from ``tree``."""
    return json_in(tree, ["-c", _PROBE, scenario])


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reference", type=Path, required=True, help="the tree before the API")
    parser.add_argument("--scenario", default="paper-straight")
    parser.add_argument("--reps", type=int, default=6)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    reference = args.reference.resolve()
    if not (reference / "benchmarks" / "bench_solve.py").is_file():
        parser.error(f"--reference: {reference} has no benchmarks/bench_solve.py")
    trees = {"reference": reference, "this tree": TREE}
    p50: dict[str, list[float]] = {name: [] for name in trees}
    p99: dict[str, list[float]] = {name: [] for name in trees}
    for rep in range(args.reps):
        order = list(trees) if rep % 2 == 0 else list(reversed(trees))
        for name in order:
            got = step_times(trees[name], args.scenario)
            p50[name].append(got["p50_ms"])
            p99[name].append(got["p99_ms"])
            if not args.json:
                print(
                    f"rep {rep} {name:9s}: p50 {got['p50_ms']:.3f} ms, p99 {got['p99_ms']:.3f}"
                    f" ms ({got['n']} agent-steps)",
                    file=sys.stderr,
                    flush=True,
                )
    med = {name: statistics.median(values) for name, values in p50.items()}
    med99 = {name: statistics.median(values) for name, values in p99.items()}
    ratio = med["this tree"] / med["reference"]
    load = os.getloadavg()[0]
    out = {
        "benchmark": "api_overhead",
        "scenario": args.scenario,
        "reps": args.reps,
        "p50_ms": p50,
        "median_p50_ms": med,
        "median_p99_ms": med99,
        "ratio_p50": ratio,
        "within_5_percent": ratio <= 1.05,
        "load_average_1min": load,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"DMPC agent step on {args.scenario}, median over {args.reps} reps of each tree:")
    for name in trees:
        print(f"  {name:9s}: p50 {med[name]:.3f} ms, p99 {med99[name]:.3f} ms")
    print(
        f"  this tree / reference: {ratio:.3f} (within 5 %: {ratio <= 1.05});"
        f" load average {load:.1f}"
    )


if __name__ == "__main__":
    main()
