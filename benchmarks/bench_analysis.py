"""Offline analysis speed: ``swarm analyze`` of a 64-agent, 3,000-step recording.

Run ``python -m benchmarks.bench_analysis`` (``--json`` for one JSON object, ``--quick`` for a
16-agent, 300-step recording). The recording is made once with ``swarm sim`` (a generated
formation, backstepping; about 80 s for 64 x 3,000) and cached in the temporary directory;
``--fresh`` makes it again. Each timed analysis runs in a fresh child process (so that its peak
resident memory is the analysis's own, not the simulation's): the figure is the wall time of
:func:`~swarm.results.analysis.analyze_recording` after the imports, best of ``--reps``; beside
it the
file's size, its messages and their payload bytes, throughput, and the child's peak RSS before
and after the analysis (bounded memory: the increase stays far below the decoded size).
Target (issue 5): under 10 s for 64 x 3,000 on this machine.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TARGET_S = 10.0

# Peak RSS from /proc (VmHWM, reset by exec), not getrusage: on Linux ru_maxrss survives
# fork + exec, so a child of the process that ran the simulation would report its peak.
_CHILD = """
import json, sys, time
from swarm.results.analysis import analyze_recording
def peak_kb():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM:"))
before = peak_kb()
t0 = time.perf_counter()
result = analyze_recording(sys.argv[1])
seconds = time.perf_counter() - t0
after = peak_kb()
r = result.report
kinds = r.messages.by_kind
print(json.dumps({
    "seconds": seconds,
    "rss_before_mb": before / 1024,
    "rss_peak_mb": after / 1024,
    "messages": r.messages.recorded,
    "payload_mb": sum(k.bytes for k in kinds) / 1e6,
    "steps": r.steps,
    "agents": r.agents,
    "warnings": r.warnings,
}))
"""


def recording(agents: int, steps: int, controller: str, cache: Path, *, fresh: bool) -> Path:
    """The cached recording for these settings, made with run_sim if missing or damaged."""
    from swarm.core import config as cfg
    from swarm.recording.reader import RecordingReader
    from swarm.run.sim import run_sim

    path = cache / f"sim-{agents}x{steps}-{controller}.mcap"
    if path.exists() and not fresh:
        try:
            reader = RecordingReader(path)
            for _ in reader.entries():
                break
            if reader.config_json is not None:
                return path
        except (OSError, ValueError):  # unreadable, or not MCAP
            pass
    cache.mkdir(parents=True, exist_ok=True)
    base = cfg.load_scenario("paper-straight")
    scenario = cfg.apply_overrides(
        base, source="bench", steps=steps, agents=agents, controller=controller
    )
    print(f"recording {agents} agents x {steps} steps ({controller}) -> {path}", file=sys.stderr)
    t0 = time.perf_counter()
    run_sim(scenario, out=path)
    print(f"  made in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return path


def analyse_in_child(path: Path) -> dict[str, Any]:
    """One timed analysis in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(path)], check=True, capture_output=True, text=True
    )
    result: dict[str, Any] = json.loads(out.stdout)
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="16 agents x 300 steps")
    parser.add_argument("--agents", type=int, default=None, help="default 64 (quick: 16)")
    parser.add_argument("--steps", type=int, default=None, help="default 3000 (quick: 300)")
    parser.add_argument("--controller", default="backstepping")
    parser.add_argument("--reps", type=int, default=None, help="default 3 (quick: 1)")
    parser.add_argument(
        "--cache",
        type=Path,
        default=Path(tempfile.gettempdir()) / "swarm-bench-analysis",
        help="directory of the cached recordings",
    )
    parser.add_argument("--fresh", action="store_true", help="make the recording again")
    args = parser.parse_args(argv)
    agents = args.agents or (16 if args.quick else 64)
    steps = args.steps or (300 if args.quick else 3000)
    reps = args.reps or (1 if args.quick else 3)
    path = recording(agents, steps, args.controller, args.cache, fresh=args.fresh)
    runs = [analyse_in_child(path) for _ in range(reps)]
    best = min(runs, key=lambda r: r["seconds"])
    size_mb = path.stat().st_size / 1e6
    result = {
        "benchmark": "analysis",
        "agents": agents,
        "steps": steps,
        "controller": args.controller,
        "file_mb": size_mb,
        "messages": best["messages"],
        "payload_mb": best["payload_mb"],
        "seconds": best["seconds"],
        "seconds_all": [r["seconds"] for r in runs],
        "messages_per_s": best["messages"] / best["seconds"],
        "payload_mb_per_s": best["payload_mb"] / best["seconds"],
        "rss_before_mb": best["rss_before_mb"],
        "rss_peak_mb": max(r["rss_peak_mb"] for r in runs),
        "target_s": TARGET_S if (agents, steps) == (64, 3000) else None,
        "warnings": best["warnings"],
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"swarm analyze of a {agents} x {steps} recording ({args.controller}), best of {reps}")
    print(f"  file        {size_mb:8.1f} MB   {best['messages']} messages")
    print(f"  payload     {best['payload_mb']:8.1f} MB of JSON")
    print(
        f"  analysis    {best['seconds']:8.2f} s    (all: "
        + ", ".join(f"{r['seconds']:.2f}" for r in runs)
        + ")"
    )
    print(
        f"  throughput  {result['messages_per_s'] / 1e3:8.1f} k messages/s, "
        f"{result['payload_mb_per_s']:.1f} MB/s"
    )
    print(
        f"  peak RSS    {result['rss_peak_mb']:8.1f} MB   "
        f"(after imports {best['rss_before_mb']:.1f} MB)"
    )
    if result["target_s"] is not None:
        verdict = "met" if best["seconds"] < TARGET_S else "NOT met"
        print(f"  target      < {TARGET_S:.0f} s: {verdict}")
    for warning in best["warnings"]:
        print(f"  warning: {warning}")


if __name__ == "__main__":
    main()
