"""Where a ``swarm run``'s CPU goes, per process and per thread, and what one message and one
wake-up cost (issue 16's profile; docs/benchmarks.md, "The profile").

``python -m benchmarks.bench_profile --agents 8 --per-process 1`` runs one lockstep run and,
at 20 % and 90 % of its steps (the steady state, as :class:`benchmarks.process_watch.CpuWatch`),
reads from /proc every thread of every child: CPU time (``stat`` utime + stime), voluntary
context switches (a thread that blocked and was woken: a wake-up) and involuntary ones (a thread
preempted). Threads are grouped by name within a role: zenoh's tokio pools name theirs
``rx-0``, ``tx-0``, ``acc-0``, ``app-0``, ``net-0`` (zenoh-runtime's thread names), the Python
threads (the main thread and zenoh-python's callback threads) are ``python``.

Printed per (role, thread group): ms of CPU per step, wake-ups and preemptions per step; and per
role, CPU per message it handled (the run's messages per step from its summary: the world and
the recorder see every message, each agent process its agents' share) and CPU per wake-up.
Needs nothing beyond /proc (no py-spy: nothing to install in the shared environment).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
import uuid
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmarks.runtime_layouts import scenario_for
from swarm.run.launcher import Child, RunOptions, run_distributed

_TICKS_PER_S = os.sysconf("SC_CLK_TCK")
_THREAD_INDEX = re.compile(r"-?\d+$")


@dataclass(frozen=True)
class ThreadSample:
    cpu_s: float
    woken: int
    preempted: int


def _role_group(role: str) -> str:
    return "agents" if role.startswith("agent") else role


def thread_samples(pid: int) -> dict[str, ThreadSample]:
    """Every thread of ``pid`` by thread id: CPU s, voluntary and involuntary switches."""
    out: dict[str, ThreadSample] = {}
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/{pid}/task/{tid}/stat") as f:
                stat = f.read()
            with open(f"/proc/{pid}/task/{tid}/status") as f:
                status = dict(line.split(":", 1) for line in f.read().splitlines() if ":" in line)
        except OSError:  # the thread ended between listing and reading
            continue
        name = _THREAD_INDEX.sub("", stat[stat.index("(") + 1 : stat.rindex(")")]) or "?"
        fields = stat.rsplit(")", 1)[1].split()
        out[f"{name}#{tid}"] = ThreadSample(
            (int(fields[11]) + int(fields[12])) / _TICKS_PER_S,
            int(status["voluntary_ctxt_switches"]),
            int(status["nonvoluntary_ctxt_switches"]),
        )
    return out


class ThreadWatch:
    """Per-thread samples of every child at two steps of the steady state."""

    def __init__(self, steps: int) -> None:
        self.first = steps // 5
        self.last = max(steps - steps // 10, self.first + 1)
        self.children: list[Child] = []
        self.marks: dict[int, dict[tuple[str, str], ThreadSample]] = {}

    def spawned(self, children: list[Child]) -> None:
        self.children = children

    def progress(self, step: int, _total: int) -> None:
        if step in (self.first, self.last) and step not in self.marks:
            self.marks[step] = {
                (c.role, tid): s for c in self.children for tid, s in thread_samples(c.pid).items()
            }

    def per_step(self) -> dict[tuple[str, str], dict[str, float]]:
        """(role group, thread name) -> cpu_ms, woken, preempted, threads; per step."""
        if self.first not in self.marks or self.last not in self.marks:
            return {}
        a, b = self.marks[self.first], self.marks[self.last]
        steps = self.last - self.first
        acc: dict[tuple[str, str], dict[str, float]] = defaultdict(
            lambda: {"cpu_ms": 0.0, "woken": 0.0, "preempted": 0.0, "threads": 0.0}
        )
        for (role, tid), after in b.items():
            before = a.get((role, tid), ThreadSample(0.0, 0, 0))  # a thread born in between
            e = acc[(_role_group(role), tid.split("#")[0])]
            e["cpu_ms"] += (after.cpu_s - before.cpu_s) / steps * 1e3
            e["woken"] += (after.woken - before.woken) / steps
            e["preempted"] += (after.preempted - before.preempted) / steps
            e["threads"] += 1
        return dict(acc)


def profile(agents: int, per_process: int, steps: int, controller: str) -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller=controller)
    watch = ThreadWatch(steps)
    with tempfile.TemporaryDirectory(prefix="thread-profile-") as tmp:
        started = time.perf_counter()
        result = run_distributed(
            scenario,
            out=Path(tmp) / "run.mcap",
            options=RunOptions(
                agents_per_process=per_process or None,
                startup_timeout_s=180.0,
                run_id=f"prof-{uuid.uuid4().hex[:8]}",
            ),
            progress=watch.progress,
            on_spawned=watch.spawned,
        )
        wall_s = time.perf_counter() - started
    summary = result.summary
    processes = {_role_group(c.role): 0 for c in watch.children}
    for c in watch.children:
        processes[_role_group(c.role)] += 1
    return {
        "agents": agents,
        "per_process": per_process,
        "controller": controller,
        "steps_per_s": summary.steps_per_s,
        "messages_per_step": summary.messages.published / max(summary.steps, 1),
        "lost": summary.messages.lost,
        "exit_code": result.exit_code,
        "wall_s": wall_s,
        "processes": processes,
        "load_1min": os.getloadavg()[0],
        "threads": [
            {"role": role, "thread": name, **v}
            for (role, name), v in sorted(watch.per_step().items())
        ],
    }


def print_profile(p: dict[str, Any]) -> None:
    print(
        f"per-thread CPU of a lockstep run, N={p['agents']}, {p['per_process'] or 'default'} per"
        f" process, {p['controller']}: {p['steps_per_s']:.1f} steps/s, {p['messages_per_step']:.1f}"
        f" messages/step, {p['lost']} lost, exit {p['exit_code']}, load {p['load_1min']:.1f}"
    )
    print(
        f"{'role':9s} {'threads':18s} {'n':>4s} {'cpu ms/step':>12s} {'wake-ups/step':>14s}"
        f" {'preempted/step':>15s}"
    )
    by_role: dict[str, dict[str, float]] = defaultdict(lambda: {"cpu_ms": 0.0, "woken": 0.0})
    for t in p["threads"]:
        if t["cpu_ms"] < 0.005 and t["woken"] < 0.05:
            continue
        print(
            f"{t['role']:9s} {t['thread']:18s} {t['threads']:4.0f} {t['cpu_ms']:12.3f}"
            f" {t['woken']:14.2f} {t['preempted']:15.2f}"
        )
        by_role[t["role"]]["cpu_ms"] += t["cpu_ms"]
        by_role[t["role"]]["woken"] += t["woken"]
    msgs = p["messages_per_step"]
    print(
        "per role: CPU per step, per message of the run (world, recorder: every message passes"
        " them), per wake-up"
    )
    for role, v in by_role.items():
        per_wake = v["cpu_ms"] / v["woken"] * 1e3 if v["woken"] else float("nan")
        print(
            f"  {role:9s} {v['cpu_ms']:8.3f} ms/step  {v['cpu_ms'] / msgs * 1e3:7.1f} us/message"
            f"  {per_wake:7.1f} us/wake-up"
        )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--agents", type=int, default=8)
    parser.add_argument("--per-process", type=int, default=0, help="0: the launcher's default")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--controller", default="dmpc")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    if args.agents < 1 or args.steps < 10:
        parser.error("--agents >= 1 and --steps >= 10")
    p = profile(args.agents, args.per_process, args.steps, args.controller)
    if args.json:
        print(json.dumps(p))
    else:
        print_profile(p)
    sys.stdout.flush()


if __name__ == "__main__":
    main()
