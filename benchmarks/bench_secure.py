"""The cost of ``--secure`` (docs/security.md): lockstep throughput plain vs secure, side by side.

Run ``python -m benchmarks.bench_secure`` (``--json`` for one JSON object, ``--quick`` for a
short version, ``--sizes 4:20`` for other sizes: 4 UAVs x 20 steps is a test's run, what the
secure default costs the suite). Each size (generated paper-straight formations, N = 8 and
N = 64, the DMPC in the loop, the launcher's default packing) is run ``--reps`` times plain and
secure in turn (plain, secure, secure, plain, ...: each turn starts one mode later, so a drift
in the machine's load and a mode's place in the turn hit both alike), one run at a time, with
``swarm.run.launcher.run_distributed``: real processes over zenoh on loopback, plain TCP with
no access control (``--no-secure --no-pin-sessions``, as before pinned sessions, so the
figures compare with the earlier ones) or mutual TLS with access control. Figures from the run
summary (computed from the recording): steps/s of the running phase, startup (launch to step
0), wall time (launch to the summary); the cost is 1 - secure steps/s / plain steps/s of the
medians. Every secure run is also checked to record the plain run's truth bit for bit. ``--pinned``
adds a third run in each turn, the open run as ``--no-secure`` flies it by default (plain TCP,
pinned sessions: access control by session id, docs/security.md), and its cost beside
plain's. Wall-clock
figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import sys
import tempfile
from pathlib import Path
from typing import Any

from swarm.core import config as cfg
from swarm.core.messages import Truth
from swarm.recording.writer import read_recording
from swarm.run.launcher import RunOptions, run_distributed

SCENARIO = "paper-straight"


def _truth_digest(path: Path) -> str:
    h = hashlib.sha256()
    truth = sorted(
        (m for _k, _t, m in read_recording(path).messages if isinstance(m, Truth)),
        key=lambda m: m.step,
    )
    for m in truth:
        h.update(repr((m.step, m.states, m.inputs_mps2)).encode())
    return h.hexdigest()


MODES = {"plain": (False, False), "pinned": (False, True), "secure": (True, False)}
"""Each mode's ``RunOptions`` (secure, pin_sessions)."""


def _one(agents: int, steps: int, *, mode: str, tmp: Path, label: str) -> dict[str, Any]:
    secure, pinned = MODES[mode]
    scenario = cfg.apply_overrides(
        cfg.load_scenario(SCENARIO), source=SCENARIO, agents=agents, steps=steps
    )
    out = tmp / f"{label}.mcap"
    result = run_distributed(
        scenario,
        out=out,
        options=RunOptions(secure=secure, pin_sessions=pinned, startup_timeout_s=180),
    )
    s = result.summary
    row = {
        "agents": agents,
        "secure": secure,
        "mode": mode,
        "exit_code": result.exit_code,
        "steps_per_s": s.steps_per_s,
        "startup_s": s.startup_s,
        "wall_s": s.wall_time_s,
        "truth": _truth_digest(out),
    }
    out.unlink(missing_ok=True)
    rate, startup = s.steps_per_s or float("nan"), s.startup_s or float("nan")
    print(
        f"  N={agents:<3} {mode:6} exit {result.exit_code} "
        f"{rate:7.1f} steps/s, startup {startup:5.1f} s",
        file=sys.stderr,
    )
    return row


def _median(rows: list[dict[str, Any]], key: str) -> float | None:
    values = [r[key] for r in rows if r[key] is not None]
    return statistics.median(values) if values else None


def run(sizes: list[tuple[int, int]], reps: int, pinned: bool = False) -> dict[str, Any]:
    out: dict[str, Any] = {"sizes": []}
    modes = ("plain", "pinned", "secure") if pinned else ("plain", "secure")
    with tempfile.TemporaryDirectory(prefix="bench-secure-") as tmp:
        for agents, steps in sizes:
            rows: list[dict[str, Any]] = []
            for rep in range(reps):
                # each turn starts one mode later: a mode's place in the turn (after which
                # other run's teardown, say) is the same for every mode over the turns
                for mode in (*modes[rep % len(modes) :], *modes[: rep % len(modes)]):
                    label = f"n{agents}-{mode}{rep}"
                    rows.append(_one(agents, steps, mode=mode, tmp=Path(tmp), label=label))
            plain = [r for r in rows if r["mode"] == "plain"]
            secure_rows = [r for r in rows if r["mode"] == "secure"]
            p, s = _median(plain, "steps_per_s"), _median(secure_rows, "steps_per_s")
            extra: dict[str, Any] = {}
            if pinned:
                q = _median([r for r in rows if r["mode"] == "pinned"], "steps_per_s")
                extra = {"pinned_steps_per_s": q, "pinned_cost": (1.0 - q / p) if p and q else None}
            out["sizes"].append(
                {
                    **extra,
                    "agents": agents,
                    "steps": steps,
                    "runs": rows,
                    "plain_steps_per_s": p,
                    "secure_steps_per_s": s,
                    "cost": (1.0 - s / p) if p and s else None,
                    "plain_startup_s": _median(plain, "startup_s"),
                    "secure_startup_s": _median(secure_rows, "startup_s"),
                    "plain_wall_s": _median(plain, "wall_s"),
                    "secure_wall_s": _median(secure_rows, "wall_s"),
                    "all_ok": all(r["exit_code"] == 0 for r in rows),
                    "truth_equal": len({r["truth"] for r in rows}) == 1,
                }
            )
    return out


def _print(result: dict[str, Any]) -> None:
    print("lockstep throughput, plain vs --secure (medians)")
    for r in result["sizes"]:
        if "pinned_steps_per_s" in r:
            cost = r["pinned_cost"] * 100 if r["pinned_cost"] is not None else float("nan")
            print(
                f"  N={r['agents']}: pinned (--no-secure's default) {r['pinned_steps_per_s']:.1f}"
                f" steps/s, {cost:.1f}% below plain"
            )
    print(
        f"{'N':>4} {'steps':>5} {'plain/s':>8} {'secure/s':>9} {'cost':>6} "
        f"{'startup plain':>14} {'secure':>7} {'wall plain':>11} {'secure':>7} "
        f"{'truth equal':>12}"
    )
    for r in result["sizes"]:
        cost = r["cost"] * 100 if r["cost"] is not None else float("nan")
        print(
            f"{r['agents']:>4} {r['steps']:>5} {r['plain_steps_per_s']:>8.1f} "
            f"{r['secure_steps_per_s']:>9.1f} {cost:>5.1f}% "
            f"{r['plain_startup_s']:>12.1f} s {r['secure_startup_s']:>5.1f} s "
            f"{r['plain_wall_s']:>9.2f} s {r['secure_wall_s']:>5.2f} s "
            f"{'yes' if r['truth_equal'] and r['all_ok'] else 'NO':>12}"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="N = 2 and 4, few steps, 1 rep")
    parser.add_argument(
        "--sizes",
        nargs="+",
        metavar="N:STEPS",
        help="sizes to fly instead of N = 8 x 150 and 64 x 60 (e.g. 4:20, a test's run: what "
        "the secure default costs the suite per run)",
    )
    parser.add_argument(
        "--pinned",
        action="store_true",
        help="also the open run with pinned sessions (--no-secure's default) in each turn",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    sizes = [(2, 10), (4, 10)] if args.quick else [(8, 150), (64, 60)]
    if args.sizes:
        sizes = [(int(n), int(k)) for n, k in (size.split(":") for size in args.sizes)]
    result = run(sizes, 1 if args.quick else args.reps, args.pinned)
    if args.json:
        print(json.dumps(result))
    else:
        _print(result)


if __name__ == "__main__":
    main()
