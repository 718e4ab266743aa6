"""Run every benchmark in turn: world step, controller solve, ACO gap, the DMPC over gains or
inputs, distributed runtime, analysis, transport, the DMPC's robustness to faults, a flood on
one key and what one undecodable payload costs its receivers, secure runs, the live view's
cost, a sweep on a Dask LocalCluster against the local pool, and issue 16's: the per-thread
profile, ``swarm sim`` at N = 1000 and the side-by-side runs (against the tree named by
``SWARM_BENCH_REFERENCE``, if set; this tree alone otherwise).

``python -m benchmarks`` prints each benchmark's table; ``--quick`` runs the short version of
each (a smoke run, not figures to quote); ``--json`` prints one JSON object holding each
benchmark's own JSON object; ``--only NAME ...`` runs some of them (names as
``bench_runtime`` or ``runtime``). Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import sys
import time
from collections.abc import Callable
from typing import Any

from benchmarks import (
    bench_ab,
    bench_aco_gap,
    bench_analysis,
    bench_dmpc_search,
    bench_faults,
    bench_flood,
    bench_ingress,
    bench_live,
    bench_profile,
    bench_runtime,
    bench_secure,
    bench_sim_large,
    bench_solve,
    bench_sweep_cluster,
    bench_transport,
    bench_world,
)

Main = Callable[[list[str] | None], None]


def _plan(quick: bool) -> list[tuple[str, Main, list[str]]]:
    """(name, main, argv) of each benchmark."""
    return [
        ("bench_world", bench_world.main, ["--reps", "50", "--warmup", "5"] if quick else []),
        ("bench_solve", bench_solve.main, ["--quick"] if quick else []),
        ("bench_aco_gap", bench_aco_gap.main, ["--quick"] if quick else []),
        ("bench_dmpc_search", bench_dmpc_search.main, ["--quick"] if quick else []),
        (
            "bench_runtime",
            bench_runtime.main,
            # Real processes: the smallest sizes that still show each kind of run (the packed
            # layout is the full run's: a smoke run needs no third pair of launches).
            [
                "--quick",
                "--sizes",
                "2",
                "4",
                "--pack",
                "1",
                "--steps",
                "10",
                "--realtime-steps",
                "5",
            ]
            if quick
            else [],
        ),
        ("bench_analysis", bench_analysis.main, ["--quick"] if quick else []),
        ("bench_transport", bench_transport.main, ["--steps", "200"] if quick else []),
        ("bench_faults", bench_faults.main, ["--quick"] if quick else []),
        (
            "bench_flood",
            bench_flood.main,
            ["--steps", "100", "--rate", "5000", "--reps", "1"] if quick else [],
        ),
        (
            "bench_ingress",
            bench_ingress.main,
            ["--payloads", "500", "--reps", "1"] if quick else [],
        ),
        ("bench_secure", bench_secure.main, ["--quick"] if quick else []),
        ("bench_live", bench_live.main, ["--quick", "--levels", "sim"] if quick else []),
        ("bench_sweep_cluster", bench_sweep_cluster.main, ["--quick"] if quick else []),
        (
            "bench_profile",
            bench_profile.main,
            ["--agents", "2", "--steps", "20"] if quick else ["--agents", "8"],
        ),
        (
            "bench_sim_large",
            bench_sim_large.main,
            ["--agents", "20", "--steps", "3"] if quick else ["--agents", "1000"],
        ),
        ("bench_ab", bench_ab.main, [*_reference(), *(["--quick"] if quick else [])]),
    ]


def _reference() -> list[str]:
    """``--reference TREE`` from ``SWARM_BENCH_REFERENCE`` (docs/benchmarks.md, "Side by side")."""
    tree = os.environ.get("SWARM_BENCH_REFERENCE")
    return ["--reference", tree] if tree else []


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks", description=(__doc__ or "").splitlines()[0]
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="the short version of each")
    names = [name for name, _main, _argv in _plan(quick=False)]
    parser.add_argument(
        "--only",
        nargs="+",
        metavar="NAME",
        choices=[*names, *(name.removeprefix("bench_") for name in names)],
        help="run only these benchmarks (default: all)",
    )
    args = parser.parse_args(argv)
    only = None if args.only is None else {f"bench_{n.removeprefix('bench_')}" for n in args.only}
    started = time.perf_counter()
    results: list[dict[str, Any]] = []
    seconds: dict[str, float] = {}
    plan = [step for step in _plan(args.quick) if only is None or step[0] in only]
    for i, (name, bench_main, bench_argv) in enumerate(plan):
        print(f"running {name} {' '.join(bench_argv)}".rstrip(), file=sys.stderr)
        t0 = time.perf_counter()
        if args.json:
            captured = io.StringIO()
            with contextlib.redirect_stdout(captured):
                bench_main([*bench_argv, "--json"])
            results.append(json.loads(captured.getvalue()))
        else:
            if i:
                print()
            print(f"== {name} ==")
            bench_main(bench_argv)
        seconds[name] = time.perf_counter() - t0
    total = time.perf_counter() - started
    if args.json:
        out = {"quick": args.quick, "benchmarks": results, "seconds": seconds, "total_s": total}
        print(json.dumps(out, allow_nan=False))
        return
    print()
    times = ", ".join(f"{name} {s:.1f} s" for name, s in seconds.items())
    print(f"all benchmarks: {total:.1f} s ({times})")


if __name__ == "__main__":
    main()
