"""The tables and target verdicts that :mod:`benchmarks.bench_runtime` prints."""

from __future__ import annotations

import math
from typing import Any

from benchmarks.process_watch import CpuWatch


def _f(value: float | None, spec: str, width: int, sign: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return f"{'-':>{width}}"
    return f"{value:{sign}{width}{spec}}"


def _verdict(ok: bool) -> str:
    return "ok" if ok else "MISSED"


def print_table(out: dict[str, Any]) -> None:
    n_cores = out["cores"]
    print(
        f"distributed runtime, lockstep, zenoh on loopback: {out['scenario']} generated"
        f" formations, {out['steps']} steps, one run at a time, {n_cores} cores"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'procs':>5} {'steps':>5} {'steps/s':>8} {'startup':>8}"
        f" {'wall':>7} {'stop':>5} {'publ':>7} {'rec':>7} {'lost':>4} {'dup':>4}"
        f" {'solve p50':>9} {'p99':>7}  exit"
    )
    for r in out["runs"]:
        m = r["messages"]
        exit_note = str(r["exit_code"])
        notes = [
            f"{role} {code}"
            for role, code in (("world", r["world_exit"]), ("recorder", r["recorder_exit"]))
            if code
        ]
        agents_signalled = [x for x in r["signalled_at_stop"] if x.startswith("agent")]
        agents_failed = [x for x in r["failed_processes"] if x.startswith("agent")]
        if agents_signalled:
            notes.append(f"{len(agents_signalled)} agent procs signalled")
        if agents_failed:
            notes.append(f"{len(agents_failed)} agent procs failed")
        if notes:
            exit_note += f" ({'; '.join(notes)})"
        print(
            f"{r['config']:<15} {r['controller']:<5} {r['processes']:>5} {r['steps']:>5}"
            f" {_f(r['steps_per_s'], '.1f', 8)} {_f(r['startup_s'], '.2f', 8)}"
            f" {_f(r['wall_time_s'], '.1f', 7)} {_f(r['stop_s'], '.1f', 5)}"
            f" {m['published']:>7} {m['recorded']:>7} {m['lost']:>4} {m['duplicated']:>4}"
            f" {_f(r['solve_p50_ms'], '.3f', 9)} {_f(r['solve_p99_ms'], '.2f', 7)}  {exit_note}"
        )
    print("(s: startup = launch to step 0, stop = wall - startup - stepping; solve: ms)")
    print()
    print(
        "shutdown, s: the world's exit after its final clock was recorded (it waits for the"
        " recorder to finish);\nthe recorder's and the last agent process's exit after the"
        " world's (the agents leave with the world;\nthe launcher signals whoever is left once"
        " the recorder is done)"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'world':>6} {'recorder':>8} {'last agent proc':>15}"
        "  signalled"
    )
    for r in out["runs"]:
        print(
            f"{r['config']:<15} {r['controller']:<5}"
            f" {_f(r['world_exit_after_final_clock_s'], '.2f', 6, '+')}"
            f" {_f(r['recorder_after_world_s'], '.2f', 8, '+')}"
            f" {_f(r['last_agent_after_world_s'], '.2f', 15, '+')}"
            f"  {len(r['signalled_at_stop'])}/{r['processes']}"
        )
    for r in out["runs"]:
        for line in r["lost_detail"][:10]:
            print(f"  {r['config']} {r['controller']}: {line}")
        if len(r["lost_detail"]) > 10:
            print(f"  {r['config']} {r['controller']}: ... {len(r['lost_detail']) - 10} more")
        if r["events"]:
            print(f"  {r['config']} {r['controller']}: events {r['events']}")
    print()
    print(
        f"where the time goes, ms per step; solve = sum over agents of solve_ms p50 / {n_cores}"
        " cores (a lower bound)"
    )
    print(
        f"{'config':<15} {'step':>7} {'floor':>7} {'solve':>7} {'in floor':>8} {'rest':>7}"
        f" | {'world model':>11} {'world codec':>11} {'rec decode':>10}"
        f" {f'codec/{n_cores}':>8} {'msgs':>5} {'kB':>6}"
    )
    for b in out["breakdown"]:
        print(
            f"{b['config']:<15} {_f(b['step_ms'], '.2f', 7)} {_f(b['floor_step_ms'], '.2f', 7)}"
            f" {_f(b['solve_ms'], '.2f', 6)}{'*' if b['solve_from'] != b['config'] else ' '}"
            f" {_f(b['floor_solve_ms'], '.2f', 8)}"
            f" {_f(b['rest_ms'], '.2f', 7)}"
            f" | {_f(b['world_model_ms'], '.2f', 11)} {_f(b['world_codec_ms'], '.2f', 11)}"
            f" {_f(b['recorder_decode_ms'], '.2f', 10)}"
            f" {_f(b['codec_all_per_core_ms'], '.2f', 8)} {_f(b['step_messages'], '.0f', 5)}"
            f" {_f((b['step_bytes'] or 0) / 1e3, '.1f', 6)}"
        )
    print(
        "step = 1 / steps/s with dmpc; floor = the same with controller none (transport,"
        " encode/decode, world, waiting);\n"
        "in floor = the floor's own agent work (estimation, no solve) by the same bound;"
        " rest = step - floor - (solve - in floor).\n"
        "In-process, on one recorded step's real messages: world model = sensor bundles +"
        " integration; world codec = the\n"
        "world's encode + decode; rec decode = the recorder's; codec = every process's encode"
        " + decode, per core.\n"
        "* packed: solve from the one-agent-per-process runs of the same N (a packed agent's"
        " solve_ms also counts\n  its wait for the GIL held by the other agents of its process)."
    )
    print()
    print(
        f"CPU per step by process, ms (from /proc, steps {CpuWatch(out['steps']).first} to"
        f" {CpuWatch(out['steps']).last}; every thread, zenoh's included); total / {n_cores}"
        " cores against the wall time"
    )
    print(
        f"{'config':<15} {'ctrl':<5} {'world':>6} {'recorder':>8} {'agents':>7} {'each':>6}"
        f" {'launcher':>8} {'total':>6} {f'/{n_cores}':>6} {'wall':>6}"
    )
    for r in out["runs"]:
        c = r.get("cpu_ms_per_step")
        if not c:
            continue
        print(
            f"{r['config']:<15} {r['controller']:<5} {_f(c['world'], '.2f', 6)}"
            f" {_f(c['recorder'], '.2f', 8)} {_f(c['agents'], '.2f', 7)}"
            f" {_f(c['agent_mean'], '.2f', 6)} {_f(c['launcher'], '.2f', 8)}"
            f" {_f(c['total'], '.2f', 6)} {_f(c['total'] / n_cores, '.2f', 6)}"
            f" {_f(c['wall'], '.2f', 6)}"
        )
    print()
    print(
        f"startup (launch to step 0), s: one process costs {out['process_start_cpu_s']:.2f} s CPU"
        " to start (import, scenario, agent, zenoh session);\nthe processes start together, so"
        f" startup needs about procs x CPU / {n_cores} cores"
    )
    print(f"{'config':<15} {'procs':>5} {'dmpc':>7} {'none':>7} {f'procs x CPU / {n_cores}':>16}")
    procs = {r["config"]: r["processes"] for r in out["runs"]}
    for b in out["breakdown"]:
        print(
            f"{b['config']:<15} {procs[b['config']]:>5} {_f(b['startup_s'], '.2f', 7)}"
            f" {_f(b['floor_startup_s'], '.2f', 7)} {_f(b['startup_cpu_bound_s'], '.2f', 16)}"
        )
    rt = out["realtime"]
    if rt is not None:
        print()
        print(
            f"realtime pacing, speed {rt['speed']:g}, N={rt['agents']}, {rt['steps']} steps"
            f" (period {rt['period_ms']:g} ms): |diff(wall_s) - Ts/speed|, ms"
        )
        print(f"{'periods':>7} {'p50':>7} {'p99':>7} {'max':>7} {'mean period':>12}  messages")
        m = rt["messages"]
        print(
            f"{rt['periods']:>7} {_f(rt['error_p50_ms'], '.3f', 7)}"
            f" {_f(rt['error_p99_ms'], '.3f', 7)} {_f(rt['error_max_ms'], '.3f', 7)}"
            f" {_f(rt['mean_period_ms'], '.3f', 12)}  {m['published']} published,"
            f" {m['lost']} lost, {m['duplicated']} duplicated, exit {rt['exit_code']}"
        )
    print()
    _print_targets(out)


def _print_targets(out: dict[str, Any]) -> None:
    t, c = out["targets"], out["checks"]
    dmpc = {r["role"]: r for r in out["runs"] if r["controller"] == "dmpc"}
    print("targets (issue 3)" + (" - quick run: not the issue's sizes" if out["quick"] else ""))
    lines: list[tuple[str, str, bool]] = []
    for role, r in dmpc.items():
        size = "small" if role == "small" else "large"
        for aim in ("", "_aim"):
            bound = t[f"{size}_steps_per_s{aim}"]
            key = f"{role}{aim}_steps_per_s_ge_{bound:g}"
            label = f"{'aim: ' if aim else ''}{r['config']} steps/s >= {bound:g}"
            lines.append((label, _f(r["steps_per_s"], ".1f", 9), c[key]))
        if role != "small":
            key = f"{role}_startup_le_{t['large_startup_s']:g}s"
            label = f"{r['config']} startup <= {t['large_startup_s']:g} s"
            lines.append((label, _f(r["startup_s"], ".2f", 9), c[key]))
    for role in ("large", "packed"):
        key = f"{role}_no_lost_no_duplicated"
        if key in c:
            mine = [r for r in out["runs"] if r["role"] == role]
            lost = sum(r["messages"]["lost"] for r in mine)
            dup = sum(r["messages"]["duplicated"] for r in mine)
            label = f"{mine[0]['config']} 0 lost, 0 dup"
            lines.append((f"{label} ({len(mine)} runs)", f"{lost}/{dup}", c[key]))
    runs = [*out["runs"], *([out["realtime"]] if out["realtime"] is not None else [])]
    bad = sum(1 for r in runs if r["exit_code"] != 0)
    lines.append((f"every run exits 0 ({len(runs)} runs)", f"{bad} not", c["all_runs_exit_0"]))
    rt = out["realtime"]
    if rt is not None:
        bound = t["realtime_period_error_p99_ms"]
        label = f"realtime N={rt['agents']} period error p99 <= {bound:g} ms"
        lines.append(
            (label, _f(rt["error_p99_ms"], ".3f", 9), c["realtime_period_error_p99_le_5ms"])
        )
    for label, value, ok in lines:
        print(f"  {label:<44} {value:>9}  {_verdict(ok)}")
    print(f"benchmark time {out['seconds']:.0f} s")
