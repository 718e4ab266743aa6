"""The lockstep cost model of docs/scaling.md: fitted to measured runs, validated against them,
and extrapolated to N = 1,000 and 10,000 agents over H hosts (issue 16).

``python -m benchmarks.scaling_model RUNS.json ...`` reads the ``--json`` output of
:mod:`benchmarks.bench_ab` (this tree's rows; each run's CPU per step by process, from /proc)
and fits, by least squares over the runs, CPU per lockstep step in ms:

- world     ``w0 + w1 N``: its model (sensor bundles, integration) and its router's forwarding,
  both per agent (every agent adds a bundle, a command, a telemetry and their forwarding);
- recorder  ``r0 + r1 N``: a decode and an MCAP write per message, the Foxglove views per agent;
- agents    ``a1 N + a2 P``: each agent's work and messages, and each agent process's own
  overhead per step (its session, wake-ups, the scheduler), P the agent processes.

A lockstep step cannot be shorter than the world's own part (one Python thread: serial) nor
than the CPU of a host over its cores. On one host with C cores the model's step is
``max(world, (world + recorder + launcher + agents) / C)``; over H hosts with one zenoh router
per host the agents (with their router's share, which the agents' and the world's fitted costs
already hold on one host) spread over the H hosts while the world and the recorder stay on the
first, and each step crosses two hops between hosts (:data:`LAN_HOP_MS`, an assumption: nothing
here measures a LAN) - :func:`step_ms`.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm.run.launcher import default_agents_per_process

CORES_PER_HOST = 2
LAN_HOP_MS = 0.1
"""Assumed one-way latency of one hop between hosts (switched Ethernet), not measured here."""
PREDICT_N = (1_000, 10_000)
PREDICT_HOSTS = (1, 4, 16, 64)


@dataclass(frozen=True)
class Measured:
    agents: int
    processes: int  # agent processes
    steps_per_s: float
    world: float
    recorder: float
    agents_cpu: float
    launcher: float
    load: float


@dataclass(frozen=True)
class Fit:
    w0: float
    w1: float
    r0: float
    r1: float
    a1: float
    a2: float
    l0: float

    def world(self, n: float) -> float:
        return self.w0 + self.w1 * n

    def recorder(self, n: float) -> float:
        return self.r0 + self.r1 * n

    def agents(self, n: float, p: float) -> float:
        return self.a1 * n + self.a2 * p


def load_runs(paths: list[Path], controller: str | None = "dmpc") -> list[Measured]:
    """This tree's runs (every rep) of ``controller`` (None: every controller) from bench_ab's
    JSON files; failed runs are skipped."""
    out: list[Measured] = []
    for path in paths:
        data = json.loads(path.read_text())
        for entry in data["table"]:
            if entry["tree"] != "this":
                continue
            if controller is not None and entry.get("controller") != controller:
                continue
            for run in entry["runs"]:
                r = run["result"]
                cpu = None if r is None else r.get("cpu_ms_per_step")
                if r is None or r["exit_code"] != 0 or not cpu or not r["steps_per_s"]:
                    continue
                per = _per_process(entry["config"], r["agents"])
                out.append(
                    Measured(
                        agents=r["agents"],
                        processes=-(-r["agents"] // per),
                        steps_per_s=r["steps_per_s"],
                        world=cpu["world"],
                        recorder=cpu["recorder"],
                        agents_cpu=cpu["agents"],
                        launcher=cpu["launcher"],
                        load=run["load_1min"],
                    )
                )
    return out


def _per_process(label: str, agents: int) -> int:
    """From bench_ab's label ``N=64 x8/proc`` (or ``default``: the launcher's rule)."""
    if "x" in label and "/proc" in label:
        return int(label.split("x")[1].split("/")[0])
    return default_agents_per_process(agents, cores=CORES_PER_HOST)


def fit(runs: list[Measured]) -> Fit:
    n = np.array([r.agents for r in runs], dtype=float)
    p = np.array([r.processes for r in runs], dtype=float)
    ones = np.ones_like(n)
    w = np.linalg.lstsq(np.c_[ones, n], [r.world for r in runs], rcond=None)[0]
    rec = np.linalg.lstsq(np.c_[ones, n], [r.recorder for r in runs], rcond=None)[0]
    a = np.linalg.lstsq(np.c_[n, p], [r.agents_cpu for r in runs], rcond=None)[0]
    return Fit(
        float(w[0]),
        float(w[1]),
        float(rec[0]),
        float(rec[1]),
        float(a[0]),
        float(a[1]),
        float(np.mean([r.launcher for r in runs])),
    )


def step_ms(
    f: Fit, n: int, hosts: int, cores: int = CORES_PER_HOST, processes: int | None = None
) -> tuple[float, str]:
    """The model's lockstep step, ms, and what bounds it. One host: all processes share its
    cores, and the world's own part is serial. Over H > 1 hosts: the world on one host and the
    recorder on another, each one Python process (serial: its own CPU per step bounds the
    step), the agents and their host's router on the H hosts' cores, and two hops between hosts
    per step on the world's path. ``processes``: agent processes (default: the launcher's)."""
    p = processes or -(-n // default_agents_per_process(n, cores=cores))
    if hosts == 1:
        bounds = {
            "world's step (serial)": f.world(n),
            "the host's CPU": (f.world(n) + f.recorder(n) + f.l0 + f.agents(n, p)) / cores,
        }
    else:
        bounds = {
            "world's step (serial)": f.world(n) + 2 * LAN_HOP_MS,
            "recorder's write rate (serial)": f.recorder(n),
            "an agents' host CPU": f.agents(n, p) / hosts / cores,
        }
    limit = max(bounds, key=lambda k: bounds[k])
    return bounds[limit], limit


def report(runs: list[Measured], f: Fit) -> dict[str, Any]:
    validation = []
    for r in runs:
        model, limit = step_ms(f, r.agents, 1, processes=r.processes)
        validation.append(
            {
                "agents": r.agents,
                "processes": r.processes,
                "load": r.load,
                "measured_steps_per_s": r.steps_per_s,
                "model_steps_per_s": 1e3 / model,
                "limit": limit,
            }
        )
    predictions = []
    for n in PREDICT_N:
        for h in PREDICT_HOSTS:
            model, limit = step_ms(f, n, h)
            predictions.append(
                {"agents": n, "hosts": h, "steps_per_s": 1e3 / model, "limit": limit}
            )
    return {"fit": f.__dict__, "validation": validation, "predictions": predictions}


def print_report(out: dict[str, Any]) -> None:
    f = out["fit"]
    print("lockstep cost model, CPU ms per step (fitted by least squares to the measured runs)")
    print(f"  world    {f['w0']:.3f} + {f['w1']:.4f} N")
    print(f"  recorder {f['r0']:.3f} + {f['r1']:.4f} N")
    print(f"  agents   {f['a1']:.4f} N + {f['a2']:.3f} P   (P agent processes)")
    print(f"  launcher {f['l0']:.3f}")
    print(f"validation on this host ({CORES_PER_HOST} cores): steps/s measured vs model")
    for v in out["validation"]:
        print(
            f"  N={v['agents']:5d} P={v['processes']:3d} load {v['load']:5.1f}:"
            f" measured {v['measured_steps_per_s']:7.1f}  model {v['model_steps_per_s']:7.1f}"
            f"  ({v['limit']})"
        )
    print(
        f"predicted lockstep steps/s, {CORES_PER_HOST} cores per host, the launcher's default"
        f" packing, one router per host, {LAN_HOP_MS} ms per hop between hosts (assumed)"
    )
    for p in out["predictions"]:
        print(f"  N={p['agents']:6d} H={p['hosts']:3d}: {p['steps_per_s']:8.2f}  ({p['limit']})")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="bench_ab --json outputs")
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--controller",
        default="dmpc",
        help="fit the runs of this controller only (default dmpc; 'all': every run, as before)",
    )
    args = parser.parse_args(argv)
    runs = load_runs(args.runs, None if args.controller == "all" else args.controller)
    if len({(r.agents, r.processes) for r in runs}) < 3 or len({r.agents for r in runs}) < 2:
        parser.error("need runs of at least 3 (N, processes) configurations and 2 sizes N")
    out = report(runs, fit(runs))
    if args.json:
        print(json.dumps(out))
    else:
        print_report(out)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
