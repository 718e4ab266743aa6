"""In-process timings of the work a lockstep step does (the world model, encode/decode of the
real messages of one step, the CPU cost of starting a process) and the per-step breakdown of a
run's time (used by :mod:`benchmarks.bench_runtime`)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks.runtime_layouts import SCENARIO, Layout, scenario_for
from swarm.core.messages import (
    Clock,
    Command,
    Event,
    Message,
    Plan,
    Sensors,
    Telemetry,
    Truth,
    decode,
    encode,
)
from world.simulation import WorldModel

CODEC_REPS = 20
WORLD_REPS = 20
WORLD_WARMUP = 3


def _median_s(fn: Callable[[], object], reps: int) -> float:
    times = []
    for _ in range(reps):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return float(np.median(times))


def codec_costs(
    messages: list[tuple[str, int, Message]], *, processes: int, reps: int = CODEC_REPS
) -> dict[str, float]:
    """Encode/decode cost (ms) of the real messages of one recorded step (the middle one).

    ``world``: what the world process encodes (clock, truth, sensors) and decodes (commands);
    ``recorder``: decoding every message; ``all``: every process, each message encoded once
    and decoded by each receiver (recorder, addressee, and the clock by the launcher and every
    agent process). ``decode`` is the validating :func:`swarm.core.messages.decode`.
    """
    stamped = [m for _k, _t, m in messages if not isinstance(m, Event)]
    if not stamped:
        return {}
    steps = sorted({m.step for m in stamped})
    middle = steps[len(steps) // 2]
    step = [m for m in stamped if m.step == middle]
    payloads = [(type(m), encode(m)) for m in step]
    receivers: dict[type[Message], int] = {
        Clock: processes,  # the recorder, the launcher and one watcher per agent process
        Truth: 1,
        Sensors: 2,
        Command: 2,
        Telemetry: 1,
        Plan: 2,
    }

    def enc(types: tuple[type[Message], ...]) -> float:
        chosen = [m for m in step if isinstance(m, types)]
        return _median_s(lambda: [encode(m) for m in chosen], reps)

    def dec(types: tuple[type[Message], ...], weighted: bool = False) -> float:
        chosen = [(t, p) for t, p in payloads if issubclass(t, types)]
        work = [(t, p) for t, p in chosen for _ in range(receivers[t] if weighted else 1)]
        return _median_s(lambda: [decode(p, t) for t, p in work], reps)

    every = tuple(receivers)
    world = enc((Clock, Truth, Sensors)) + dec((Command,))
    return {
        "step": float(middle),
        "messages": float(len(step)),
        "bytes": float(sum(len(p) for _t, p in payloads)),
        "world_ms": 1e3 * world,
        "recorder_ms": 1e3 * dec(every),
        "all_ms": 1e3 * (enc(every) + dec(every, weighted=True)),
    }


def world_model_ms(agents: int, *, reps: int = WORLD_REPS, warmup: int = WORLD_WARMUP) -> float:
    """The world process's model work per step (sensor bundles + integration), ms, p50."""
    model = WorldModel(scenario_for(agents, steps=reps + warmup + 1, controller="none"))
    zero = np.zeros((agents, 3))
    times = []
    for k in range(warmup + reps):
        started = time.perf_counter()
        model.sensor_bundles()
        model.advance(zero)
        if k >= warmup:
            times.append(time.perf_counter() - started)
    return 1e3 * float(np.median(times))


_PROBE = textwrap.dedent(
    """
    import sys, time
    import cli, swarm.run.runtime
    from agents.agent import AgentLogic
    from swarm.core import config as cfg
    from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions
    s = cfg.apply_overrides(
        cfg.load_scenario(sys.argv[1]), source=sys.argv[1], agents=int(sys.argv[2])
    )
    AgentLogic(s, 2)
    bus = ZenohBus(ZenohOptions())
    print(time.process_time())
    bus.close()
    """
)


def process_start_cpu_s(agents: int, reps: int = 2) -> float:
    """CPU seconds (user + sys) one agent process spends before it can run a step.

    A fresh interpreter imports the runtime, loads the scenario, builds one agent (numba kernel
    from its cache included) and opens a zenoh session, then reports its own CPU time (its
    shutdown is not counted); the least of ``reps``.
    """
    costs = []
    for _ in range(reps):
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, SCENARIO, str(agents)],
            check=True,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
        )
        costs.append(float(done.stdout.split()[-1]))
    return min(costs)


# -- realtime pacing ----------------------------------------------------------------------------


def _per_step_ms(steps_per_s: float | None) -> float | None:
    return 1e3 / steps_per_s if steps_per_s else None


def breakdown(
    layout: Layout,
    work: dict[str, Any],
    floor: dict[str, Any],
    solve_rows: tuple[dict[str, Any], dict[str, Any]],
    codec: dict[str, float],
    world_ms: float,
    start_cpu_s: float,
    n_cores: int,
) -> dict[str, Any]:
    """Where one configuration's step time goes, ms (lower bounds: CPU work / cores).

    ``solve_rows``: the (dmpc, none) runs whose agents' solve_ms give the solve work. For a
    packed layout these are the one-agent-per-process runs of the same N: an agent thread's
    solve_ms also counts the time it waits for the GIL held by the other agents of its process,
    so the packed run's own solve_ms overstates the work.
    """
    step = _per_step_ms(work["steps_per_s"])
    floor_step = _per_step_ms(floor["steps_per_s"])
    solve = solve_rows[0]["solve_p50_sum_over_agents_ms"] / n_cores
    floor_solve = solve_rows[1]["solve_p50_sum_over_agents_ms"] / n_cores
    rest = (
        step - floor_step - (solve - floor_solve)
        if step is not None and floor_step is not None
        else None
    )
    return {
        "config": layout.label,
        "role": layout.role,
        "step_ms": step,
        "floor_step_ms": floor_step,
        "solve_ms": solve,
        "floor_solve_ms": floor_solve,
        "solve_from": solve_rows[0]["config"],
        "rest_ms": rest,
        "world_model_ms": world_ms,
        "world_codec_ms": codec.get("world_ms"),
        "recorder_decode_ms": codec.get("recorder_ms"),
        "codec_all_per_core_ms": codec["all_ms"] / n_cores if codec else None,
        "step_messages": codec.get("messages"),
        "step_bytes": codec.get("bytes"),
        "startup_s": work["startup_s"],
        "floor_startup_s": floor["startup_s"],
        "startup_cpu_bound_s": layout.processes * start_cpu_s / n_cores,
    }
