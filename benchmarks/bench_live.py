"""The live view's cost: lockstep throughput with and without ``--live`` (swarm/recording/live.py),
side by side, at N = 64.

Run ``python -m benchmarks.bench_live`` (``--json`` for one JSON object, ``--quick`` for a short
version). Three ways, interleaved rep by rep (so that a machine whose load drifts costs each
way alike), each a real flight of a generated paper-straight formation:

- ``off``: no live view (what ``swarm sim`` does without ``--live``);
- ``served``: the live view up, no client (the SDK drops what nobody subscribed to);
- ``watched``: the live view with one WebSocket client (the ``websockets`` package, subprotocol
  ``foxglove.sdk.v1``) subscribed to every channel and reading all it is sent, in this process.

Level ``sim`` flies ``swarm.run.sim.run_sim`` in this process (the recorder, and with it the
live view, on the lockstep's critical path: the worst case); level ``run`` launches
``swarm run`` (``run_distributed``: the live view in the recorder process, off the critical
path). Measured: steps/s (steps over the flight's wall time) and the cost of each way against
``off``, median over the reps; at level sim also the CPU time of the process per step
(less sensitive than wall time to the other work of a shared machine). Wall-clock figures on
this machine, with whatever else it is running (it is shared).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

from benchmarks.runtime_layouts import scenario_for
from swarm.core import config as cfg
from swarm.recording.live import LiveView
from swarm.run.launcher import RunOptions, free_port, run_distributed
from swarm.run.sim import run_sim

AGENTS = 64
QUICK_AGENTS = 8
STEPS = 40
QUICK_STEPS = 10
REPS = 3
QUICK_REPS = 1
PACK = 8
"""Agents per process of the run-level flights (as bench_runtime's packed layout)."""
WAYS = ("off", "served", "watched")
SUBPROTOCOL = "foxglove.sdk.v1"


class Watcher:
    """One WebSocket client that subscribes to every advertised channel and reads until the
    server goes: what Foxglove does with a layout that shows every channel."""

    def __init__(self, address: str) -> None:
        self.frames = 0
        self.bytes = 0
        self._ws: ClientConnection = connect(
            address,
            subprotocols=[SUBPROTOCOL],  # type: ignore[list-item]
            open_timeout=30,
        )
        self._thread = threading.Thread(target=self._read, name="watcher", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        subscribed = 0
        try:
            for frame in self._ws:
                if isinstance(frame, str):
                    message = json.loads(frame)
                    if message.get("op") == "advertise":
                        subs = [
                            {"id": subscribed + n, "channelId": c["id"]}
                            for n, c in enumerate(message["channels"])
                        ]
                        subscribed += len(subs)
                        self._ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    continue
                self.frames += 1
                self.bytes += len(frame)
        except ConnectionClosed:
            return

    def close(self) -> None:
        self._ws.close()
        self._thread.join(timeout=10)


@contextmanager
def _way(way: str, port: int | None = None) -> Iterator[tuple[LiveView | None, Watcher | None]]:
    """The live view (and watcher) of one way; ``port`` given: the server is elsewhere (the
    recorder process) and only the watcher is made here, once it is up."""
    view = None if way == "off" or port is not None else LiveView(port=0)
    watcher = None
    try:
        if way == "watched" and view is not None:
            watcher = Watcher(view.address)
            view.wait_for_viewer(30.0)
        yield view, watcher
    finally:
        if watcher is not None:
            watcher.close()
        if view is not None:
            view.close()


class TimedSink:
    """The live view as the recorder sees it, with the wall time spent in its calls summed: what
    the live view adds to the lockstep's critical path in ``swarm sim``."""

    def __init__(self, view: LiveView) -> None:
        self.view = view
        self.spent_s = 0.0

    def derived(self, topic: str, payload: bytes, log_time_ns: int) -> None:
        began = time.perf_counter()
        self.view.derived(topic, payload, log_time_ns)
        self.spent_s += time.perf_counter() - began

    def time(self, log_time_ns: int) -> None:
        began = time.perf_counter()
        self.view.time(log_time_ns)
        self.spent_s += time.perf_counter() - began


def sim_flight(scenario: cfg.Scenario, way: str, tmp: Path) -> dict[str, Any]:
    with _way(way) as (view, watcher):
        sink = None if view is None else TimedSink(view)
        started, cpu_started = time.perf_counter(), time.process_time()
        run_sim(scenario, out=tmp / f"sim-{way}.mcap", live=sink)
        wall_s = time.perf_counter() - started
        cpu_s = time.process_time() - cpu_started
        sent = 0 if view is None else view.sent
    return {
        "way": way,
        "wall_s": wall_s,
        "steps_per_s": scenario.time.steps / wall_s,
        "cpu_ms_per_step": 1e3 * cpu_s / scenario.time.steps,
        "sink_ms_per_step": None if sink is None else 1e3 * sink.spent_s / scenario.time.steps,
        "sink_share": None if sink is None else sink.spent_s / wall_s,
        "sent": sent,
        "received": None if watcher is None else watcher.frames,
    }


def run_flight(scenario: cfg.Scenario, way: str, tmp: Path) -> dict[str, Any]:
    port = None if way == "off" else free_port()
    watcher: list[Watcher] = []

    def watch() -> None:  # the recorder serves once it is up: connect as soon as it listens
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not watcher:
            try:
                watcher.append(Watcher(f"ws://127.0.0.1:{port}"))
            except OSError:
                time.sleep(0.1)

    thread = threading.Thread(target=watch, daemon=True) if way == "watched" else None
    if thread is not None:
        thread.start()
    options = RunOptions(
        agents_per_process=PACK,
        startup_timeout_s=180.0,
        run_id=f"bench-live-{uuid.uuid4().hex[:8]}",
        live_port=port,
        live_wait_s=30.0 if way == "watched" else 0.0,  # the flight starts once subscribed
    )
    try:
        result = run_distributed(scenario, out=tmp / f"run-{way}.mcap", options=options)
    finally:
        if thread is not None:
            thread.join(timeout=130)
        for w in watcher:
            w.close()
    steps_per_s = result.summary.steps_per_s
    return {
        "way": way,
        "wall_s": result.summary.wall_time_s,
        "steps_per_s": steps_per_s,
        "exit": result.exit_code,
        "received": watcher[0].frames if watcher else None,
    }


def _median(rows: list[dict[str, Any]], way: str, field: str = "steps_per_s") -> float | None:
    values = [r[field] for r in rows if r["way"] == way and r.get(field)]
    return statistics.median(values) if values else None


def measure(
    level: str, agents: int, steps: int, reps: int, controller: str, tmp: Path
) -> dict[str, Any]:
    scenario = scenario_for(agents, steps=steps, controller=controller)
    flight: Callable[[cfg.Scenario, str, Path], dict[str, Any]] = (
        sim_flight if level == "sim" else run_flight
    )
    flight(scenario_for(agents, steps=2, controller=controller), "off", tmp)  # warm: numba, caches
    rows = []
    for rep in range(reps):
        for way in WAYS:
            row = flight(scenario, way, tmp)
            row["rep"] = rep
            rows.append(row)
            cpu = row.get("cpu_ms_per_step") or 0.0
            print(f"  {level} N={agents} {controller} {way}: {row['steps_per_s']:.2f} steps/s,",
                  f"{cpu:.1f} ms CPU/step", file=sys.stderr)  # fmt: skip
    base = _median(rows, "off")
    base_cpu = _median(rows, "off", "cpu_ms_per_step")
    summary = {}
    for way in WAYS:
        median = _median(rows, way)
        cost = None if base is None or median is None else 1.0 - median / base
        cpu = _median(rows, way, "cpu_ms_per_step")
        cpu_cost = None if base_cpu is None or cpu is None else cpu / base_cpu - 1.0
        summary[way] = {
            "steps_per_s": median,
            "cost": cost,
            "cpu_ms_per_step": cpu,
            "cpu_cost": cpu_cost,
            "sink_ms_per_step": _median(rows, way, "sink_ms_per_step"),
            "sink_share": _median(rows, way, "sink_share"),
        }
    return {
        "level": level,
        "agents": agents,
        "steps": steps,
        "controller": controller,
        "reps": reps,
        "ways": summary,
        "rows": rows,
    }


def _cell(way: dict[str, Any]) -> str:
    value, cost = way["steps_per_s"], way["cost"]
    if value is None:
        return "-"
    return f"{value:.2f}" if cost is None else f"{value:.2f} ({100 * cost:+.1f}%)"


def _cpu_cell(way: dict[str, Any]) -> str:
    value, cost = way["cpu_ms_per_step"], way["cpu_cost"]
    if value is None:
        return "-"
    return f"{value:.1f}" if cost is None else f"{value:.1f} ({100 * cost:+.1f}%)"


def _print(results: list[dict[str, Any]]) -> None:
    print("live view cost: lockstep steps/s without and with --live (median of the reps)")
    print(f"{'level':<5} {'N':>4} {'controller':<12} {'off':>9} {'served':>14} {'watched':>14}")
    for r in results:
        off, served, watched = (_cell(r["ways"][way]) for way in WAYS)
        print(
            f"{r['level']:<5} {r['agents']:>4} {r['controller']:<12} {off:>9} "
            f"{served:>14} {watched:>14}"
        )
    print("(cost: 1 - steps/s / steps/s off; a negative cost is noise of a shared machine)")
    cpu_rows = [r for r in results if r["ways"]["off"]["cpu_ms_per_step"] is not None]
    if cpu_rows:
        print("CPU of this process per step, ms (sim: world, agents, recorder, the live view's")
        print("threads, and in `watched` the client's reading too), median of the reps")
        print(f"{'level':<5} {'N':>4} {'controller':<12} {'off':>9} {'served':>14} {'watched':>14}")
        for r in cpu_rows:
            off, served, watched = (_cpu_cell(r["ways"][way]) for way in WAYS)
            print(
                f"{r['level']:<5} {r['agents']:>4} {r['controller']:<12} {off:>9} "
                f"{served:>14} {watched:>14}"
            )
        print("time in the live view's calls on the lockstep path, ms per step (share of the")
        print("flight's wall time), median of the reps")
        for r in cpu_rows:
            cells = []
            for way in WAYS[1:]:
                spent, share = r["ways"][way]["sink_ms_per_step"], r["ways"][way]["sink_share"]
                cells.append("-" if spent is None else f"{way} {spent:.3f} ({100 * share:.2f}%)")
            print(f"{r['level']:<5} {r['agents']:>4} {r['controller']:<12} " + "  ".join(cells))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="a short version (a smoke run)")
    parser.add_argument("--agents", type=int, default=None)
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--reps", type=int, default=None)
    parser.add_argument(
        "--levels", nargs="+", choices=("sim", "run"), default=["sim", "run"], help="what to fly"
    )
    parser.add_argument(
        "--controllers", nargs="+", default=["dmpc", "none"], help="dmpc, and the no-work floor"
    )
    args = parser.parse_args(argv)
    agents = args.agents or (QUICK_AGENTS if args.quick else AGENTS)
    steps = args.steps or (QUICK_STEPS if args.quick else STEPS)
    reps = args.reps or (QUICK_REPS if args.quick else REPS)
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-live-") as folder:
        for level in args.levels:
            for controller in args.controllers:
                results.append(measure(level, agents, steps, reps, controller, Path(folder)))
    if args.json:
        print(json.dumps({"results": results}))
    else:
        _print(results)


if __name__ == "__main__":
    main()
