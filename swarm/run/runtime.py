"""The distributed runtime's processes: world, agents and recorder, each over its own zenoh session.

Each ``run_*`` function is the body of one CLI command (``swarm world``, ``swarm agent``,
``swarm record``); it blocks until the run ends and returns the process exit code. They reuse the
nodes of the in-process runner unchanged (world/node.py, agents/node.py,
swarm/recording/writer.py); what is added here is presence (liveliness tokens), the lockstep
barrier over the network, the realtime clock, and clean shutdown on SIGINT/SIGTERM. Each process
opens its own ZenohBus; everything after that is written against the Bus protocol.

Presence keys: ``swarm/<run>/agent/<i>/alive``, ``swarm/<run>/recorder/alive``,
``swarm/<run>/world/alive``.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.admission import WORLD_PUBLISHER
from swarm.core.messages import Clock, Event, MessageError, decode
from swarm.faults.process import ProcessAction, process_schedule
from swarm.transport.bus import Bus
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

if TYPE_CHECKING:
    from swarm.recording.writer import LiveSink

# Each role imports its own node in its ``run_*`` function: a process imports only what its
# role runs (the recorder no numba, the world no agent; docs/decisions.md, "What a process
# imports at startup").

_log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_DEGRADED = 3
EXIT_STARTUP = 4
EXIT_INTERRUPTED = 130

FINAL_STATES = ("done", "failed", "interrupted")


class StopFlag:
    """Set by SIGINT/SIGTERM; the process loops poll it and shut down cleanly.

    A process that has not finished shutting down ``grace_s`` after the first signal (a call
    blocked in the transport, a peer that vanished mid-send) exits anyway: whoever sent the signal
    must be able to count on it.
    """

    def __init__(self, grace_s: float = 3.0) -> None:
        self.event = threading.Event()
        self.signal: int | None = None
        self.grace_s = grace_s

    def install(self) -> None:
        def force_exit() -> None:
            _log.error(
                "still running %.1f s after signal %s: exiting now", self.grace_s, self.signal
            )
            os._exit(EXIT_INTERRUPTED)

        def handler(signum: int, _frame: FrameType | None) -> None:
            if not self.event.is_set():
                timer = threading.Timer(self.grace_s, force_exit)
                timer.daemon = True
                timer.start()
            self.signal = signum
            self.event.set()

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)

    @property
    def is_set(self) -> bool:
        return self.event.is_set()


@dataclass(frozen=True)
class WorldSettings:
    time_mode: str = "lockstep"  # or "realtime"
    speed: float = 1.0
    startup_timeout_s: float = 30.0
    step_timeout_s: float = 10.0
    """Lockstep: how long to wait for a live agent's command before holding its input."""
    fault_timeout_s: float = 30.0
    """How long to wait for a process fault to take effect (a restarted process to come up)."""
    recorder_linger_s: float = 60.0
    """After the final clock, how long to keep the router up for a recorder still draining."""


LAUNCHER = "launcher"
"""Publisher name of the launcher's events (it carries out process faults and says so)."""
FAULT_DONE = "fault_done"


LIVENESS = ("kill", "restart")
"""Process faults whose effect the world sees in the agents' liveliness tokens."""


def run_world(
    scenario: cfg.Scenario,
    *,
    run_id: str,
    options: ZenohOptions,
    settings: WorldSettings,
    stop: StopFlag,
) -> int:
    """The world process: wait for every agent and the recorder, then run the steps.

    After its final clock the world keeps its session - the router every message passes
    through - until the recorder has finished (its liveliness token is gone), at most
    ``settings.recorder_linger_s``: messages still queued for a recorder that lags behind
    would otherwise be lost with the router, the final clock among them.
    """
    recorder_up = threading.Event()
    recorder_gone = threading.Event()
    with ZenohBus(options) as bus:
        try:
            return _world_steps(
                bus,
                scenario,
                run_id=run_id,
                settings=settings,
                stop=stop,
                recorder_up=recorder_up,
                recorder_gone=recorder_gone,
            )
        finally:
            if recorder_up.is_set():
                _linger(recorder_gone, stop, settings.recorder_linger_s)


def _linger(recorder_gone: threading.Event, stop: StopFlag, limit_s: float) -> None:
    """Wait for the recorder to finish, at most ``limit_s``; after a signal at most 1.5 s more
    (the recorder then finalises at once, and this process must exit within StopFlag's grace
    period)."""
    deadline = time.monotonic() + limit_s
    signalled = False
    while not recorder_gone.wait(0.05):
        now = time.monotonic()
        if stop.is_set and not signalled:
            signalled = True
            deadline = min(deadline, now + 1.5)
        if now >= deadline:
            _log.warning("the recorder is still running: closing the session anyway")
            return


def _world_steps(
    bus: Bus,
    scenario: cfg.Scenario,
    *,
    run_id: str,
    settings: WorldSettings,
    stop: StopFlag,
    recorder_up: threading.Event,
    recorder_gone: threading.Event,
) -> int:
    from world.node import WorldNode

    realtime = settings.time_mode == "realtime"
    world = WorldNode(bus, run_id=run_id, scenario=scenario, late_commands=realtime)
    n = scenario.n_agents
    present: set[int] = set()
    lost: list[int] = []
    started = threading.Event()
    lock = threading.Lock()

    finished = threading.Event()

    def on_agent(key: str, alive: bool) -> None:
        agent = keys.agent_of(key.removesuffix("/alive") + "/cmd")
        if agent is None or not 1 <= agent <= n or finished.is_set():
            return  # after the final clock, agents leave as they should
        with lock:
            duplicate = alive and agent in present
            if alive:
                present.add(agent)
            else:
                present.discard(agent)
                if started.is_set() and agent not in expected_loss:
                    lost.append(agent)
        if duplicate:
            world.event("duplicate_agent", f"a second process claims agent {agent}", source=key)
            return
        if started.is_set():
            world.set_live(agent, alive)
            if not alive and agent in expected_loss:
                world.event("agent_killed", f"agent {agent} is gone (injected)", source=key)
            elif not alive:
                world.event("agent_lost", f"agent {agent} left the run", source=key)
            else:
                world.event("agent_joined", f"agent {agent} joined the run", source=key)

    acks: set[str] = set()
    expected_loss: set[int] = set()

    def on_event(_key: str, payload: bytes) -> None:
        try:
            event = decode(payload, Event)
        except MessageError:
            return  # the recorder notes bad payloads
        if event.publisher == LAUNCHER and event.kind == FAULT_DONE:
            with lock:
                acks.add(event.source)

    bus.subscribe(keys.events(run_id), on_event)
    bus.watch_alive(keys.agents_alive(run_id), on_agent)

    def on_recorder(_key: str, up: bool) -> None:
        if up:
            recorder_gone.clear()
            recorder_up.set()
        else:
            recorder_gone.set()

    bus.watch_alive(keys.recorder_alive(run_id), on_recorder)
    bus.declare_alive(keys.world_alive(run_id))

    deadline = time.monotonic() + settings.startup_timeout_s
    while not stop.is_set:
        with lock:
            ready = len(present) == n
        if ready and recorder_up.is_set():
            break
        if time.monotonic() > deadline:
            with lock:
                missing = sorted(set(range(1, n + 1)) - present)
            _log.error(
                "startup timeout: agents missing %s, recorder %s",
                missing,
                "up" if recorder_up.is_set() else "missing",
            )
            world.event("startup_failed", f"agents missing: {missing}")
            finished.set()
            world.finish("failed")
            return EXIT_STARTUP
        time.sleep(0.01)
    if stop.is_set:
        finished.set()
        world.finish("interrupted")
        return EXIT_INTERRUPTED
    started.set()

    def carry_out(action: ProcessAction) -> None:
        """Ask the launcher for a process fault and wait until it has taken effect."""
        i, what = action.agent, action.action
        tag = f"agent/{i}:{what}"
        if what == "kill":
            with lock:
                expected_loss.add(i)
        world.event(f"fault_{what}", f"agent {i}", source=f"agent/{i}")
        deadline = time.monotonic() + settings.fault_timeout_s
        while not stop.is_set and time.monotonic() < deadline:
            with lock:
                # kill and restart show in liveliness; freeze and thaw in the launcher's ack
                done = (i in present) == (what == "restart") if what in LIVENESS else tag in acks
            if done:
                break
            time.sleep(0.002)
        else:
            if not stop.is_set:
                world.event("fault_not_applied", f"{what} agent {i}: nothing happened")
        if what == "restart":
            with lock:
                expected_loss.discard(i)
        world.set_live(i, what in ("restart", "thaw"))

    schedule = process_schedule(scenario)
    period = scenario.time.ts_s / settings.speed
    t0 = time.monotonic()
    try:
        for k in range(scenario.time.steps):
            if stop.is_set:
                world.event("interrupted", f"signal {stop.signal}")
                finished.set()
                world.finish("interrupted")
                return EXIT_INTERRUPTED
            for action in schedule.get(k, ()):
                carry_out(action)
            world.publish_step()
            if realtime:
                remaining = t0 + (k + 1) * period - time.monotonic()
                stop.event.wait(max(remaining, 0.0))
            elif not world.wait_for_commands(settings.step_timeout_s):
                world.event("command_timeout", f"step {k}: waited {settings.step_timeout_s} s")
            missing = world.advance()
            if missing and not realtime:
                world.event("command_missing", f"step {k}: agents {missing} hold their input")
    except Exception as exc:  # a bug or bad data in the world: end the run cleanly
        _log.exception("world step failed")
        world.event("world_error", f"{type(exc).__name__}: {exc}")
        with lock:
            finished.set()
        world.finish("failed")
        return EXIT_FAILED
    with lock:
        finished.set()
    world.finish("done")
    return EXIT_DEGRADED if lost else EXIT_OK


def _world_watcher(bus: Bus, run_id: str, done: threading.Event) -> None:
    """Set ``done`` when the world leaves (its liveliness token goes: it has published its
    final clock and closed its session, or it died).

    Not the world's clock: a subscription to it would wake every agent process once more per
    step, on another thread, in the middle of its solve (measured: docs/decisions.md, "Agent
    processes end when the world leaves")."""

    def on_world(_key: str, alive: bool) -> None:
        if not alive:
            done.set()

    bus.watch_alive(keys.world_alive(run_id), on_world)


RECORDER_NICE = 10
"""How much lower the recorder process's scheduling priority is (``nice``)."""


def _lower_priority(increment: int) -> None:
    try:
        os.nice(increment)
    except OSError:  # not permitted here: run at the normal priority
        _log.debug("could not lower the recorder's priority", exc_info=True)


def run_agents(
    scenario: cfg.Scenario,
    *,
    run_id: str,
    agents: Sequence[int],
    options: ZenohOptions,
    stop: StopFlag,
    incarnation: int = 0,
    lockstep: bool = True,
) -> int:
    """One process hosting one or more agents over one zenoh session, each agent its own
    subscriptions and liveliness token (``incarnation`` > 0: a restart after a crash, see
    :class:`agents.node.AgentNode`; ``lockstep``: the world's time mode, see its
    ``wait_for_plans``).

    One session per process rather than one per agent: the world's router then forwards to one
    link per process, and the process runs one session's tasks instead of one per agent
    (measured side by side: docs/benchmarks.md, "Side by side"; docs/decisions.md, "One zenoh
    session per agent process")."""
    from agents.node import AgentNode

    done = threading.Event()
    nodes: list[AgentNode] = []
    bus: Bus = ZenohBus(options)
    try:
        _world_watcher(bus, run_id, done)
        for agent in agents:
            # Inline: each agent works in its own subscriptions' callback threads.
            node = AgentNode(
                bus,
                run_id=run_id,
                scenario=scenario,
                agent=agent,
                inline=True,
                incarnation=incarnation,
                wait_for_plans=lockstep,
            )
            nodes.append(node)
            bus.declare_alive(keys.alive(run_id, agent))
        while not (done.is_set() or stop.is_set):
            done.wait(0.1)
    finally:
        for node in nodes:
            node.close()
        bus.close()
    return EXIT_INTERRUPTED if stop.is_set and not done.is_set() else EXIT_OK


def run_recorder(
    scenario: cfg.Scenario,
    *,
    run_id: str,
    out: Path,
    options: ZenohOptions,
    stop: StopFlag,
    metadata: dict[str, str],
    quiet_s: float = 0.2,
    quiet_polls: int = 4,
    drain_limit_s: float = 60.0,
    live: LiveSink | None = None,
) -> int:
    """Record ``swarm/<run>/**`` until the world's final clock, then drain and finalise;
    ``live`` (``--live``, swarm/recording/live.py) also gets the derived Foxglove views.

    "Final clock" means the one this recorder has *written*, from the world's publisher; a
    running clock after it shows that it was not the world's, and recording goes on
    (docs/admission.md, "The recorder"). The world publishes in order, so once its final
    clock is in the file every earlier world message is too, however far the
    recorder lags behind a busy run. Then the agents' trailing telemetry is drained (until
    ``quiet_s`` without a message recorded from a publisher that may send it, seen by at least
    ``quiet_polls`` polls in a row, 50 ms apart, that found nothing new - so a process paused
    for longer than ``quiet_s`` (a descheduled VM) still gives its zenoh threads time to
    deliver; rejected payloads and impostors do not count, so a flood of garbage, repeats or
    impostors cannot hold the run's end open - at most ``drain_limit_s``).

    Killed with SIGKILL at any moment, the recorder leaves a file that ``swarm log recover``
    reads to within 1 s of what it had received (swarm/recording/chunk_policy.py): this loop
    polls :meth:`~swarm.recording.writer.Recorder.flush_if_due` so that this holds when the
    messages pause too.
    """
    # Off the critical path: the lockstep waits for the world and the agents, never for the
    # recorder (it may lag and catch up; BLOCK keeps every message). A lower priority lets it
    # run in the gaps of each step, when a core would otherwise idle, instead of preempting
    # them. Before the session opens: zenoh's threads inherit the calling thread's nice value.
    from swarm.recording.chunk_policy import DEFAULT_CHUNK_LIMITS
    from swarm.recording.writer import Recorder, sim_step_ns

    _lower_priority(RECORDER_NICE)
    out.parent.mkdir(parents=True, exist_ok=True)
    done = threading.Event()
    last_message = [time.monotonic()]
    final: list[str] = []
    clock_key = keys.clock(run_id)
    with ZenohBus(options) as bus, open(out, "wb") as stream:
        recorder = Recorder(
            stream,
            run_id=run_id,
            config_json=cfg.to_json(scenario),
            metadata=metadata,
            log_time_ns=time.time_ns,  # publish_time: the wall clock at receipt
            sim_step_ns=sim_step_ns(scenario),  # log_time: simulated time (writer.py, "Time")
            chunk_limits=DEFAULT_CHUNK_LIMITS,
            live=live,  # a SIGKILL costs at most ~1 s (the docstring)
        )
        status = "ok"
        try:

            def on_any(key: str, payload: bytes) -> None:
                if recorder.on_message(key, payload):
                    # Only what was written from a publisher that may send it holds the drain
                    # open: a flood of garbage, repeats or impostors does not.
                    last_message[0] = time.monotonic()
                if key == clock_key:
                    try:
                        clock = decode(payload, Clock)
                    except MessageError:
                        return
                    if clock.publisher != WORLD_PUBLISHER:
                        return  # recorded as an impostor; it ends nothing
                    if clock.state in FINAL_STATES:
                        final.append(clock.state)
                        done.set()
                    elif final:
                        # The world runs on: that final clock was not its own (a forgery).
                        final.clear()
                        done.clear()

            bus.subscribe(keys.all_keys(run_id), on_any)
            bus.declare_alive(keys.recorder_alive(run_id))
            while True:
                while not (done.is_set() or stop.is_set):
                    done.wait(0.1)
                    recorder.flush_if_due()  # messages stopped coming: the chunk still goes out
                # Drain: agents' last telemetry can trail the world's final clock.
                drain_end = time.monotonic() + drain_limit_s
                seen, quiet = last_message[0], 0
                while (
                    time.monotonic() < drain_end
                    and (time.monotonic() - last_message[0] < quiet_s or quiet < quiet_polls)
                    and not stop.is_set  # a signal during the drain: finalise now
                    and done.is_set()
                ):
                    time.sleep(0.05)
                    recorder.flush_if_due()
                    quiet = quiet + 1 if last_message[0] == seen else 0
                    seen = last_message[0]
                if done.is_set() and time.monotonic() >= drain_end:
                    _log.warning(
                        "recorder: the drain after the final clock ended at its limit of %.0f s "
                        "(messages of the run still coming)",
                        drain_limit_s,
                    )
                if done.is_set() or stop.is_set:
                    break
            if stop.is_set and not done.is_set():
                status = "interrupted"
            elif final and final[-1] != "done":
                status = final[-1]
        except BaseException as exc:
            recorder.close(status="failed", error=f"{type(exc).__name__}: {exc}")
            raise
        finally:
            recorder.close(status=status)
    return EXIT_INTERRUPTED if status == "interrupted" else EXIT_OK
