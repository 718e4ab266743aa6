"""The launcher's supervisor: starts a run's processes, watches them, applies process faults,
stops them (docs/architecture.md, "The distributed runtime", "Supervision").

Written against the :class:`~swarm.transport.bus.Bus` protocol and a small process-control
interface (:class:`ProcessControl`: spawn; :class:`Process`: pid, poll, send_signal), so that a
unit test drives it with :class:`~swarm.transport.bus.InMemoryBus` and fake processes, and the
launcher (swarm/run/launcher.py) with zenoh and real processes.

States, in order: ``compiling`` (numba's kernels, first run only) -> ``starting`` (every
expected presence token within the startup timeout) -> ``running`` (until the world exits) ->
``stopping`` (SIGINT, SIGTERM, SIGKILL within the stop budget) -> ``finished``, with one
:class:`Outcome`. Every transition is logged and kept in :attr:`Report.transitions`.

One thread decides everything: the bus callbacks only note what they saw (under a lock) and the
supervision loop acts on it, so spawning, signalling and the books of which process is which
agent happen in one place. Process faults (swarm/faults/process.py, docs/faults.md) are carried
out here only: a request from the bus is done if it matches the scenario's schedule (action,
agent, step) and has not been done yet; anything else is rejected, counted and recorded as a
``fault_rejected`` event. A request for step k is held until the world's clock has announced
step k - 1 (the world asks for a step's faults right after that clock and waits for them before
announcing k): a forged request for a scheduled fault cannot bring it forward, and in a secure
run, where only the world can publish its clock (docs/security.md), it changes nothing at all.
"""

from __future__ import annotations

import contextlib
import enum
import logging
import signal
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.admission import WORLD_PUBLISHER
from swarm.core.messages import Clock, Event, MessageError, decode, encode
from swarm.faults.process import process_schedule
from swarm.run.external import external_role
from swarm.run.runtime import FAULT_DONE, LAUNCHER
from swarm.transport.bus import Bus

_log = logging.getLogger(__name__)

FAULT_REJECTED = "fault_rejected"
PROCESS_FAULT_KINDS = ("fault_kill", "fault_restart", "fault_freeze", "fault_thaw")
FINAL_CLOCK_STATES = ("done", "failed", "interrupted")

STOP_BUDGET_S = 5.0


class State(enum.Enum):
    COMPILING = "compiling"
    STARTING = "starting"
    RUNNING = "running"
    STOPPING = "stopping"
    FINISHED = "finished"


class Outcome(enum.Enum):
    OK = "ok"
    DEGRADED = "degraded"
    FAILED = "failed"
    INTERRUPTED = "interrupted"
    STARTUP_FAILED = "startup_failed"


EXIT_CODES = {
    Outcome.OK: 0,
    Outcome.FAILED: 1,
    Outcome.DEGRADED: 3,
    Outcome.STARTUP_FAILED: 4,
    Outcome.INTERRUPTED: 130,
}
"""The process exit code of each outcome (those of swarm/run/runtime.py's processes)."""

_OUTCOME_OF_WORLD_CODE = {code: outcome for outcome, code in EXIT_CODES.items()}


class Process(Protocol):
    """A started process, as far as the supervisor needs it."""

    @property
    def pid(self) -> int: ...

    def poll(self) -> int | None:
        """Its exit code, or None while it runs."""
        ...

    def send_signal(self, sig: int) -> None:
        """Send ``sig``; a process that has already exited is not an error."""
        ...


class ProcessControl(Protocol):
    def spawn(self, role: str, argv: Sequence[str]) -> Process:
        """Start ``argv`` as the process called ``role`` (names its log, its report line)."""
        ...


@dataclass(frozen=True)
class ProcessSpec:
    """One process to start: its role, its command line and the agents it hosts."""

    role: str
    argv: tuple[str, ...]
    agents: tuple[int, ...] = ()


@dataclass(frozen=True)
class SupervisorSettings:
    startup_timeout_s: float = 30.0
    """From the moment the processes are started (after any kernel compilation)."""
    stop_budget_s: float = STOP_BUDGET_S
    """SIGINT, SIGTERM, SIGKILL: every child gone within this."""
    poll_s: float = 0.02
    recorder_drain_s: float = 90.0
    """After the world's final clock, how long the recorder may take to finish by itself."""
    recorder_no_final_s: float = 3.0
    """The same when the world ended without a final clock (it died)."""
    agents_leave_s: float = 5.0
    """How long the agents may take to leave by themselves once the world has gone."""


@dataclass(frozen=True)
class Transition:
    t_s: float
    """Seconds since the supervisor started."""
    state: State
    why: str


@dataclass
class Report:
    """What the supervisor saw and did."""

    outcome: Outcome = Outcome.OK
    transitions: list[Transition] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    """Startup failure: the processes whose presence never showed (by role)."""
    lost_agents: list[int] = field(default_factory=list)
    """Agents whose token went away mid-run without a scheduled kill."""
    exited: dict[str, int] = field(default_factory=dict)
    """Processes that exited while they should have been running: role -> exit code."""
    faults_done: list[str] = field(default_factory=list)
    rejected_requests: int = 0
    final_clock: str = "unknown"
    """The world's final clock state as this supervisor saw it."""
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    """Every process started, by role: its exit code (None: it could not be stopped)."""
    reason: str = ""

    @property
    def exit_code(self) -> int:
        return EXIT_CODES[self.outcome]


def stop_processes(
    processes: Sequence[Process],
    *,
    budget_s: float = STOP_BUDGET_S,
    poll_s: float = 0.02,
) -> None:
    """SIGINT, then SIGTERM, then SIGKILL every process still running, all in parallel, within
    ``budget_s`` in all (a stopped process is continued first: it would not act on the others)."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGCONT)
    steps = (
        (signal.SIGINT, 0.5 * budget_s),
        (signal.SIGTERM, 0.3 * budget_s),
        (signal.SIGKILL, 0.15 * budget_s),
    )
    for sig, wait_s in steps:
        running = [p for p in processes if p.poll() is None]
        if not running:
            return
        for process in running:
            process.send_signal(sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(p.poll() is None for p in running):
            time.sleep(poll_s)


class _StopError(Exception):
    """Leave the supervision loop for the stopping state with this outcome."""

    def __init__(self, outcome: Outcome, why: str) -> None:
        super().__init__(why)
        self.outcome = outcome
        self.why = why


@dataclass
class _Seen:
    """What the bus callbacks saw, read and cleared by the loop (under :attr:`lock`)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    world_up: bool = False
    recorder_up: bool = False
    agents: set[int] = field(default_factory=set)
    gone: list[int] = field(default_factory=list)
    requests: list[Event] = field(default_factory=list)
    final_clock: str | None = None
    clock_step: int = -1
    """The step of the world's newest clock (-1 before the first)."""


class Supervisor:
    """Start, watch and stop one run's processes; see the module docstring."""

    def __init__(
        self,
        *,
        scenario: cfg.Scenario,
        run_id: str,
        world: ProcessSpec,
        recorder: ProcessSpec,
        agents: Sequence[ProcessSpec],
        control: ProcessControl,
        external_agents: Sequence[int] = (),
        connect: Callable[[], Bus],
        stop: threading.Event,
        settings: SupervisorSettings,
        compile_kernels: ProcessSpec | None = None,
        on_state: Callable[[State], None] | None = None,
        on_spawned: Callable[[], None] | None = None,
        progress: Callable[[int, int], None] | None = None,
        on_event: Callable[[Event], None] | None = None,
        before_stop: Callable[[Report], None] | None = None,
    ) -> None:
        self.scenario = scenario
        self.run_id = run_id
        self.settings = settings
        self.report = Report()
        self.state = State.STARTING
        self._world_spec = world
        self._recorder_spec = recorder
        self._agent_specs = list(agents)
        self._external = tuple(external_agents)
        """Agents started elsewhere (docs/protocol.md): awaited like the others, never spawned,
        signalled or faulted."""
        self._compile = compile_kernels
        self._control = control
        self._connect = connect
        self._stop = stop
        self._on_state = on_state
        self._on_spawned = on_spawned
        self._progress = progress
        self._on_event = on_event
        self._before_stop = before_stop
        """Called with the report as it stands when stopping begins (the launcher reads the
        logs of a failed start then, before the signals add to them)."""
        self._seen = _Seen()
        self._started = time.monotonic()
        self._processes: list[tuple[str, Process]] = []
        """The processes to watch and stop: the run's."""
        self._done: list[tuple[str, Process]] = []
        """Processes that did their job and ended before the run's started (the compiler)."""
        self._agent_process: dict[int, tuple[ProcessSpec, Process]] = {}
        """The process of each agent that has one of its own (a faulted agent always has)."""
        self._frozen: set[int] = set()
        self._expected_gone: dict[int, int] = {}
        """Per agent, token disappearances still to come from scheduled kills."""
        self._killed: list[Process] = []
        """Processes killed as scheduled (their exit is no surprise)."""
        self._pending = {
            (a.step, a.agent, a.action)
            for acts in process_schedule(scenario).values()
            for a in acts
        }
        self._seq = 0
        self._bus: Bus | None = None
        self._bus_lock = threading.Lock()
        self._closed = False
        self._world: Process | None = None
        self._recorder: Process | None = None

    # -- the loop ----------------------------------------------------------------------------
    def run(self) -> Report:
        """Supervise the run from start to finish; never raises for what a child does."""
        try:
            try:
                if self._compile is not None:
                    self._compiling(self._compile)
                self._starting()
                self._running()
                self._finishing()
            except _StopError as stop:
                self.report.outcome = stop.outcome
                self.report.reason = stop.why
                self._enter(State.STOPPING, stop.why)
            else:
                self._enter(State.STOPPING, "the world has finished")
        finally:
            if self._before_stop is not None:
                with contextlib.suppress(Exception):
                    self._before_stop(self.report)
            stop_processes(
                [p for _r, p in self._processes],
                budget_s=self.settings.stop_budget_s,
                poll_s=self.settings.poll_s,
            )
            self._close_bus()
            self.report.exit_codes = {role: p.poll() for role, p in self._done + self._processes}
            self.report.final_clock = self._seen.final_clock or "unknown"
            self._enter(State.FINISHED, self.report.outcome.value)
        return self.report

    def _enter(self, state: State, why: str) -> None:
        self.state = state
        t_s = time.monotonic() - self._started
        self.report.transitions.append(Transition(t_s=t_s, state=state, why=why))
        _log.info("run %s: %s (%s) at %.2f s", self.run_id, state.value, why, t_s)
        if self._on_state is not None:
            self._on_state(state)

    def _check_stop(self) -> None:
        if self._stop.is_set():
            raise _StopError(Outcome.INTERRUPTED, f"interrupted while {self.state.value}")

    def _spawn(self, spec: ProcessSpec) -> Process:
        process = self._control.spawn(spec.role, spec.argv)
        self._processes.append((spec.role, process))
        return process

    def _compiling(self, spec: ProcessSpec) -> None:
        self._enter(State.COMPILING, "numba's kernels are not in its cache yet")
        process = self._spawn(spec)
        while (code := process.poll()) is None:
            self._check_stop()
            time.sleep(self.settings.poll_s)
        self._done.append((spec.role, process))
        self._processes.remove((spec.role, process))
        if code != 0:
            self.report.exited[spec.role] = code
            raise _StopError(Outcome.STARTUP_FAILED, f"compiling the kernels failed (exit {code})")

    def _starting(self) -> None:
        self._enter(State.STARTING, "starting the processes")
        self._check_stop()
        deadline = time.monotonic() + self.settings.startup_timeout_s
        self._world = self._spawn(self._world_spec)
        threading.Thread(target=self._open_bus, name="supervisor-bus", daemon=True).start()
        self._check_stop()
        self._recorder = self._spawn(self._recorder_spec)
        for spec in self._agent_specs:
            self._check_stop()  # each start costs a fork on a loaded machine: stop sooner
            process = self._spawn(spec)
            if len(spec.agents) == 1:
                self._agent_process[spec.agents[0]] = (spec, process)
        if self._on_spawned is not None:
            self._on_spawned()
        while True:
            self._check_stop()
            missing = self._missing()
            if not missing:
                self._enter(State.RUNNING, "every process is up")
                return
            for role, process in self._processes:
                if (code := process.poll()) is not None and role not in self.report.exited:
                    self.report.exited[role] = code
                    self.report.missing = missing
                    raise _StopError(Outcome.STARTUP_FAILED, f"{role} exited with code {code}")
            if time.monotonic() > deadline:
                self.report.missing = missing
                raise _StopError(
                    Outcome.STARTUP_FAILED,
                    f"not up within {self.settings.startup_timeout_s:g} s: {', '.join(missing)}",
                )
            time.sleep(self.settings.poll_s)

    def _missing(self) -> list[str]:
        with self._seen.lock:
            missing = [] if self._seen.world_up else [self._world_spec.role]
            if not self._seen.recorder_up:
                missing.append(self._recorder_spec.role)
            for spec in self._agent_specs:
                if not set(spec.agents) <= self._seen.agents:
                    missing.append(spec.role)
            missing += [external_role(a) for a in self._external if a not in self._seen.agents]
        return missing

    def _running(self) -> None:
        assert self._world is not None and self._recorder is not None
        while self._world.poll() is None:
            self._check_stop()
            self._apply_requests()
            self._note_losses()
            self._note_exits()
            time.sleep(self.settings.poll_s)
        self._apply_requests()
        self._note_losses()
        code = self._world.poll()
        assert code is not None
        outcome = _OUTCOME_OF_WORLD_CODE.get(code, Outcome.FAILED)
        if outcome is Outcome.OK and (self.report.lost_agents or self.report.exited):
            outcome = Outcome.DEGRADED
        self.report.outcome = outcome
        if outcome is not Outcome.OK:
            self.report.reason = f"the world exited with code {code}"

    def _note_losses(self) -> None:
        with self._seen.lock:
            gone, self._seen.gone = self._seen.gone, []
        for agent in gone:
            if self._expected_gone.get(agent, 0) > 0:
                self._expected_gone[agent] -= 1
                continue
            if agent in self.report.lost_agents:
                continue
            self.report.lost_agents.append(agent)
            _log.warning("run %s: agent %d lost (degraded)", self.run_id, agent)

    def _note_exits(self) -> None:
        with self._seen.lock:
            if self._seen.final_clock is not None:
                return  # after the final clock, processes leave as they should
        for role, process in self._processes:
            code = process.poll()
            if code is None or role in self.report.exited or role == self._world_spec.role:
                continue
            if role == self._recorder_spec.role and code == 0:
                continue  # a recorder that ends cleanly has written the final clock
            if any(p is process for p in self._killed):
                continue  # a scheduled kill
            self.report.exited[role] = code
            _log.warning("run %s: %s exited unexpectedly (code %d)", self.run_id, role, code)
            if role == self._recorder_spec.role:
                raise _StopError(Outcome.FAILED, f"the recorder exited with code {code}")

    def _finishing(self) -> None:
        """The recorder finishes by itself once it has written the final clock and drained the
        rest (it may lag behind a busy run); then the agents leave as the world has gone."""
        assert self._recorder is not None
        with self._seen.lock:
            ended = self._seen.final_clock is not None
        limit = self.settings.recorder_drain_s if ended else self.settings.recorder_no_final_s
        deadline = time.monotonic() + limit
        # A signal meanwhile cuts the waits short; the outcome stays the world's.
        while self._recorder.poll() is None and time.monotonic() < deadline:
            if self._stop.is_set():
                return
            time.sleep(self.settings.poll_s)
        deadline = time.monotonic() + self.settings.agents_leave_s
        while time.monotonic() < deadline and any(p.poll() is None for _r, p in self._processes):
            if self._stop.is_set():
                return
            time.sleep(self.settings.poll_s)

    # -- process faults (the one place they are carried out) -------------------------------
    def _apply_requests(self) -> None:
        with self._seen.lock:
            now = self._seen.clock_step
            # Held until the world has announced the step before theirs (the module docstring);
            # one the world never reaches is never done.
            due = [e for e in self._seen.requests if e.step <= now + 1]
            self._seen.requests = [e for e in self._seen.requests if e not in due]
        for event in due:
            what = event.kind.removeprefix("fault_")
            agent = keys.agent_of(f"{keys.run_prefix(self.run_id)}/{event.source}/cmd")
            wanted = (event.step, agent, what)
            if agent is None or wanted not in self._pending or agent not in self._agent_process:
                self.report.rejected_requests += 1
                _log.warning(
                    "run %s: rejected fault request %s for %r at step %d (not in the schedule,"
                    " or done already)",
                    self.run_id,
                    event.kind,
                    event.source,
                    event.step,
                )
                self._say(event, FAULT_REJECTED, f"{event.kind} {event.source!r}", event.source)
                continue
            self._pending.discard(wanted)
            pid = self._apply(agent, what)
            done = f"{what} agent {agent} (pid {pid})"
            self.report.faults_done.append(done)
            self._say(event, FAULT_DONE, done, f"agent/{agent}:{what}")

    def _apply(self, agent: int, what: str) -> int:
        spec, process = self._agent_process[agent]
        if what == "kill":
            self._killed.append(process)
            self._expected_gone[agent] = self._expected_gone.get(agent, 0) + 1
            process.send_signal(signal.SIGKILL)
        elif what == "restart":
            role = f"{spec.role}-restarted"
            restarted = ProcessSpec(role, (*spec.argv, "--incarnation", "1"), spec.agents)
            process = self._spawn(restarted)
            self._agent_process[agent] = (restarted, process)
        elif what == "freeze":
            self._frozen.add(agent)
            process.send_signal(signal.SIGSTOP)
        else:
            self._frozen.discard(agent)
            process.send_signal(signal.SIGCONT)
        return process.pid

    def _say(self, cause: Event, kind: str, detail: str, source: str) -> None:
        with self._bus_lock:
            bus = self._bus
        if bus is None:
            return
        seq, self._seq = self._seq, self._seq + 1
        event = Event(
            publisher=LAUNCHER,
            step=cause.step,
            seq=seq,
            t_s=cause.t_s,
            kind=kind,
            detail=detail,
            source=source,
        )
        try:
            bus.publish(keys.events(self.run_id), encode(event))
        except Exception:  # the bus closed under us: the run is ending anyway
            _log.debug("could not publish %s", kind, exc_info=True)

    # -- the bus (its callbacks only note what they see) ----------------------------------
    def _open_bus(self) -> None:
        try:
            bus = self._connect()
        except Exception as exc:  # zenoh.ZError: the world never listened
            _log.warning("run %s: cannot reach the run's bus: %s", self.run_id, exc)
            return
        with self._bus_lock:
            if self._closed:
                bus.close()
                return
            self._bus = bus
        bus.subscribe(keys.clock(self.run_id), self._on_clock)
        bus.subscribe(keys.events(self.run_id), self._on_events)
        bus.watch_alive(keys.world_alive(self.run_id), self._on_world)
        bus.watch_alive(keys.recorder_alive(self.run_id), self._on_recorder)
        bus.watch_alive(keys.agents_alive(self.run_id), self._on_agent)

    def _close_bus(self) -> None:
        with self._bus_lock:
            self._closed = True
            bus, self._bus = self._bus, None
        if bus is not None:
            bus.close()

    def _on_world(self, _key: str, alive: bool) -> None:
        with self._seen.lock:
            self._seen.world_up = self._seen.world_up or alive

    def _on_recorder(self, _key: str, alive: bool) -> None:
        with self._seen.lock:
            self._seen.recorder_up = self._seen.recorder_up or alive

    def _on_agent(self, key: str, alive: bool) -> None:
        agent = keys.agent_of(key.removesuffix("/alive") + "/cmd")
        if agent is None:
            return
        with self._seen.lock:
            if alive:
                self._seen.agents.add(agent)
            elif agent in self._seen.agents and self._seen.final_clock is None:
                self._seen.gone.append(agent)

    def _on_clock(self, _key: str, payload: bytes) -> None:
        try:
            clock = decode(payload, Clock)
        except MessageError:
            return
        if clock.publisher != WORLD_PUBLISHER:
            return  # not the world's clock (docs/admission.md)
        if self._progress is not None and clock.state == "running":
            self._progress(clock.step, self.scenario.time.steps)
        with self._seen.lock:
            if clock.state == "running":
                self._seen.clock_step = clock.step
            if clock.state in FINAL_CLOCK_STATES:
                self._seen.final_clock = clock.state

    def _on_events(self, _key: str, payload: bytes) -> None:
        try:
            event = decode(payload, Event)
        except MessageError:
            return
        if event.kind in PROCESS_FAULT_KINDS:
            with self._seen.lock:
                self._seen.requests.append(event)
        if self._on_event is not None:
            with contextlib.suppress(Exception):
                self._on_event(event)
