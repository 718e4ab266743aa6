"""The single-process runner behind ``swarm sim``: world + agents + recorder on an in-memory bus.

The same :class:`~world.node.WorldNode`, :class:`~agents.node.AgentNode` and
:class:`~swarm.recording.writer.Recorder` that the distributed runtime runs in separate
processes are joined here by :class:`~swarm.transport.bus.InMemoryBus`, in lockstep: the world
publishes step k, every agent handles its bundle, the world integrates to k+1. Everything is
deterministic for a seed except the measured solve and wall times.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.node import AgentNode
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.frames import FloatArray
from swarm.core.messages import Event, MessageError, decode
from swarm.core.truth_series import truth_metrics
from swarm.faults.process import ProcessAction, process_schedule
from swarm.recording.writer import LiveSink, Recorder, ending, sim_step_ns
from swarm.results.failures import controller_failures
from swarm.results.summary import MessageCounts, RunSummary
from swarm.run.collector import RunCollector
from swarm.run.metadata import run_metadata
from swarm.run.sim_recorder import RecorderProcess
from swarm.transport.bus import InMemoryBus
from world.node import WorldNode

RECORDER_PROCESS_MIN_UAVS = 256
"""From this many UAVs ``swarm sim`` records in a second process by default (docs/decisions.md,
"A large swarm sim records in a second process"; docs/benchmarks.md has the measurement)."""

Progress = Callable[[int, int], None]
"""Called with (steps done, steps in all) after each step."""


@dataclass(frozen=True)
class SimResult:
    summary: RunSummary
    states: FloatArray
    """(K+1, N, 6) true states, for tests and analysis."""


def records_in_a_process(
    n_agents: int, requested: bool | None, *, live: LiveSink | None = None
) -> bool:
    """Whether ``run_sim`` records in a process of its own: as ``requested``, or (None) from
    :data:`RECORDER_PROCESS_MIN_UAVS` UAVs on without a live view, which takes the recorder's
    views in this process."""
    if requested is None:
        return live is None and n_agents >= RECORDER_PROCESS_MIN_UAVS
    if requested and live is not None:
        raise ValueError("the live view takes the recorder's views in this process")
    return requested


def _emulate(
    action: ProcessAction,
    agents: dict[int, AgentNode],
    frozen: set[int],
    world: WorldNode,
    bus: InMemoryBus,
    run_id: str,
    scenario: cfg.Scenario,
) -> None:
    """A process fault in one process (swarm/faults/process.py): what the distributed runtime
    does to the agent's process, done to its node."""
    i = action.agent
    if action.action == "kill":
        agents.pop(i).close()
    elif action.action == "restart":
        agents[i] = AgentNode(bus, run_id=run_id, scenario=scenario, agent=i, incarnation=1)
    elif action.action == "freeze":
        frozen.add(i)
    else:
        frozen.discard(i)
    world.set_live(i, action.action in ("restart", "thaw"))
    world.event(f"fault_{action.action}", f"agent {i}", source=f"agent/{i}")


def run_sim(
    scenario: cfg.Scenario,
    *,
    out: Path,
    run_id: str = "sim",
    progress: Progress | None = None,
    live: LiveSink | None = None,
    recorder_process: bool | None = None,
) -> SimResult:
    """Run ``scenario`` in one process, record it to ``out`` and return its summary; ``live``
    (``--live``, swarm/recording/live.py) also gets the derived Foxglove views as they are
    written.

    ``recorder_process``: record in a child process of its own (swarm/run/sim_recorder.py),
    beside the steps on a second core; None (the default) does so from
    :data:`RECORDER_PROCESS_MIN_UAVS` UAVs on, without ``live``. A sweep, whose runs already
    fill the cores, passes False."""
    started = time.perf_counter()
    out.parent.mkdir(parents=True, exist_ok=True)
    bus = InMemoryBus()
    world = WorldNode(bus, run_id=run_id, scenario=scenario)
    steps = scenario.time.steps
    recorder_process = records_in_a_process(scenario.n_agents, recorder_process, live=live)
    sim_clock_ns: Callable[[], int] = lambda: round(world.model.t_s * 1e9)  # noqa: E731
    config_json, metadata = cfg.to_json(scenario), run_metadata(scenario, mode="sim")
    with contextlib.ExitStack() as stack:
        recorder: Recorder | RecorderProcess
        if recorder_process:
            recorder = stack.enter_context(
                RecorderProcess(
                    out, run_id=run_id, config_json=config_json, metadata=metadata,
                    publish_time_ns=sim_clock_ns, sim_step_ns=sim_step_ns(scenario),
                )
            )  # fmt: skip
        else:
            stream = stack.enter_context(open(out, "wb"))
            recorder = stack.enter_context(
                Recorder(
                    stream, run_id=run_id, config_json=config_json, metadata=metadata,
                    log_time_ns=sim_clock_ns, sim_step_ns=sim_step_ns(scenario), live=live,
                )
            )  # fmt: skip
        batched = recorder if isinstance(recorder, RecorderProcess) else None
        recorder.attach(bus)
        collector = RunCollector(scenario.n_agents)
        collector.attach(bus, run_id)
        events: list[Event] = []

        def on_event(_key: str, payload: bytes) -> None:
            with contextlib.suppress(MessageError):
                events.append(decode(payload, Event))

        bus.subscribe(keys.events(run_id), on_event)
        agents: dict[int, AgentNode] = {
            i: AgentNode(bus, run_id=run_id, scenario=scenario, agent=i)
            for i in range(1, scenario.n_agents + 1)
        }
        frozen: set[int] = set()
        schedule = process_schedule(scenario)
        try:
            for k in range(steps):
                for action in schedule.get(k, ()):
                    _emulate(action, agents, frozen, world, bus, run_id, scenario)
                world.publish_step()
                for i, agent in agents.items():
                    if i not in frozen:
                        agent.spin_once()
                world.advance()
                if batched is not None:
                    batched.flush()  # the step's messages to the recorder process
                if progress is not None:
                    progress(k + 1, steps)
            world.finish("done")
        except BaseException as exc:  # Ctrl-C: the run was interrupted, not failed
            world.finish(ending(exc)[0])
            raise
        finally:
            published = bus.published
            bus.close()
    offsets = np.asarray(scenario.formation.offsets_m, dtype=np.float64)
    series = collector.series(offsets)
    failures = controller_failures(events)
    summary = RunSummary(
        scenario=scenario.name,
        controller=scenario.controller.kind,
        agents=scenario.n_agents,
        steps=steps,
        seed=scenario.seed,
        dt=scenario.time.ts_s,
        mcap=str(out),
        wall_time_s=time.perf_counter() - started,
        steps_per_s=None,
        startup_s=None,
        metrics=truth_metrics(
            series, offsets_m=offsets, ts_s=scenario.time.ts_s, solve_ms=collector.solve_ms
        ),
        messages=MessageCounts(
            # a telemetry carried in a command is a message of its own (docs/protocol.md)
            published=published + recorder.carried,
            recorded=recorder.recorded,
            lost=None,
            duplicated=None,
        ),
        degraded=bool(failures),
        complete=None,
        lost_agents=[],
        events=None,
        status=None,
        warnings=[],
        exit=None,
        controller_errors=failures,
    )
    return SimResult(summary=summary, states=series.states)
