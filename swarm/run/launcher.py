"""``swarm run``: launch recorder, world and agents as processes, supervise them, summarise.

Children are started in their own session (a terminal's Ctrl-C reaches the launcher only, which
then stops them) and with PR_SET_PDEATHSIG, so a launcher that is itself killed takes its
children with it: no orphans. What happens between start and stop - presence, process faults,
losses, interrupts, and stopping SIGINT, SIGTERM, SIGKILL within :data:`STOP_BUDGET_S` - is the
:class:`~swarm.run.supervisor.Supervisor`'s (docs/architecture.md, "The distributed runtime").

A secure run (:attr:`RunOptions.secure`, docs/security.md) makes a fresh CA and one certificate
per process in the run's temporary directory, passes each child ``--tls`` to it, and removes the
certificates when the run ends, however it ends. An open run pins its sessions instead
(:attr:`RunOptions.pin_sessions`, swarm/security/pins.py): a zenoh session id per process in
the same directory, each child given ``--pins`` to it, the world admitting those sessions only.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from swarm.core import config as cfg
from swarm.core.messages import Event
from swarm.faults.process import faulted_agents
from swarm.recording.writer import Recorder, sim_step_ns
from swarm.results.summary import ExitReport, RunSummary, StartupDetail, summarise
from swarm.run import external
from swarm.run.kernels import cold_kernels
from swarm.run.metadata import run_metadata
from swarm.run.parent_death import die_with_parent
from swarm.run.runtime import EXIT_DEGRADED, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
from swarm.run.supervisor import (
    EXIT_CODES,
    STOP_BUDGET_S,
    Outcome,
    ProcessSpec,
    Report,
    State,
    Supervisor,
    SupervisorSettings,
)
from swarm.security import SECURE_BY_DEFAULT
from swarm.security.certs import issue_run_set, role_files
from swarm.security.pins import PINS, Pin, make_pins, write_pins, zid_of
from swarm.security.roles import agent_role
from swarm.transport.bus import Bus
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

_log = logging.getLogger(__name__)

__all__ = ["STOP_BUDGET_S", "Child", "PopenControl", "RunOptions", "RunResult", "run_distributed"]

STARTUP_BACKSTOP_S = 5.0
"""How much longer than the world the supervisor waits for the start (see run_distributed)."""


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free now (the kernel's choice, so concurrent runs do not collide)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        port: int = s.getsockname()[1]
        return port


@dataclass
class Child:
    """A started child process (a :class:`~swarm.run.supervisor.Process`) and its log."""

    role: str
    argv: list[str]
    process: subprocess.Popen[bytes]
    log_path: Path

    @property
    def pid(self) -> int:
        return self.process.pid

    def poll(self) -> int | None:
        return self.process.poll()

    def send_signal(self, sig: int) -> None:
        with contextlib.suppress(ProcessLookupError):
            self.process.send_signal(sig)


class PopenControl:
    """Real processes for the supervisor: each in its own session (a terminal's Ctrl-C reaches
    the launcher only), with PR_SET_PDEATHSIG, stdout and stderr into ``<log_dir>/<role>.log``."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: list[Child] = []

    def spawn(self, role: str, argv: Sequence[str]) -> Child:
        log_path = self.log_dir / f"{role.replace('/', '-')}.log"
        log = open(log_path, "wb")  # noqa: SIM115 - handed to the child, closed when it ends
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        process = subprocess.Popen(
            list(argv),
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=die_with_parent,  # only prctl(2): safe between fork and exec
            env=env,
        )
        log.close()
        child = Child(role=role, argv=list(argv), process=process, log_path=log_path)
        self.children.append(child)
        return child

    def reap(self) -> None:
        """Collect the exit status of every child (no zombies)."""
        for child in self.children:
            with contextlib.suppress(subprocess.TimeoutExpired):
                child.process.wait(timeout=1.0)


MAX_AGENT_PROCESSES = 8
AGENTS_PER_EXTRA_PROCESS = 16
"""Above one process per core, one more agent process per this many agents (up to 8)."""


def available_cores() -> int:
    """CPUs this process may run on (its children inherit the set)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def default_agents_per_process(n_agents: int, cores: int | None = None) -> int:
    """Agents per process when the run does not say: as many agent processes as cores, one
    more per 16 agents beyond that, at most 8 processes.

    Measured side by side on this 2-core machine (docs/benchmarks.md, "Agents per process from
    a measurement"): at N = 8, 2 processes of 4 agents cost 22 % less CPU per step than 8 of one
    and start in half the time; at N = 64, 4 or 8 processes are alike and 2 are slower (32
    agents share one interpreter's lock); at N = 256, 8 processes of 32 started fastest. Each
    agent process costs ~0.8 s of CPU to start and its wake-ups on every step.
    """
    cores = available_cores() if cores is None else cores
    wanted = max(cores, -(-n_agents // AGENTS_PER_EXTRA_PROCESS))
    processes = max(1, min(n_agents, MAX_AGENT_PROCESSES, wanted))
    return -(-n_agents // processes)


@dataclass(frozen=True)
class RunOptions:
    time_mode: str = "lockstep"
    speed: float = 1.0
    agents_per_process: int | None = None
    """Agents per agent process (over one zenoh session per process); None: automatic."""
    startup_timeout_s: float = 30.0
    step_timeout_s: float = 10.0
    run_id: str | None = None
    host: str = "127.0.0.1"
    keep_logs: bool = False
    """Keep the per-process logs of a clean run (those of any other run are always kept)."""
    secure: bool = SECURE_BY_DEFAULT
    """Mutual TLS on every link and access control by certificate (docs/security.md), with
    certificates made for this run only."""
    pin_sessions: bool = True
    """An open run (``secure`` off): a zenoh session id made for each process of the run, and
    the world admitting those sessions only (swarm/security/pins.py); off, anyone who reaches
    the world's port may publish on the run's keys (the receivers' own checks are all there is,
    docs/admission.md)."""
    external_agents: tuple[int, ...] = ()
    """Agents whose process the launcher does not start: agents written elsewhere join over
    the protocol of docs/protocol.md (swarm/run/external.py)."""
    live_port: int | None = None
    """The recorder serves the live view on this port (``--live``, swarm/recording/live.py;
    None: no live view); a real port, the caller picks one for 0 (:func:`free_port`)."""
    live_host: str = "127.0.0.1"
    live_wait_s: float = 0.0
    """The recorder waits this long for a viewer before it joins the run (the world waits for
    it: the startup timeouts grow by as much)."""


@dataclass
class RunResult:
    summary: RunSummary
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


Progress = Callable[[int, int], None]


def log_tail(path: Path, lines: int = 5) -> list[str]:
    """The last ``lines`` non-empty lines of a child's log (what it said before it ended)."""
    try:
        text = path.read_text(errors="replace")
    except OSError:
        return []
    return [line for line in text.splitlines() if line.strip()][-lines:]


def _likely_cause(child: Child, tail: list[str]) -> str:
    code = child.process.returncode
    if child.role == "world" and code == EXIT_CODES[Outcome.STARTUP_FAILED]:
        return (
            "the world's own startup timeout passed before every process had announced "
            "itself (its log names them): a loaded machine, try a longer --startup-timeout"
        )
    if any("Traceback" in line or "Error" in line for line in tail):
        return f"{child.role} raised an error (exit code {code}): see its log"
    if code is not None and code != 0:
        return f"{child.role} exited with code {code}"
    if code is None or not tail:
        return (
            f"{child.role} was still starting when the timeout hit: a loaded machine, "
            "try a longer --startup-timeout"
        )
    return f"{child.role} did not announce itself"


def _startup_details(report: Report, control: PopenControl) -> dict[str, StartupDetail]:
    """For a failed start, each missing or exited process's log, last lines and likely cause,
    read before the launcher's signals add to the logs."""
    if report.outcome is not Outcome.STARTUP_FAILED:
        return {}
    by_role = {child.role: child for child in control.children}
    details = {}
    roles = [*report.missing, *(r for r in report.exited if r not in report.missing)]
    # Every process announced itself to the launcher, but the world gave up first (its own
    # timeout): the world's log says whom it missed.
    for role in roles or ["world"]:
        child = by_role.get(role)
        if child is None and external.is_external_role(role):
            details[role] = StartupDetail(
                log="",
                tail=[],
                cause=f"{role} never declared its liveliness token: it was not started, or "
                "could not reach the endpoint printed, or connected without the certificate "
                "(tls) or session id (zid) of its connection details (docs/protocol.md)",
            )
        elif child is not None:
            tail = log_tail(child.log_path)
            child.process.poll()
            details[role] = StartupDetail(
                log=str(child.log_path), tail=tail, cause=_likely_cause(child, tail)
            )
    return details


def _groups(
    scenario: cfg.Scenario, per_process: int, external: tuple[int, ...] = ()
) -> list[list[int]]:
    """The agents of each agent process: packed ``per_process`` at a time, except that an agent
    with a process fault gets a process of its own (killing or stopping it touches nothing
    else); an ``external`` agent gets none (it is started elsewhere)."""
    faulted = faulted_agents(scenario)
    ids = [i for i in range(1, scenario.n_agents + 1) if i not in faulted and i not in external]
    groups = [ids[start : start + per_process] for start in range(0, len(ids), per_process)]
    return groups + [[i] for i in sorted(faulted)]


def _specs(
    scenario: cfg.Scenario,
    options: RunOptions,
    config_path: Path,
    run_id: str,
    out: Path,
    certs: Path | None = None,
    pins_dir: Path | None = None,
) -> tuple[ProcessSpec, ProcessSpec, list[ProcessSpec], str, dict[str, Pin] | None]:
    """The processes of a run, its endpoint and its pins; with ``certs`` each one's
    certificate is made there first (a certificate per process: its common name is the
    process's role, the agents it holds are the roster's); with ``pins_dir`` (an open run),
    each one's session id, written to ``pins_dir/pins.json`` and returned (else None)."""
    scheme = "tls" if certs is not None else "tcp"
    endpoint = f"{scheme}/{options.host}:{free_port(options.host)}"
    per = options.agents_per_process or default_agents_per_process(scenario.n_agents)
    groups = _groups(scenario, per, options.external_agents)
    tls: tuple[str, ...] = ()
    pins: dict[str, Pin] | None = None
    if certs is not None:
        # An external agent's certificate too: its person starts it with the printed details.
        alone = [[agent] for agent in options.external_agents]
        issue_run_set(certs, [*groups, *alone], world_hosts=(options.host,))
        tls = ("--tls", str(certs))
    elif pins_dir is not None:
        # An external agent's id too: its connection details carry it (swarm/run/external.py).
        held = [*groups, *([agent] for agent in options.external_agents)]
        pins = make_pins({agent_role(group): group for group in held})
        tls = ("--pins", str(write_pins(pins_dir, pins)))
    world = ProcessSpec(
        "world",
        tuple(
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
                repr(options.startup_timeout_s + options.live_wait_s),
                "--step-timeout",
                repr(options.step_timeout_s),
                *tls,
            )
        ),
    )
    live: tuple[str, ...] = ()
    if options.live_port is not None:
        live = ("--live", "--live-host", options.live_host, "--live-port", str(options.live_port))
        live += ("--live-wait-s", repr(options.live_wait_s))
    recorder = ProcessSpec(
        "recorder",
        tuple(_child_argv("record", config_path, run_id, endpoint, "--out", str(out), *tls, *live)),
    )
    agents = []
    for group in groups:
        id_args = [a for i in group for a in ("--id", str(i))]
        role = agent_role(group)
        argv = _child_argv(
            "agent", config_path, run_id, endpoint, *id_args, "--time", options.time_mode, *tls
        )
        agents.append(ProcessSpec(role, tuple(argv), tuple(group)))
    return world, recorder, agents, endpoint, pins


def _write_empty_recording(scenario: cfg.Scenario, out: Path, run_id: str, status: str) -> None:
    """A finalised recording with no messages (the run ended before its recorder wrote one), so
    that every run leaves a readable file saying how it ended."""
    with open(out, "wb") as stream:
        Recorder(
            stream,
            run_id=run_id,
            config_json=cfg.to_json(scenario),
            metadata=run_metadata(scenario, mode="distributed"),
            log_time_ns=time.time_ns,
            sim_step_ns=sim_step_ns(scenario),
        ).close(status=status)


def run_distributed(
    scenario: cfg.Scenario,
    *,
    out: Path,
    options: RunOptions,
    progress: Progress | None = None,
    on_event: Callable[[Event], None] | None = None,
    stop: threading.Event | None = None,
    on_spawned: Callable[[list[Child]], None] | None = None,
    on_state: Callable[[State], None] | None = None,
    on_external: Callable[[dict[str, Any], Path], None] | None = None,
) -> RunResult:
    """Launch a whole run as processes over zenoh on this machine and return its summary.

    The :class:`~swarm.run.supervisor.Supervisor` starts, watches and stops the processes; this
    function prepares (resolved scenario and logs in a temporary directory, numba's cache) and
    concludes (an empty recording if none was written, the summary, the logs kept on failure
    only). ``on_external`` is called with each external agent's connection details and the
    file they were written to, before any process starts (swarm/run/external.py); external
    agents the CLI would refuse (swarm.run.external.check_external_agents) raise ValueError.
    """
    refused = external.check_external_agents(scenario, options.external_agents)
    if refused is not None:
        raise ValueError(refused)
    launched = time.perf_counter()
    launched_ns = time.time_ns()
    run_id = options.run_id or f"run-{uuid.uuid4().hex[:10]}"
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"swarm-{run_id}-"))
    config_path = work / "scenario.json"
    config_path.write_bytes(cfg.to_json(scenario))
    certs = work / "certs" if options.secure else None
    pins_dir = work if not options.secure and options.pin_sessions else None
    try:
        world, recorder, agents, endpoint, pins = _specs(
            scenario, options, config_path, run_id, out, certs, pins_dir
        )
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    tls = role_files(certs, "launcher") if certs is not None else None
    zid = zid_of(pins, "launcher") if pins is not None else None
    for agent in options.external_agents:
        files = role_files(certs, agent_role([agent])) if certs is not None else None
        details = external.connection_details(
            scenario,
            run_id=run_id,
            endpoint=endpoint,
            agent=agent,
            time_mode=options.time_mode,
            tls=None
            if files is None
            else {"ca": str(files.ca), "cert": str(files.cert), "key": str(files.key)},
            zid=zid_of(pins, agent_role([agent])) if pins is not None else None,
        )
        details_path = external.write_details(work, details)
        if on_external is not None:
            on_external(details, details_path)
    control = PopenControl(work)
    cold = cold_kernels()
    if cold:
        _log.info("kernels not in numba's cache: %s", cold)

    def connect() -> Bus:
        timeout_s = max(options.startup_timeout_s, 30.0)
        return ZenohBus(
            ZenohOptions(
                mode="client",
                connect=(endpoint,),
                connect_timeout_s=timeout_s,
                tls=tls,
                zid=zid,
            )
        )

    startup: dict[str, StartupDetail] = {}
    supervisor = Supervisor(
        scenario=scenario,
        run_id=run_id,
        world=world,
        recorder=recorder,
        agents=agents,
        external_agents=options.external_agents,
        control=control,
        connect=connect,
        stop=stop or threading.Event(),
        # The world judges the start first (it waits startup_timeout_s for every agent and the
        # recorder, then exits 4); the supervisor's own limit is the backstop, a little later,
        # so that its view through a second session cannot fail a start the world accepted.
        settings=SupervisorSettings(
            startup_timeout_s=options.startup_timeout_s + options.live_wait_s + STARTUP_BACKSTOP_S
        ),
        compile_kernels=(
            ProcessSpec("compile-kernels", (sys.executable, "-m", "swarm.run.kernels"))
            if cold
            else None
        ),
        on_state=on_state,
        on_spawned=(lambda: on_spawned(list(control.children))) if on_spawned else None,
        progress=progress,
        on_event=on_event,
        before_stop=lambda report: startup.update(_startup_details(report, control)),
    )
    try:
        report = supervisor.run()
    finally:
        control.reap()
        if certs is not None:  # the keys of this run's CA die with it, logs kept or not
            shutil.rmtree(certs, ignore_errors=True)
        if pins_dir is not None:  # so do its session ids
            (pins_dir / PINS).unlink(missing_ok=True)
    exit_code = report.exit_code
    if not out.exists() or out.stat().st_size == 0:
        _write_empty_recording(scenario, out, run_id, report.outcome.value)
    wall = time.perf_counter() - launched
    summary = summarise(scenario, out=out, wall_time_s=wall, launched_ns=launched_ns)
    if exit_code == EXIT_OK and not summary.complete:
        exit_code = EXIT_FAILED  # the recording lacks the world's final clock: its tail is lost
    if exit_code == EXIT_OK and summary.degraded:
        exit_code = EXIT_DEGRADED
    logs: str | None = str(work)
    if exit_code in (EXIT_OK, EXIT_INTERRUPTED) and not options.keep_logs:
        shutil.rmtree(work, ignore_errors=True)
        logs = None
    ended = ExitReport(
        code=exit_code,
        outcome=report.outcome.value,
        reason=report.reason,
        final_state=report.final_clock,
        logs=logs,
        processes={child.role: child.process.returncode for child in control.children},
        missing=report.missing,
        rejected_fault_requests=report.rejected_requests,
        transitions=[(round(t.t_s, 3), t.state.value, t.why) for t in report.transitions],
        startup=startup if report.outcome is Outcome.STARTUP_FAILED else None,
    )
    return RunResult(summary=msgspec.structs.replace(summary, exit=ended), exit_code=exit_code)
