"""The Supervisor (swarm/run/supervisor.py) on the in-memory bus with fake processes.

The test plays the world: it publishes the clock and the fault requests the world would, and
ends the fake world process. Each fake process declares the presence token of its role on the
shared :class:`InMemoryBus` when it starts (unless told not to) and withdraws it when it exits;
SIGSTOP makes it ignore every signal but SIGKILL and SIGCONT, as a stopped process does.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Sequence

import pytest
from conftest import scenario as load

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Clock, Event, decode, encode
from swarm.run.supervisor import (
    FAULT_DONE,
    FAULT_REJECTED,
    Outcome,
    ProcessSpec,
    Report,
    State,
    Supervisor,
    SupervisorSettings,
)
from swarm.transport.bus import AliveToken, InMemoryBus

RUN = "unit"


class FakeProcess:
    def __init__(self, bus: InMemoryBus, role: str, argv: Sequence[str], pid: int, up: bool):
        self.role = role
        self.argv = list(argv)
        self.pid = pid
        self.returncode: int | None = None
        self.stopped = False
        self.signals: list[int] = []
        self._tokens: list[AliveToken] = []
        if up:
            for key in self._keys():
                self._tokens.append(bus.declare_alive(key))

    def _keys(self) -> list[str]:
        if self.role == "world":
            return [keys.world_alive(RUN)]
        if self.role == "recorder":
            return [keys.recorder_alive(RUN)]
        ids = [int(self.argv[i + 1]) for i, a in enumerate(self.argv) if a == "--id"]
        return [keys.alive(RUN, i) for i in ids]

    def poll(self) -> int | None:
        return self.returncode

    def exit(self, code: int) -> None:
        if self.returncode is None:
            self.returncode = code
            for token in self._tokens:
                token.undeclare()

    def send_signal(self, sig: int) -> None:
        self.signals.append(sig)
        if self.returncode is not None:
            return
        if sig == signal.SIGSTOP:
            self.stopped = True
        elif sig == signal.SIGCONT:
            self.stopped = False
        elif sig == signal.SIGKILL:
            self.exit(-signal.SIGKILL)
        elif not self.stopped:
            self.exit(130 if sig == signal.SIGINT else -sig)


class FakeControl:
    def __init__(self, bus: InMemoryBus, *, never_up: Sequence[str] = ()) -> None:
        self.bus = bus
        self.never_up = set(never_up)
        self.spawned: list[FakeProcess] = []
        self.on_spawn: Callable[[FakeProcess], None] | None = None

    def spawn(self, role: str, argv: Sequence[str]) -> FakeProcess:
        process = FakeProcess(
            self.bus, role, argv, pid=1000 + len(self.spawned), up=role not in self.never_up
        )
        self.spawned.append(process)
        if self.on_spawn is not None:
            self.on_spawn(process)
        return process

    def role(self, role: str) -> FakeProcess:
        return next(p for p in reversed(self.spawned) if p.role == role)


def _specs(n: int) -> tuple[ProcessSpec, ProcessSpec, list[ProcessSpec]]:
    agents = [ProcessSpec(f"agent-{i}", ("agent", "--id", str(i)), (i,)) for i in range(1, n + 1)]
    return ProcessSpec("world", ("world",)), ProcessSpec("recorder", ("record",)), agents


class Harness:
    """A supervisor running in a thread over one InMemoryBus, with the test as the world."""

    def __init__(
        self,
        scenario: cfg.Scenario,
        *,
        never_up: Sequence[str] = (),
        startup_timeout_s: float = 10.0,
        compile_kernels: bool = False,
        external: Sequence[int] = (),
    ) -> None:
        self.bus = InMemoryBus()
        self.control = FakeControl(self.bus, never_up=never_up)
        self.stop = threading.Event()
        self.states: list[State] = []
        self.events: list[Event] = []
        self.bus.subscribe(keys.events(RUN), lambda _k, p: self.events.append(decode(p, Event)))
        world, recorder, agents = _specs(scenario.n_agents)
        agents = [a for a in agents if not set(a.agents) & set(external)]
        self.supervisor = Supervisor(
            scenario=scenario,
            run_id=RUN,
            world=world,
            recorder=recorder,
            agents=agents,
            control=self.control,
            external_agents=external,
            connect=lambda: self.bus,
            stop=self.stop,
            settings=SupervisorSettings(
                startup_timeout_s=startup_timeout_s,
                stop_budget_s=1.0,
                poll_s=0.002,
                recorder_drain_s=2.0,
                recorder_no_final_s=0.2,
                agents_leave_s=0.5,
            ),
            compile_kernels=ProcessSpec("compile-kernels", ("compile",))
            if compile_kernels
            else None,
            on_state=self.states.append,
        )
        self.report: Report | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        self.report = self.supervisor.run()

    def start(self) -> Harness:
        self.thread.start()
        return self

    def wait_state(self, state: State) -> None:
        while state not in self.states:
            assert self.thread.is_alive(), f"finished before {state}: {self.states}"
            time.sleep(0.002)

    def world_clock(self, step: int) -> None:
        clock = Clock(publisher="world", step=step, seq=0, t_s=step * 0.1, state="running")
        self.bus.publish(keys.clock(RUN), encode(clock))

    def world_event(self, kind: str, agent: int, step: int, *, clock: bool = True) -> None:
        """A process-fault request as the world makes it: after its clock of the step before
        (``clock=False``: the request alone, as a forger sends it ahead of time)."""
        if clock:
            self.world_clock(step - 1)
        event = Event(
            publisher="world",
            step=step,
            seq=0,
            t_s=step * 0.1,
            kind=kind,
            detail=f"agent {agent}",
            source=f"agent/{agent}",
        )
        self.bus.publish(keys.events(RUN), encode(event))

    def wait_event(self, kind: str, count: int = 1) -> list[Event]:
        while len(found := [e for e in self.events if e.kind == kind]) < count:
            assert self.thread.is_alive()
            time.sleep(0.002)
        return found

    def finish(self, state: str = "done", world_code: int = 0) -> Report:
        clock = Clock(publisher="world", step=10, seq=0, t_s=1.0, state=state)  # type: ignore[arg-type]
        self.bus.publish(keys.clock(RUN), encode(clock))
        self.control.role("recorder").exit(0)
        for process in self.control.spawned:
            if process.role.startswith("agent"):
                process.exit(0)
        self.control.role("world").exit(world_code)
        return self.join()

    def join(self) -> Report:
        self.thread.join(timeout=30)
        assert not self.thread.is_alive()
        assert self.report is not None
        return self.report


def _assert_all_stopped(h: Harness) -> None:
    assert all(p.poll() is not None for p in h.control.spawned), [
        (p.role, p.poll()) for p in h.control.spawned
    ]
    assert h.states[-2:] == [State.STOPPING, State.FINISHED]


def test_a_clean_run_goes_through_the_states_in_order_and_ends_ok() -> None:
    h = Harness(load("paper-straight", steps=10)).start()
    h.wait_state(State.RUNNING)
    report = h.finish()
    assert report.outcome is Outcome.OK and report.exit_code == 0
    assert h.states == [State.STARTING, State.RUNNING, State.STOPPING, State.FINISHED]
    assert [t.state for t in report.transitions] == h.states
    assert report.final_clock == "done"
    _assert_all_stopped(h)


def test_kernels_compile_first_then_the_run_starts() -> None:
    h = Harness(load("paper-straight", steps=10), compile_kernels=True)
    h.control.on_spawn = lambda p: p.exit(0) if p.role == "compile-kernels" else None
    h.start().wait_state(State.RUNNING)
    report = h.finish()
    assert report.outcome is Outcome.OK, report
    assert h.states[:3] == [State.COMPILING, State.STARTING, State.RUNNING]
    assert [p.role for p in h.control.spawned][:2] == ["compile-kernels", "world"]
    assert report.exit_codes["compile-kernels"] == 0


def test_a_failed_compile_fails_the_start_before_any_process() -> None:
    h = Harness(load("paper-straight", steps=10), compile_kernels=True)
    h.control.on_spawn = lambda p: p.exit(1)
    report = h.start().join()
    assert report.outcome is Outcome.STARTUP_FAILED
    assert report.exited == {"compile-kernels": 1}
    assert [p.role for p in h.control.spawned] == ["compile-kernels"]


def test_startup_timeout_names_the_missing_processes() -> None:
    h = Harness(load("paper-straight", steps=10), never_up=["agent-3"], startup_timeout_s=0.2)
    report = h.start().join()
    assert report.outcome is Outcome.STARTUP_FAILED and report.exit_code == 4
    assert report.missing == ["agent-3"]
    assert "agent-3" in report.reason
    assert State.RUNNING not in h.states
    _assert_all_stopped(h)


def test_an_external_agent_is_awaited_by_its_token_and_never_spawned() -> None:
    h = Harness(load("paper-straight", steps=10), external=[2]).start()
    while h.supervisor._missing() != ["external-agent-2"]:
        assert h.thread.is_alive()
        time.sleep(0.002)
    assert State.RUNNING not in h.states
    token = h.bus.declare_alive(keys.alive(RUN, 2))  # the agent started elsewhere joins
    h.wait_state(State.RUNNING)
    report = h.finish()
    token.undeclare()
    assert report.outcome is Outcome.OK
    assert sorted(p.role for p in h.control.spawned) == ["agent-1", "agent-3", "agent-4",
                                                         "recorder", "world"]  # fmt: skip


def test_a_missing_external_agent_fails_the_start_naming_it() -> None:
    h = Harness(load("paper-straight", steps=10), external=[3], startup_timeout_s=0.2)
    report = h.start().join()
    assert report.outcome is Outcome.STARTUP_FAILED and report.exit_code == 4
    assert report.missing == ["external-agent-3"]
    assert "external-agent-3" in report.reason


def test_a_process_that_exits_during_startup_fails_the_start_at_once() -> None:
    h = Harness(load("paper-straight", steps=10), never_up=["agent-2"], startup_timeout_s=60)
    h.control.on_spawn = lambda p: p.exit(1) if p.role == "agent-2" else None
    report = h.start().join()
    assert report.outcome is Outcome.STARTUP_FAILED
    assert report.exited == {"agent-2": 1}
    assert report.missing == ["agent-2"]


def test_an_agent_lost_mid_run_is_named_and_the_run_degraded() -> None:
    h = Harness(load("paper-straight", steps=10)).start()
    h.wait_state(State.RUNNING)
    h.control.role("agent-2").exit(-9)  # killed from outside
    while h.supervisor.report.lost_agents != [2] or "agent-2" not in h.supervisor.report.exited:
        time.sleep(0.002)  # both noticed (in one loop pass, the exit after the loss)
    report = h.finish()
    assert report.outcome is Outcome.DEGRADED and report.exit_code == 3
    assert report.lost_agents == [2]
    assert report.exited == {"agent-2": -9}


def test_a_recorder_that_crashes_fails_the_run_and_everything_is_stopped() -> None:
    h = Harness(load("paper-straight", steps=10)).start()
    h.wait_state(State.RUNNING)
    h.control.role("recorder").exit(1)
    report = h.join()
    assert report.outcome is Outcome.FAILED and report.exit_code == 1
    assert "recorder" in report.reason
    _assert_all_stopped(h)


def _crash_restart(agent: int = 2) -> cfg.Scenario:
    s = load("paper-straight", steps=40)
    return cfg.set_fields(
        s,
        {"faults.crash": [{"agent": agent, "at_s": 1.0, "restart_s": 2.0}]},
        source="test",
    )


def _freeze(agent: int = 3) -> cfg.Scenario:
    s = load("paper-straight", steps=40)
    return cfg.set_fields(
        s, {"faults.freeze": [{"agent": agent, "at_s": 1.0, "duration_s": 0.5}]}, source="test"
    )


def test_kill_then_restart_as_scheduled_is_not_a_loss() -> None:
    h = Harness(_crash_restart()).start()
    h.wait_state(State.RUNNING)
    first = h.control.role("agent-2")
    h.world_event("fault_kill", 2, step=10)
    h.wait_event(FAULT_DONE)
    assert first.poll() == -signal.SIGKILL
    h.world_event("fault_restart", 2, step=20)
    done = h.wait_event(FAULT_DONE, 2)
    again = h.control.role("agent-2-restarted")
    assert again.argv[-2:] == ["--incarnation", "1"] and again.poll() is None
    assert [e.source for e in done] == ["agent/2:kill", "agent/2:restart"]
    report = h.finish()
    assert report.outcome is Outcome.OK, report
    assert report.lost_agents == [] and report.rejected_requests == 0


def test_freeze_and_thaw_stop_and_continue_the_agent() -> None:
    h = Harness(_freeze()).start()
    h.wait_state(State.RUNNING)
    agent = h.control.role("agent-3")
    h.world_event("fault_freeze", 3, step=10)
    h.wait_event(FAULT_DONE)
    assert agent.stopped
    h.world_event("fault_thaw", 3, step=15)
    h.wait_event(FAULT_DONE, 2)
    assert not agent.stopped and agent.poll() is None
    assert h.finish().outcome is Outcome.OK


def test_a_frozen_agent_is_continued_before_it_is_stopped() -> None:
    h = Harness(_freeze()).start()
    h.wait_state(State.RUNNING)
    h.world_event("fault_freeze", 3, step=10)
    h.wait_event(FAULT_DONE)
    h.stop.set()
    report = h.join()
    agent = h.control.role("agent-3")
    assert report.outcome is Outcome.INTERRUPTED
    assert agent.poll() == 130  # SIGCONT, then SIGINT worked: no SIGKILL needed
    assert signal.SIGKILL not in agent.signals


@pytest.mark.parametrize(
    ("kind", "agent", "step"),
    [
        ("fault_kill", 2, 3),  # the scheduled action, too early
        ("fault_kill", 1, 10),  # an agent the schedule does not touch
        ("fault_freeze", 2, 10),  # an action the schedule does not have
        ("fault_restart", 2, 10),
    ],
)
def test_a_forged_fault_request_is_rejected_and_counted(kind: str, agent: int, step: int) -> None:
    h = Harness(_crash_restart()).start()
    h.wait_state(State.RUNNING)
    h.world_event(kind, agent, step)
    h.wait_event(FAULT_REJECTED)
    assert all(p.poll() is None and not p.stopped for p in h.control.spawned)
    assert len(h.control.spawned) == 6  # nothing spawned
    report = h.finish()
    assert report.rejected_requests == 1
    assert report.faults_done == []


def test_a_request_ahead_of_the_worlds_clock_waits_for_it() -> None:
    """A forged request for the scheduled kill (step 10), sent while the world is at step 4,
    kills nothing until the world's clock announces step 9; then the kill is done once, and the
    world's own request after it is one too many."""
    h = Harness(_crash_restart()).start()
    h.wait_state(State.RUNNING)
    h.world_clock(4)
    h.world_event("fault_kill", 2, step=10, clock=False)
    time.sleep(0.3)  # many supervision periods: a request that were due would be done by now
    assert not [e for e in h.events if e.kind in (FAULT_DONE, FAULT_REJECTED)]
    assert len(h.control.spawned) == 6 and all(p.poll() is None for p in h.control.spawned)
    h.world_event("fault_kill", 2, step=10)  # the world: its clock of step 9, then the request
    h.wait_event(FAULT_DONE)
    h.wait_event(FAULT_REJECTED)
    assert h.control.role("agent-2").poll() == -9
    report = h.finish()
    assert report.rejected_requests == 1 and len(report.faults_done) == 1


def test_a_request_repeated_is_carried_out_once() -> None:
    h = Harness(_crash_restart()).start()
    h.wait_state(State.RUNNING)
    h.world_event("fault_kill", 2, step=10)
    h.wait_event(FAULT_DONE)
    h.world_event("fault_restart", 2, step=20)
    h.wait_event(FAULT_DONE, 2)
    for _ in range(6):
        h.world_event("fault_restart", 2, step=20)
    h.wait_event(FAULT_REJECTED, 6)
    assert sum(p.role == "agent-2-restarted" for p in h.control.spawned) == 1
    report = h.finish()
    assert report.rejected_requests == 6


@pytest.mark.parametrize("moment", ["compiling", "spawning", "starting", "running"])
def test_an_interrupt_at_any_moment_stops_every_process(moment: str) -> None:
    never_up = ["recorder"] if moment == "starting" else []
    h = Harness(
        load("paper-straight", steps=10), never_up=never_up, compile_kernels=moment == "compiling"
    )
    if moment == "compiling":
        h.control.on_spawn = lambda p: h.stop.set()  # the compile process never ends by itself
    elif moment == "spawning":
        h.control.on_spawn = lambda p: h.stop.set() if p.role == "recorder" else None
    h.start()
    if moment == "starting":
        h.wait_state(State.STARTING)
        h.stop.set()
    elif moment == "running":
        h.wait_state(State.RUNNING)
        h.stop.set()
    report = h.join()
    assert report.outcome is Outcome.INTERRUPTED and report.exit_code == 130
    assert report.reason.startswith("interrupted while")
    _assert_all_stopped(h)
    if moment == "compiling":
        assert [p.role for p in h.control.spawned] == ["compile-kernels"]
