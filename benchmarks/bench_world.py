"""World step time: input saturation + RK4 plant step + own navigation + vision.

Run ``python -m benchmarks.bench_world`` (add ``--json`` for one JSON object). For each N the
swarm flies a random manoeuvre under the paper's wind with 4 RK4 sub-steps per Ts = 0.1 s, and
every UAV i > 0 observes UAV (i - 1) // 2 (a binary tree of N - 1 vision edges). Times are wall
clock per world step after a warm-up, in ms.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from swarm.core.config import SensorConfig, VehicleConfig
from swarm.core.dynamics import PlantLimits, saturate_input, step_rk4
from world.sensors import navigation, vision
from world.wind import PaperWindField

SIZES = (8, 64, 1000)
TS_S = 0.1
SUBSTEPS = 4


def bench(n: int, *, reps: int, warmup: int, seed: int = 0) -> dict[str, float | int]:
    """Time ``reps`` world steps of ``n`` UAVs; percentiles of the total and per-part medians."""
    rng = np.random.default_rng(seed)
    limits = PlantLimits.from_config(VehicleConfig())
    sensors = SensorConfig()
    wind = PaperWindField(np.array([0.7, 0.6, 0.9]), np.array([0.5, 0.7, 0.6]))
    x = np.column_stack(
        [
            rng.normal(0.0, 20.0, (n, 3)),
            rng.uniform(5.0, 15.0, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-0.3, 0.3, n),
        ]
    )
    observers = np.arange(1, n)
    targets = (observers - 1) // 2
    u = np.zeros((n, 3))
    total: list[float] = []
    parts: dict[str, list[float]] = {"saturate": [], "rk4": [], "navigation": [], "vision": []}
    for k in range(warmup + reps):
        t_s = k * TS_S
        u_cmd = rng.uniform(-1.0, 1.0, (n, 3)) * limits.a_max_mps2
        c0 = time.perf_counter()
        u = saturate_input(u_cmd, u, limits)
        c1 = time.perf_counter()
        x = step_rk4(x, u, t_s=t_s, dt_s=TS_S, substeps=SUBSTEPS, wind=wind, limits=limits)
        c2 = time.perf_counter()
        navigation(x, wind.velocity(t_s + TS_S, x[:, 0:3]), sensors, rng)
        c3 = time.perf_counter()
        vision(x, observers, targets, sensors, rng)
        c4 = time.perf_counter()
        if k >= warmup:
            total.append(c4 - c0)
            for name, dt in zip(parts, (c1 - c0, c2 - c1, c3 - c2, c4 - c3), strict=True):
                parts[name].append(dt)
    ms = 1e3 * np.asarray(total)
    result: dict[str, float | int] = {
        "n": n,
        "edges": n - 1,
        "substeps": SUBSTEPS,
        "reps": reps,
        "p50_ms": float(np.percentile(ms, 50)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
    }
    for name, values in parts.items():
        result[f"{name}_p50_ms"] = float(1e3 * np.median(values))
    return result


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--reps", type=int, default=500)
    parser.add_argument("--warmup", type=int, default=50)
    args = parser.parse_args(argv)
    rows = [bench(n, reps=args.reps, warmup=args.warmup) for n in SIZES]
    if args.json:
        print(json.dumps({"benchmark": "world_step", "target_ms_n1000": 2.0, "results": rows}))
        return
    print(f"world step (saturate + step_rk4 x{SUBSTEPS} + navigation + vision), paper wind, ms")
    head = f"{'N':>6} {'edges':>6} {'p50':>8} {'p99':>8} {'max':>8} | "
    head += f"{'sat':>7} {'rk4':>7} {'nav':>7} {'vis':>7}  (p50)"
    print(head)
    for r in rows:
        print(
            f"{r['n']:>6} {r['edges']:>6} {r['p50_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}"
            f" | {r['saturate_p50_ms']:7.3f} {r['rk4_p50_ms']:7.3f}"
            f" {r['navigation_p50_ms']:7.3f} {r['vision_p50_ms']:7.3f}"
        )


if __name__ == "__main__":
    main()
