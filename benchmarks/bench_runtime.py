"""Distributed runtime: lockstep throughput, startup and realtime pacing over zenoh on loopback.

Run ``python -m benchmarks.bench_runtime`` (``--json`` for one JSON object, ``--quick`` for a
short version). Every run is ``swarm.run.launcher.run_distributed``: real world, recorder and agent
processes over zenoh on loopback, one run at a time (two at once would share the cores and skew
both). Measured:

1. Lockstep throughput of generated paper-straight formations (N = 8 and N = 64, one agent per
   process, and N = 64 packed 8 agents per process), each with the DMPC in the loop and with the
   no-work floor (controller ``none``: the same messages, zero input, no solve): steps/s,
   startup (launch to step 0), wall time, message counts and the agents' solve_ms, all from the
   run summary, which is computed from the recording.
2. Where the time goes, per step: the solve time as a lower bound (the sum over agents of each
   agent's solve_ms p50, divided by the cores), the floor's step time (transport, encode/decode,
   world model and waiting), and what neither explains. Beside them, in-process timings of the
   same work: the world model's step, the world's own encode/decode, the recorder's decoding and
   the encode/decode of all processes, timed on the real messages of one recorded step; and the
   CPU cost of starting one process, against which startup is compared.
3. Realtime pacing at speed 1: the step-period error |diff(wall_s) - Ts / speed| of the world's
   running ``Clock`` messages in the recording.

Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.reader import make_reader

from benchmarks.process_watch import Launched, cleanup, launch
from benchmarks.runtime_costs import breakdown, codec_costs, process_start_cpu_s, world_model_ms
from benchmarks.runtime_layouts import SCENARIO, Layout, cores, layouts, scenario_for
from benchmarks.runtime_report import print_table
from swarm.core.messages import (
    Clock,
    Message,
    Telemetry,
)
from swarm.recording.writer import read_recording
from swarm.results.strict_json import to_builtins
from swarm.run.launcher import RunOptions

SIZES = (8, 64)
QUICK_SIZES = (4, 8)
PACK = 8
"""Agents per process of the packed run of the large formation."""
QUICK_PACK = 4
STEPS = 500
QUICK_STEPS = 50
REALTIME_STEPS = 100
QUICK_REALTIME_STEPS = 20
STARTUP_TIMEOUT_S = 180.0
"""Generous, so that a slow startup is measured rather than failed."""
CONTROLLERS = ("dmpc", "none")
"""The controller in the loop, and the no-work floor."""

TARGETS = {
    "small_steps_per_s": 200.0,
    "small_steps_per_s_aim": 400.0,
    "large_steps_per_s": 25.0,
    "large_steps_per_s_aim": 50.0,
    "large_startup_s": 10.0,
    "realtime_period_error_p99_ms": 5.0,
}
"""Issue 3: N = 8 and N = 64 lockstep throughput, N = 64 startup, realtime pacing."""

# -- one distributed run -----------------------------------------------------------------------


@dataclass
class Run:
    row: dict[str, Any]
    messages: list[tuple[str, int, Message]]


def _lost_detail(messages: list[tuple[str, int, Message]]) -> list[str]:
    """Each lost or duplicated (publisher, seq), with the keys of its recorded neighbours."""
    by_publisher: dict[str, dict[int, list[str]]] = {}
    for key, _t, m in messages:
        if m.publisher != "recorder":
            by_publisher.setdefault(m.publisher, {}).setdefault(m.seq, []).append(key)
    out: list[str] = []
    for publisher, seqs in sorted(by_publisher.items()):
        for seq in range(max(seqs) + 1):
            keys = seqs.get(seq, [])
            if len(keys) == 1:
                continue
            before = seqs.get(seq - 1, ["?"])[0].split("/", 2)[-1]
            after = seqs.get(seq + 1, ["?"])[0].split("/", 2)[-1]
            what = "lost" if not keys else f"duplicated x{len(keys)}"
            out.append(f"{publisher} seq {seq} {what} (between {before} and {after})")
    return out


def _final_clock_receipt_ns(out: Path) -> int | None:
    """The wall clock (time.time_ns) at which the recorder received the world's last final
    clock: its ``publish_time`` (log_time is simulated time, swarm/recording/writer.py)."""
    found: int | None = None
    with open(out, "rb") as f:
        for _schema, channel, record in make_reader(f).iter_messages(log_time_order=False):
            if channel.topic.endswith("/world/clock"):
                state = json.loads(record.data).get("state")
                if state in ("done", "failed"):
                    found = record.publish_time
    return found


def run_lockstep(layout: Layout, controller: str, *, steps: int, tmp: Path) -> Run:
    """One lockstep run of ``layout`` with ``controller`` in the loop."""
    scenario = scenario_for(layout.agents, steps=steps, controller=controller)
    name = f"{layout.label.replace(' ', '').replace('/', '-')}-{controller}"
    out = tmp / f"{name}.mcap"
    options = RunOptions(
        time_mode="lockstep",
        agents_per_process=layout.per_process,
        startup_timeout_s=STARTUP_TIMEOUT_S,
        run_id=f"bench-{uuid.uuid4().hex[:8]}",
    )
    launched = launch(scenario, out=out, options=options, label=f"{layout.label} {controller}")
    exit_code = launched.exit_code
    messages = read_recording(out).messages if exit_code >= 0 and out.exists() else []
    final_ns = _final_clock_receipt_ns(out) if messages else None
    row = _row(layout, controller, steps, launched, messages, final_ns)
    cleanup(out, launched, keep_logs=not row["clean"])
    return Run(row=row, messages=messages)


def _row(
    layout: Layout,
    controller: str,
    steps: int,
    launched: Launched,
    messages: list[tuple[str, int, Message]],
    final_clock_ns: int | None,
) -> dict[str, Any]:
    summary, exit_code = launched.summary, launched.exit_code
    solve_by_agent: dict[int, list[float]] = {}
    for _k, _t, m in messages:
        if isinstance(m, Telemetry):
            solve_by_agent.setdefault(m.agent, []).append(m.solve_ms)
    p50_by_agent = [float(np.percentile(v, 50)) for v in solve_by_agent.values()]
    steps_per_s = None if summary is None else summary.steps_per_s
    startup_s = None if summary is None else summary.startup_s
    wall_s = launched.wall_time_s
    steps_done = 0 if summary is None else summary.steps
    stepping_s = steps_done / steps_per_s if steps_per_s else None
    stop_s = (
        wall_s - startup_s - stepping_s
        if startup_s is not None and stepping_s is not None
        else None
    )
    counts = launched.messages
    metrics = None if summary is None else summary.metrics
    solve = None if metrics is None else metrics.solve_ms
    ended = None if summary is None else summary.exit
    processes: dict[str, int | None] = {} if ended is None else ended.processes
    signalled = sorted(role for role, code in processes.items() if code is not None and code < 0)
    failed = sorted(role for role, code in processes.items() if code is None or code > 0)
    shutdown = launched.shutdown
    world_exit_ns = shutdown.get("world_exit_ns")
    world_exit_s = (
        (world_exit_ns - final_clock_ns) / 1e9
        if world_exit_ns is not None and final_clock_ns is not None
        else None
    )
    clean = exit_code == 0 and counts.lost == 0 and counts.duplicated == 0 and steps_done == steps
    return {
        "config": layout.label,
        "role": layout.role,
        "controller": controller,
        "agents": layout.agents,
        "agents_per_process": layout.per_process,
        "processes": layout.processes,
        "steps": steps_done,
        "steps_requested": steps,
        "steps_per_s": steps_per_s,
        "startup_s": startup_s,
        "wall_time_s": wall_s,
        "stop_s": stop_s,
        "messages": to_builtins(counts),
        "lost_detail": _lost_detail(messages) if counts.lost or counts.duplicated else [],
        "solve_p50_ms": None if solve is None else solve.p50,
        "solve_p99_ms": None if solve is None else solve.p99,
        "solve_p50_sum_over_agents_ms": float(sum(p50_by_agent)),
        "exit_code": exit_code,
        "final_state": f"error: {launched.error}" if ended is None else ended.final_state,
        "status": None if summary is None else summary.status,
        "events": {} if summary is None else summary.events or {},
        "world_exit": processes.get("world"),
        "recorder_exit": processes.get("recorder"),
        "signalled_at_stop": signalled,
        "failed_processes": failed,
        "world_exit_after_final_clock_s": world_exit_s,
        "recorder_after_world_s": shutdown.get("recorder_after_world_s"),
        "last_agent_after_world_s": shutdown.get("last_agent_after_world_s"),
        "clean": clean,
        "cpu_ms_per_step": launched.cpu,
    }


def run_realtime(agents: int, *, steps: int, speed: float, tmp: Path) -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller="dmpc")
    out = tmp / "realtime.mcap"
    options = RunOptions(
        time_mode="realtime",
        speed=speed,
        startup_timeout_s=STARTUP_TIMEOUT_S,
        run_id=f"bench-{uuid.uuid4().hex[:8]}",
    )
    launched = launch(scenario, out=out, options=options, label=f"realtime N={agents} x{speed:g}")
    exit_code = launched.exit_code
    messages = read_recording(out).messages if exit_code >= 0 and out.exists() else []
    clocks = sorted(
        (m for _k, _t, m in messages if isinstance(m, Clock) and m.state == "running"),
        key=lambda m: m.step,
    )
    wall = np.array([m.wall_s for m in clocks], dtype=np.float64)
    period_s = scenario.time.ts_s / speed
    errors_ms = 1e3 * np.abs(np.diff(wall) - period_s)
    counts = launched.messages
    result: dict[str, Any] = {
        "agents": agents,
        "steps": steps,
        "speed": speed,
        "period_ms": 1e3 * period_s,
        "periods": int(errors_ms.size),
        "error_p50_ms": float(np.percentile(errors_ms, 50)) if errors_ms.size else None,
        "error_p99_ms": float(np.percentile(errors_ms, 99)) if errors_ms.size else None,
        "error_max_ms": float(errors_ms.max()) if errors_ms.size else None,
        "mean_period_ms": float(1e3 * np.mean(np.diff(wall))) if errors_ms.size else None,
        "startup_s": None if launched.summary is None else launched.summary.startup_s,
        "messages": to_builtins(counts),
        "events": {} if launched.summary is None else launched.summary.events or {},
        "exit_code": exit_code,
    }
    clean = exit_code == 0 and not counts.lost and not counts.duplicated
    cleanup(out, launched, keep_logs=not clean)
    return result


# -- the whole benchmark ------------------------------------------------------------------------


def _ge(value: float | None, bound: float) -> bool:
    return value is not None and value >= bound


def _le(value: float | None, bound: float) -> bool:
    return value is not None and value <= bound


def checks(rows: list[dict[str, Any]], realtime: dict[str, Any] | None) -> dict[str, bool]:
    out: dict[str, bool] = {}
    t = TARGETS
    for row in rows:
        role = row["role"]
        if row["controller"] == "dmpc":
            rate = row["steps_per_s"]
            size = "small" if role == "small" else "large"
            out[f"{role}_steps_per_s_ge_{t[f'{size}_steps_per_s']:g}"] = _ge(
                rate, t[f"{size}_steps_per_s"]
            )
            out[f"{role}_aim_steps_per_s_ge_{t[f'{size}_steps_per_s_aim']:g}"] = _ge(
                rate, t[f"{size}_steps_per_s_aim"]
            )
            if role != "small":
                out[f"{role}_startup_le_{t['large_startup_s']:g}s"] = _le(
                    row["startup_s"], t["large_startup_s"]
                )
    for role in ("large", "packed"):
        mine = [row for row in rows if row["role"] == role]
        if mine:
            out[f"{role}_no_lost_no_duplicated"] = all(
                row["messages"]["lost"] == 0
                and row["messages"]["duplicated"] == 0
                and row["steps"] == row["steps_requested"]
                for row in mine
            )
    out["all_runs_exit_0"] = all(row["exit_code"] == 0 for row in rows) and (
        realtime is None or realtime["exit_code"] == 0
    )
    if realtime is not None:
        out["realtime_period_error_p99_le_5ms"] = _le(
            realtime["error_p99_ms"], t["realtime_period_error_p99_ms"]
        )
    return out


def run(
    *,
    quick: bool,
    sizes: Sequence[int],
    pack: int,
    steps: int,
    realtime_steps: int,
    speed: float = 1.0,
) -> dict[str, Any]:
    """Every figure of the benchmark as one JSON-ready object."""
    started = time.perf_counter()
    n_cores = cores()
    plan = layouts(sizes, pack)
    rows: list[dict[str, Any]] = []
    parts: list[dict[str, Any]] = []
    solve_by_n: dict[int, tuple[dict[str, Any], dict[str, Any]]] = {}
    world_by_n: dict[int, float] = {}
    print("process start cost probe", file=sys.stderr)
    start_cpu_s = process_start_cpu_s(max(sizes))
    with tempfile.TemporaryDirectory(prefix="bench-runtime-") as tmp_name:
        tmp = Path(tmp_name)
        for layout in plan:
            runs = {c: run_lockstep(layout, c, steps=steps, tmp=tmp) for c in CONTROLLERS}
            work, floor = runs["dmpc"].row, runs["none"].row
            rows.extend((work, floor))
            if layout.per_process == 1 or layout.agents not in solve_by_n:
                solve_by_n[layout.agents] = (work, floor)
            if layout.agents not in world_by_n:
                world_by_n[layout.agents] = world_model_ms(layout.agents)
            codec = codec_costs(runs["dmpc"].messages, processes=layout.processes)
            runs.clear()  # the recordings' messages are large; keep only the figures
            parts.append(
                breakdown(
                    layout,
                    work,
                    floor,
                    solve_by_n[layout.agents],
                    codec,
                    world_by_n[layout.agents],
                    start_cpu_s,
                    n_cores,
                )
            )
        realtime = (
            run_realtime(min(sizes), steps=realtime_steps, speed=speed, tmp=tmp)
            if realtime_steps > 1
            else None
        )
    return {
        "benchmark": "runtime",
        "quick": quick,
        "scenario": SCENARIO,
        "steps": steps,
        "cores": n_cores,
        "process_start_cpu_s": start_cpu_s,
        "runs": rows,
        "breakdown": parts,
        "realtime": realtime,
        "targets": dict(TARGETS),
        "checks": checks(rows, realtime),
        "seconds": time.perf_counter() - started,
    }


# -- the table ------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--quick",
        action="store_true",
        help=f"N = {QUICK_SIZES}, {QUICK_STEPS} steps, realtime {QUICK_REALTIME_STEPS} steps",
    )
    parser.add_argument("--steps", type=int, default=None, help=f"lockstep steps ({STEPS})")
    parser.add_argument(
        "--sizes", type=int, nargs=2, default=None, metavar=("SMALL", "LARGE"), help=f"{SIZES}"
    )
    parser.add_argument(
        "--pack",
        type=int,
        default=None,
        help=f"agents per process of the packed large run ({PACK}; 1 skips it)",
    )
    parser.add_argument(
        "--realtime-steps",
        type=int,
        default=None,
        help=f"steps of the realtime run ({REALTIME_STEPS}; 0 skips it)",
    )
    args = parser.parse_args(argv)
    quick: bool = args.quick

    def pick(value: Any, full: Any, short: Any) -> Any:
        return value if value is not None else (short if quick else full)

    out = run(
        quick=quick,
        sizes=tuple(pick(args.sizes, SIZES, QUICK_SIZES)),
        pack=int(pick(args.pack, PACK, QUICK_PACK)),
        steps=int(pick(args.steps, STEPS, QUICK_STEPS)),
        realtime_steps=int(pick(args.realtime_steps, REALTIME_STEPS, QUICK_REALTIME_STEPS)),
    )
    if args.json:
        print(json.dumps(out, allow_nan=False))
        return
    print_table(out)


if __name__ == "__main__":
    main()
