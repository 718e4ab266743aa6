"""Side by side: lockstep ``swarm run`` of a reference tree and of this one, alternately, in one
run on one machine (issue 16's before/after tables, docs/benchmarks.md "Side by side").

``python -m benchmarks.bench_ab --reference /work/wt/perf_ref`` runs each configuration
(``N:agents-per-process``, 0 for the launcher's default) with each controller in the reference
tree, then in this tree, then again, ``--reps`` times (ABAB...), so that both see the same load.
Each run is :mod:`benchmarks.ab_probe` in a fresh interpreter whose ``PYTHONPATH`` is the tree
under test: its launcher, world, agents and recorder, this tree's probe. Without
``--reference`` only this tree is measured.

Printed per configuration and tree: the medians over the reps of steps/s, startup and the CPU
per step of every process together (from /proc, the steady steps only:
:class:`benchmarks.process_watch.CpuWatch`; more robust than wall time on a shared machine),
lost and duplicated messages summed over the reps, the peak RSS of one child process, and the
load average (1 min) seen before each run. A run that failed prints ``-`` in its figures.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

THIS_TREE = Path(__file__).resolve().parent.parent
PROBE = Path(__file__).resolve().parent / "ab_probe.py"
CONFIGS = ("8:1", "64:8", "256:8")
QUICK_CONFIGS = ("4:1",)
STEPS = {8: 300, 64: 150, 256: 60}
"""Steps per run by size (larger runs are slower per step; each run stays under a minute)."""
QUICK_STEPS = 10
RUN_TIMEOUT_S = 900.0


@dataclass(frozen=True)
class Config:
    agents: int
    per_process: int  # 0: the launcher's default packing

    @property
    def label(self) -> str:
        pack = "default" if self.per_process == 0 else f"x{self.per_process}/proc"
        return f"N={self.agents} {pack}"


def parse_config(text: str) -> Config:
    """``N:PER_PROCESS`` (e.g. ``64:8``; ``:0`` or no ``:`` for the launcher's default)."""
    agents, _, per = text.partition(":")
    try:
        config = Config(int(agents), int(per or 0))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give N:AGENTS_PER_PROCESS, e.g. 64:8"
        ) from None
    if config.agents < 1 or config.per_process < 0:
        raise argparse.ArgumentTypeError(f"{text!r}: N >= 1 and AGENTS_PER_PROCESS >= 0")
    return config


def probe(tree: Path, config: Config, controller: str, steps: int) -> dict[str, Any] | None:
    """One run in ``tree`` (None if the probe printed no result)."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    argv = [sys.executable, str(PROBE), str(config.agents), str(steps), controller]
    with tempfile.TemporaryDirectory(prefix="bench-ab-") as cwd:
        try:
            done = subprocess.run(
                [*argv, str(config.per_process)],
                cwd=cwd,  # ``-m cli`` of the children resolves through PYTHONPATH, not here
                env=env,
                capture_output=True,
                text=True,
                timeout=RUN_TIMEOUT_S,
                check=False,
            )
        except subprocess.TimeoutExpired:  # run() has killed the probe; the launcher's
            return None  # children die with it (PR_SET_PDEATHSIG, swarm/run/launcher.py)
    lines = done.stdout.strip().splitlines()
    try:
        row: dict[str, Any] = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError):
        print(f"  probe in {tree} failed: {done.stderr.strip()[-400:]}", file=sys.stderr)
        return None
    return row


def _median(values: Sequence[float | None]) -> float | None:
    present = [v for v in values if v is not None]
    return statistics.median(present) if present else None


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over the reps of one (configuration, controller, tree)."""
    ok = [r for r in rows if r.get("result") is not None]
    res = [r["result"] for r in ok]
    cpu = [(x.get("cpu_ms_per_step") or {}).get("total") for x in res]
    return {
        "runs": len(rows),
        "failed": len(rows) - len([x for x in res if x["exit_code"] == 0]),
        "steps_per_s": _median([x["steps_per_s"] for x in res]),
        "startup_s": _median([x["startup_s"] for x in res]),
        "cpu_ms_per_step": _median(cpu),
        "lost": sum(x["messages"]["lost"] for x in res),
        "duplicated": sum(x["messages"]["duplicated"] for x in res),
        "published": _median([x["messages"]["published"] for x in res]),
        "max_rss_mb": _median([x["children_max_rss_mb"] for x in res]),
        "all_steps_per_s": [x["steps_per_s"] for x in res],
        "load_1min": [r["load_1min"] for r in rows],
    }


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def print_table(table: list[dict[str, Any]]) -> None:
    print(
        "lockstep swarm run, side by side (reference and this tree alternately, same machine);"
        " medians over the reps"
    )
    print(
        f"{'config':18s} {'ctrl':5s} {'tree':9s} {'runs':>4s} {'steps/s':>8s} {'startup':>8s}"
        f" {'cpu/step':>9s} {'lost':>5s} {'dup':>4s} {'rss MB':>7s}  load (1 min)  steps/s of each"
    )
    for t in table:
        s = t["summary"]
        loads = ",".join(f"{x:.1f}" for x in s["load_1min"])
        each = ",".join(_fmt(x, ".1f") for x in s["all_steps_per_s"])
        print(
            f"{t['config']:18s} {t['controller']:5s} {t['tree']:9s} {s['runs']:4d}"
            f" {_fmt(s['steps_per_s'], '8.1f')} {_fmt(s['startup_s'], '8.2f')}"
            f" {_fmt(s['cpu_ms_per_step'], '9.2f')} {s['lost']:5d} {s['duplicated']:4d}"
            f" {_fmt(s['max_rss_mb'], '7.0f')}  {loads:12s}  {each}"
        )
    print(
        "(cpu/step: ms of CPU per lockstep step, every process of the run and the launcher, from"
        " /proc; rss: the largest child's peak)"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--reference", type=Path, help="the tree to compare against")
    parser.add_argument("--configs", nargs="+", type=parse_config, help="N:AGENTS_PER_PROCESS")
    parser.add_argument("--controllers", nargs="+", default=["dmpc", "none"])
    parser.add_argument("--steps", type=int, help="steps per run (default: by size)")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="one small run per tree")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--save", type=Path, help="also write the --json object to this file")
    args = parser.parse_args(argv)
    if args.reference is not None and not (args.reference / "swarm" / "run").is_dir():
        parser.error(f"--reference {args.reference}: not a tree of this project")
    configs = args.configs or [parse_config(c) for c in (QUICK_CONFIGS if args.quick else CONFIGS)]
    reps = 1 if args.quick else args.reps
    trees = [("this", THIS_TREE)]
    if args.reference is not None:
        trees.insert(0, ("reference", args.reference.resolve()))
    rows: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for rep in range(reps):
        for config in configs:
            steps = args.steps or (QUICK_STEPS if args.quick else STEPS.get(config.agents, 100))
            for controller in args.controllers:
                for name, tree in trees:
                    print(
                        f"rep {rep + 1}/{reps} {config.label} {controller} {name}", file=sys.stderr
                    )
                    load = os.getloadavg()[0]
                    result = probe(tree, config, controller, steps)
                    key = (config.label, controller, name)
                    rows.setdefault(key, []).append({"load_1min": load, "result": result})
    table = [
        {"config": c, "controller": ctrl, "tree": tree, "summary": summarise(r), "runs": r}
        for (c, ctrl, tree), r in rows.items()
    ]
    result = {"reference": str(args.reference), "table": table}
    if args.save is not None:
        args.save.write_text(json.dumps(result, allow_nan=False))
    if args.json:
        print(json.dumps(result, allow_nan=False))
        return
    print_table(table)


if __name__ == "__main__":
    main()
