"""``swarm run``: launch recorder, world and agents as processes, supervise them, summarise.

Children are started in their own session (a terminal's Ctrl-C reaches the launcher only, which
then stops them in order) and with PR_SET_PDEATHSIG, so a launcher that is itself killed takes
its children with it: no orphans. Stopping a child is SIGINT, then SIGTERM, then SIGKILL, all
children in parallel, within :data:`STOP_BUDGET_S` in all.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Clock, Event, MessageError, Telemetry, Truth, decode, encode
from swarm.core.metrics import compute_metrics
from swarm.faults.process import faulted_agents
from swarm.recording.writer import read_recording
from swarm.run.failures import controller_failures
from swarm.run.runtime import (
    EXIT_DEGRADED,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_STARTUP,
    FAULT_DONE,
    LAUNCHER,
)
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

_log = logging.getLogger(__name__)

STOP_BUDGET_S = 5.0
_PR_SET_PDEATHSIG = 1


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (the kernel's choice, so concurrent runs do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the launcher dies (Linux)."""
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclass
class Child:
    role: str
    argv: list[str]
    process: subprocess.Popen[bytes]
    log_path: Path
    reported: bool = False

    @property
    def pid(self) -> int:
        return self.process.pid


def stop_children(children: list[Child], budget_s: float = STOP_BUDGET_S) -> None:
    """SIGINT, then SIGTERM, then SIGKILL every child still running, within ``budget_s``."""
    steps = (
        (signal.SIGINT, 0.5 * budget_s),
        (signal.SIGTERM, 0.3 * budget_s),
        (signal.SIGKILL, 0.0),
    )
    for sig, wait_s in steps:
        running = [c for c in children if c.process.poll() is None]
        if not running:
            return
        for child in running:
            with contextlib.suppress(ProcessLookupError):
                child.process.send_signal(sig)
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline and any(c.process.poll() is None for c in running):
            time.sleep(0.02)
    for child in children:
        with contextlib.suppress(subprocess.TimeoutExpired):
            child.process.wait(timeout=1.0)


MAX_AGENT_PROCESSES = 8


def default_agents_per_process(n_agents: int) -> int:
    """One process per agent up to 8 agents, then packed so that there are at most 8.

    Each Python agent process costs ~0.7 s of CPU to start and its share of scheduling on every
    step. At N = 64 on this 2-core machine: 64 processes start in 33 s and run 18 steps/s, 16
    processes 8.7 s and 25 steps/s, 8 processes 3.6 s and 29 steps/s (docs/benchmarks.md).
    """
    return max(1, -(-n_agents // MAX_AGENT_PROCESSES))


@dataclass(frozen=True)
class RunOptions:
    time_mode: str = "lockstep"
    speed: float = 1.0
    agents_per_process: int | None = None
    """Agents per agent process (each still its own zenoh participant); None: automatic."""
    startup_timeout_s: float = 30.0
    step_timeout_s: float = 10.0
    run_id: str | None = None
    host: str = "127.0.0.1"
    keep_logs: bool = False
    """Keep the per-process logs of a clean run (those of any other run are always kept)."""


@dataclass
class RunResult:
    summary: dict[str, Any]
    exit_code: int


def _child_argv(
    command: str, config_path: Path, run_id: str, endpoint: str, *extra: str
) -> list[str]:
    return [
        sys.executable,
        "-m",
        "cli",
        command,
        str(config_path),
        "--run-id",
        run_id,
        *extra,
        *(["--listen", endpoint] if command == "world" else ["--connect", endpoint]),
    ]


def _spawn(role: str, argv: list[str], log_dir: Path) -> Child:
    log_path = log_dir / f"{role.replace('/', '-')}.log"
    log = open(log_path, "wb")  # noqa: SIM115 - handed to the child, closed when it ends
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    process = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
        preexec_fn=_die_with_parent,  # only prctl(2): safe between fork and exec
        env=env,
    )
    log.close()
    return Child(role=role, argv=argv, process=process, log_path=log_path)


Progress = Callable[[int, int], None]


PROCESS_FAULT_KINDS = ("fault_kill", "fault_restart", "fault_freeze", "fault_thaw")


def run_distributed(
    scenario: cfg.Scenario,
    *,
    out: Path,
    options: RunOptions,
    progress: Progress | None = None,
    on_event: Callable[[Event], None] | None = None,
    stop: threading.Event | None = None,
    on_spawned: Callable[[list[Child]], None] | None = None,
) -> RunResult:
    """Launch a whole run as processes over zenoh on this machine and return its summary."""
    launched = time.perf_counter()
    run_id = options.run_id or f"run-{uuid.uuid4().hex[:10]}"
    endpoint = f"tcp/{options.host}:{free_port(options.host)}"
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"swarm-{run_id}-"))
    config_path = work / "scenario.json"
    config_path.write_bytes(cfg.to_json(scenario))
    stop = stop or threading.Event()

    children: list[Child] = []
    final_state = ["unknown"]

    def on_clock(_key: str, payload: bytes) -> None:
        try:
            clock = decode(payload, Clock)
        except MessageError:
            return
        if progress is not None and clock.state == "running":
            progress(clock.step, scenario.time.steps)
        if clock.state in ("done", "failed", "interrupted"):
            final_state[0] = clock.state

    children_lock = threading.Lock()
    agent_child: dict[int, Child] = {}
    launcher_seq = [0]
    faulted = faulted_agents(scenario)

    def carry_out(event: Event, bus: ZenohBus) -> None:
        """A process fault the world asks for (swarm/faults/process.py): do it, then say so."""
        what = event.kind.removeprefix("fault_")
        agent = keys.agent_of(f"{keys.run_prefix(run_id)}/{event.source}/cmd")
        if agent is None or agent not in faulted:
            return
        with children_lock:
            child = agent_child.get(agent)
            if what == "kill" and child is not None:
                with contextlib.suppress(ProcessLookupError):
                    child.process.kill()
            elif what == "restart":
                role = f"agent-{agent}-restarted"
                argv = [*child.argv, "--incarnation", "1"] if child else []
                new = _spawn(role, argv, work) if child else None
                if new is not None:
                    children.append(new)
                    agent_child[agent] = new
            elif what in ("freeze", "thaw") and child is not None:
                sig = signal.SIGSTOP if what == "freeze" else signal.SIGCONT
                with contextlib.suppress(ProcessLookupError):
                    child.process.send_signal(sig)
                    if what == "thaw":
                        frozen.discard(agent)
                    else:
                        frozen.add(agent)
            seq = launcher_seq[0]
            launcher_seq[0] += 1
        bus.publish(
            keys.events(run_id),
            encode(
                Event(
                    publisher=LAUNCHER,
                    step=event.step,
                    seq=seq,
                    t_s=event.t_s,
                    kind=FAULT_DONE,
                    detail=f"{what} agent {agent} (pid {child.pid if child else '-'})",
                    source=f"agent/{agent}:{what}",
                )
            ),
        )

    frozen: set[int] = set()

    def on_events(_key: str, payload: bytes) -> None:
        try:
            event = decode(payload, Event)
        except MessageError:
            return
        if event.publisher == "world" and event.kind in PROCESS_FAULT_KINDS and observers:
            carry_out(event, observers[0])
        if on_event is not None:
            on_event(event)

    exit_code = EXIT_OK
    launched_ns = time.time_ns()
    observers: list[ZenohBus] = []
    observer_thread: threading.Thread | None = None
    try:
        world_child = _spawn(
            "world",
            _child_argv(
                "world",
                config_path,
                run_id,
                endpoint,
                "--time",
                options.time_mode,
                "--speed",
                repr(options.speed),
                "--startup-timeout",
                repr(options.startup_timeout_s),
                "--step-timeout",
                repr(options.step_timeout_s),
            ),
            work,
        )
        children.append(world_child)
        recorder = _spawn(
            "recorder",
            _child_argv("record", config_path, run_id, endpoint, "--out", str(out)),
            work,
        )
        children.append(recorder)
        # An agent with a process fault gets a process of its own, so that killing or
        # stopping it touches nothing else.
        ids = [i for i in range(1, scenario.n_agents + 1) if i not in faulted]
        per = options.agents_per_process or default_agents_per_process(scenario.n_agents)
        groups = [ids[start : start + per] for start in range(0, len(ids), per)]
        groups += [[i] for i in sorted(faulted)]
        for group in groups:
            id_args = [a for i in group for a in ("--id", str(i))]
            role = f"agent-{group[0]}" if len(group) == 1 else f"agents-{group[0]}-{group[-1]}"
            child = _spawn(
                role,
                _child_argv(
                    "agent", config_path, run_id, endpoint, *id_args, "--time", options.time_mode
                ),
                work,
            )
            children.append(child)
            if len(group) == 1:
                agent_child[group[0]] = child
        if on_spawned is not None:
            on_spawned(list(children))

        # The observer (progress, events) connects once the world listens, in the background so
        # that the supervision loop below stays responsive; it is not part of the run's
        # bookkeeping, which comes from the recording alone.
        def observe() -> None:
            try:
                bus = ZenohBus(
                    ZenohOptions(
                        mode="client",
                        connect=(endpoint,),
                        connect_timeout_s=max(options.startup_timeout_s, 30.0),
                    )
                )
            except Exception as exc:  # zenoh.ZError: the world never listened
                _log.warning("no progress: cannot reach the world at %s: %s", endpoint, exc)
                return
            bus.subscribe(keys.clock(run_id), on_clock)
            bus.subscribe(keys.events(run_id), on_events)
            observers.append(bus)

        observer_thread = threading.Thread(target=observe, name="observer", daemon=True)
        observer_thread.start()
        while world_child.process.poll() is None:
            if stop.is_set():
                exit_code = EXIT_INTERRUPTED
                stop_children([world_child])
                break
            for child in children:
                if (
                    child is not world_child
                    and child.process.poll() is not None
                    and not child.reported
                ):
                    child.reported = True
                    # A recorder that ends cleanly has seen the final clock (the world may
                    # take a moment longer to exit); one that crashed fails the run.
                    if child.role == "recorder" and child.process.returncode != 0:
                        exit_code = EXIT_FAILED
                        stop_children([world_child])
            time.sleep(0.02)
        world_code = world_child.process.wait()
        if exit_code == EXIT_OK:
            known = (EXIT_OK, EXIT_DEGRADED, EXIT_INTERRUPTED, EXIT_STARTUP)
            exit_code = world_code if world_code in known else EXIT_FAILED
        # The recorder finishes by itself once it has written the final clock and drained the
        # rest (it may lag behind a busy run); a Ctrl-C meanwhile cuts the drain short.
        # Without a final clock (the world died) there is nothing more to wait for.
        ended = final_state[0] in ("done", "failed", "interrupted")
        deadline = time.monotonic() + (90.0 if ended else 3.0)
        while recorder.process.poll() is None and time.monotonic() < deadline:
            if stop.is_set():
                break
            time.sleep(0.05)
        if recorder.process.poll() is None:
            stop_children([recorder])
        # Agents leave by themselves when the world has gone: give them a moment before
        # signalling.
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(c.process.poll() is None for c in children):
            time.sleep(0.05)
    finally:
        with children_lock:
            for agent in list(frozen):  # a stopped process would not act on SIGINT or SIGTERM
                with contextlib.suppress(ProcessLookupError):
                    agent_child[agent].process.send_signal(signal.SIGCONT)
            stop_children(children)
        if observer_thread is not None:
            observer_thread.join(timeout=1.0)
        for bus in observers:
            bus.close()
    wall = time.perf_counter() - launched
    summary = summarise(scenario, out=out, wall_time_s=wall, launched_ns=launched_ns)
    summary["exit"] = {"code": exit_code, "final_state": final_state[0], "logs": str(work)}
    summary["exit"]["processes"] = {child.role: child.process.returncode for child in children}
    if exit_code == EXIT_OK and not options.keep_logs:
        shutil.rmtree(work, ignore_errors=True)
        summary["exit"]["logs"] = None
    if exit_code == EXIT_OK and not summary.get("complete", False):
        exit_code = EXIT_FAILED  # the recording lacks the world's final clock: its tail is lost
        summary["exit"]["code"] = exit_code
    if exit_code == EXIT_OK and summary["degraded"]:
        exit_code = EXIT_DEGRADED
        summary["exit"]["code"] = exit_code
    return RunResult(summary=summary, exit_code=exit_code)


def count_sequences(messages: list[tuple[str, int, Any]]) -> tuple[int, int, int]:
    """(published, lost, duplicated) from the per-publisher sequence numbers of a recording."""
    seqs: dict[str, list[int]] = {}
    for _key, _t, message in messages:
        if message.publisher == "recorder":
            continue
        seqs.setdefault(message.publisher, []).append(message.seq)
    published = lost = duplicated = 0
    for values in seqs.values():
        unique = set(values)
        expected = max(unique) + 1
        published += expected
        lost += expected - len(unique)
        duplicated += len(values) - len(unique)
    return published, lost, duplicated


def summarise(
    scenario: cfg.Scenario,
    *,
    out: Path,
    wall_time_s: float,
    launched_ns: int,
) -> dict[str, Any]:
    """The run summary, computed from the recording alone (plus the launcher's timings)."""
    try:
        rec = read_recording(out)
    except Exception as exc:  # missing or unreadable: say so, with what the launcher knows
        return {
            "scenario": scenario.name,
            "controller": scenario.controller.kind,
            "agents": scenario.n_agents,
            "steps": 0,
            "seed": scenario.seed,
            "dt": scenario.time.ts_s,
            "mcap": str(out),
            "wall_time_s": wall_time_s,
            "steps_per_s": None,
            "startup_s": None,
            "metrics": {},
            "messages": {"published": 0, "recorded": 0, "lost": 0, "duplicated": 0},
            "degraded": False,
            "lost_agents": [],
            "controller_errors": [],
            "events": {},
            "status": f"no recording ({type(exc).__name__}: {exc})",
        }
    clocks = [(t, m) for _k, t, m in rec.messages if isinstance(m, Clock)]
    running = [t for t, m in clocks if m.state == "running"]
    ended = [t for t, m in clocks if m.state in ("done", "failed", "interrupted")]
    startup_s = (running[0] - launched_ns) / 1e9 if running else None
    stepping_s = (ended[-1] - running[0]) / 1e9 if running and ended else None
    truth = sorted((m for k, _t, m in rec.messages if isinstance(m, Truth)), key=lambda m: m.step)
    solve = [m.solve_ms for _k, _t, m in rec.messages if isinstance(m, Telemetry)]
    recorded_events = [m for _k, _t, m in rec.messages if isinstance(m, Event)]
    steps_done = max(len(truth) - 1, 0)
    if truth:
        positions = np.array([m.states for m in truth], dtype=np.float64)[:, :, :3]
        reference = np.array([m.reference_pos_m for m in truth], dtype=np.float64)
        inputs = np.array([m.inputs_mps2 for m in truth[1:]], dtype=np.float64).reshape(
            -1, scenario.n_agents, 3
        )
        metrics = compute_metrics(
            positions_m=positions,
            reference_m=reference,
            inputs_mps2=inputs,
            offsets_m=np.asarray(scenario.formation.offsets_m, dtype=np.float64),
            ts_s=scenario.time.ts_s,
            solve_ms=solve,
        )
    else:
        metrics = {}
    published, lost, duplicated = count_sequences(rec.messages)
    lost_agents = sorted(
        {int(e.source.split("/")[-2]) for e in recorded_events if e.kind == "agent_lost"}
    )
    failures = controller_failures(recorded_events)
    return {
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "agents": scenario.n_agents,
        "steps": steps_done,
        "seed": scenario.seed,
        "dt": scenario.time.ts_s,
        "mcap": str(out),
        "wall_time_s": wall_time_s,
        "steps_per_s": steps_done / stepping_s if stepping_s else None,
        "startup_s": startup_s,
        "metrics": metrics,
        "messages": {
            "published": published,
            "recorded": len(rec.messages),
            "lost": lost,
            "duplicated": duplicated,
        },
        "degraded": bool(lost_agents) or bool(failures),
        "complete": bool(ended),
        "lost_agents": lost_agents,
        "controller_errors": failures,
        "events": {
            kind: sum(1 for e in recorded_events if e.kind == kind)
            for kind in sorted({e.kind for e in recorded_events})
        },
        "status": rec.metadata.get("run_end", {}).get("status", "unfinished"),
    }
