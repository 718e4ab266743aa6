"""The ``swarm`` command line. It composes; the logic lives in swarm/, world/ and agents/."""

# ruff: noqa: E402 - the early signal handler below must come before the slow imports

from __future__ import annotations

import signal
import sys
import threading

EARLY_STOP = threading.Event()
"""Set by a SIGINT/SIGTERM that arrives while ``python -m cli run`` is still importing (seconds
on a loaded machine): the run then stops at once and cleanly (docs/architecture.md,
"Supervision")."""


def _on_early_signal(_signum: int, _frame: object) -> None:
    EARLY_STOP.set()


if __name__ == "__main__" and sys.argv[1:2] == ["run"]:  # a run's children keep the defaults
    signal.signal(signal.SIGINT, _on_early_signal)
    signal.signal(signal.SIGTERM, _on_early_signal)

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import msgspec
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from swarm.core import config as cfg
from swarm.results import strict_json

if TYPE_CHECKING:
    from swarm.results.summary import RunSummary

app = typer.Typer(
    name="swarm",
    help="Software-in-the-loop swarm emulator for UAV formation control (DMPC + ACO, "
    "backstepping, QP) with communication faults.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
err_console = Console(stderr=True)
out_console = Console()

ScenarioArg = Annotated[
    str | None,
    typer.Argument(
        help="Built-in scenario name (see `swarm scenarios`) or path to a TOML file. "
        "Default: paper-straight.",
        show_default=False,
    ),
]
ControllerOpt = Annotated[
    str | None,
    typer.Option(
        "--controller",
        "-c",
        help="dmpc (Algorithm II), backstepping (Algorithm I), qp, none, or your own: an "
        "installed plugin's name, module:attr or path/to/file.py:attr (docs/controllers.md; "
        "see `swarm controllers`).",
    ),
]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Run seed (noise, turbulence, ACO).")]
StepsOpt = Annotated[int | None, typer.Option("--steps", help="Control periods to simulate.")]
AgentsOpt = Annotated[
    int | None,
    typer.Option("--agents", "-n", help="Number of UAVs: a generated formation of this size."),
]
OutOpt = Annotated[
    Path | None,
    typer.Option(
        "--out",
        "-o",
        help="MCAP file to write (an existing one only with --force). Default: "
        "runs/<scenario>-<controller>-seed<S>[-<what differs>].mcap, numbered if it exists.",
    ),
]
ForceOpt = Annotated[bool, typer.Option("--force", help="Overwrite the --out file if it exists.")]
JsonOpt = Annotated[
    bool, typer.Option("--json", help="Print one JSON object on stdout instead of a table.")
]


_FAULTS = "Faults"
DropoutOpt = Annotated[
    float | None,
    typer.Option(
        "--dropout",
        help="Loss rate of every vision and plan link (Bernoulli; with --burst, in bursts).",
        rich_help_panel=_FAULTS,
    ),
]
BurstOpt = Annotated[
    float | None,
    typer.Option(
        "--burst",
        metavar="MEAN_LEN",
        help="Lose in bursts of this mean length (Gilbert-Elliott) at the --dropout rate.",
        rich_help_panel=_FAULTS,
    ),
]
LatencyOpt = Annotated[
    float | None,
    typer.Option(
        "--latency", help="Delay of every vision and plan link, s.", rich_help_panel=_FAULTS
    ),
]
JitterOpt = Annotated[
    float | None,
    typer.Option(
        "--jitter",
        help="Random delay on top of --latency, uniform in +-S s.",
        rich_help_panel=_FAULTS,
    ),
]
KillOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--kill",
        metavar="AGENT@T",
        help="Kill agent AGENT's process (SIGKILL) at T s (repeatable).",
        rich_help_panel=_FAULTS,
    ),
]
RestartOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--restart",
        metavar="AGENT@T",
        help="Start killed agent AGENT again at T s (repeatable).",
        rich_help_panel=_FAULTS,
    ),
]
FaultOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--fault",
        metavar="KEY=VALUE",
        help="Any field of \\[faults], VALUE in TOML: command.loss_p=0.1, "
        "vision.jitter=\"normal\", 'freeze=[{agent=2, at_s=3.0, duration_s=1.0}]' (repeatable).",
        rich_help_panel=_FAULTS,
    ),
]

SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        metavar="KEY=VALUE",
        help="Any scenario field by its dotted path, VALUE in TOML: controller.dmpc.horizon=10, "
        'estimator.method="polynomial" (repeatable; after the other options; in a sweep, '
        "to the base scenario, under the grid).",
    ),
]


def fault_options(
    dropout: float | None,
    burst: float | None,
    latency: float | None,
    jitter: float | None,
    kill: list[str] | None,
    restart: list[str] | None,
    fault: list[str] | None,
) -> Any:
    from swarm.faults.options import FaultOptions

    return FaultOptions(
        dropout=dropout,
        burst=burst,
        latency_s=latency,
        jitter_s=jitter,
        kill=tuple(kill or ()),
        restart=tuple(restart or ()),
        fault=tuple(fault or ()),
    )


def _fail(message: str, code: int = 2) -> typer.Exit:
    # soft_wrap: an error names a path or a field; the terminal may wrap it, rich must not
    # break it with newlines of its own (a path cut in two cannot be pasted back).
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def _load_scenario(scenario: str | None) -> cfg.Scenario:
    """A built-in, a TOML file, or a resolved .json from `swarm validate`, as written."""
    if scenario is not None and scenario.endswith(".json") and Path(scenario).is_file():
        return cfg.from_json(Path(scenario).read_bytes(), source=scenario)
    return cfg.load_scenario(scenario)


def _recording_path(
    scenario: str | None,
    resolved: cfg.Scenario,
    *,
    out: Path | None,
    force: bool,
    mode: Literal["sim", "run"],
) -> Path:
    """Where this run records: ``--out``, or a default name that says what differs from the
    scenario file (swarm/run/outputs.py); never an existing file unless ``--force``."""
    from swarm.run.outputs import OutputExistsError, claim_output, default_recording

    path = out or default_recording(_load_scenario(scenario), resolved, mode=mode)
    try:
        return claim_output(path, explicit=out is not None, force=force)
    except OutputExistsError as exc:
        raise _fail(str(exc)) from None


def resolve_scenario(
    scenario: str | None,
    *,
    controller: str | None,
    seed: int | None,
    steps: int | None,
    agents: int | None,
    faults: Any = None,
    sets: list[str] | None = None,
) -> cfg.Scenario:
    """Load (a built-in, a TOML file, or a resolved .json from `swarm validate`), override and
    validate a scenario; exit 2 naming the field on any problem. ``faults``: a
    :class:`swarm.faults.options.FaultOptions` from the fault shorthands; ``sets``: the
    ``--set KEY=VALUE`` assignments."""
    source = scenario or cfg.DEFAULT_SCENARIO
    try:
        loaded = _load_scenario(scenario)
        resolved = cfg.apply_overrides(
            loaded, source=source, steps=steps, seed=seed, controller=controller, agents=agents
        )
        if faults is not None:
            from swarm.faults.options import fault_fields

            fields = fault_fields(faults, resolved, source=source)
            if fields:
                resolved = cfg.set_fields(resolved, fields, source=source)
        if sets:
            from swarm.faults.options import parse_assignment

            assignments = dict(parse_assignment(a, option="--set", source=source) for a in sets)
            resolved = cfg.set_fields(resolved, assignments, source=source)
        from agents.loading import check_controller

        return check_controller(resolved, source=source)
    except cfg.ScenarioError as exc:
        raise _fail(str(exc)) from None


def _print_no_results(summary: RunSummary) -> None:
    """A ``swarm run`` that ended before its first step: why, instead of metrics of nothing."""
    ended = summary.exit
    outcome = "failed" if ended is None else ended.outcome
    reason = None if ended is None else ended.reason
    err_console.print(
        f"[bold red]no results:[/] the run ended before step 1 ({outcome}: {reason})",
        highlight=False,
        soft_wrap=True,
    )
    startup = {} if ended is None or ended.startup is None else ended.startup
    for role, info in startup.items():
        err_console.print(f"  [bold]{role}[/]: {info.cause}", highlight=False, soft_wrap=True)
        for line in info.tail:
            err_console.print(f"    | {line}", highlight=False, markup=False, soft_wrap=True)
    if ended is not None and ended.logs:
        err_console.print(f"  logs: {ended.logs}", highlight=False, soft_wrap=True)
    err_console.print(
        f"  recording: {summary.mcap} ({summary.status})", highlight=False, soft_wrap=True
    )


def _print_summary(summary: RunSummary) -> None:
    table = Table(title=f"{summary.scenario} - {summary.controller}", show_header=False)
    table.add_column("metric", style="bold")
    table.add_column("value", justify="right")
    rows = [
        ("agents x steps", f"{summary.agents} x {summary.steps} (Ts = {summary.dt} s)"),
        ("seed", str(summary.seed)),
    ]
    m = summary.metrics
    if m is None:
        rows.append(("metrics", "none: no truth recorded"))
    else:
        settle, separation = m.settling_time_s, m.min_separation_m
        rows += [
            ("formation error RMS", f"{m.formation_rms_m:.3f} m"),
            ("formation error RMS, last 5 s", f"{m.formation_rms_last5_m:.3f} m"),
            ("formation error, final (max)", f"{m.formation_final_m:.3f} m"),
            ("leader tracking RMS", f"{m.leader_tracking_rms_m:.3f} m"),
            ("settling time (< 0.5 m)", "never" if settle is None else f"{settle:.1f} s"),
            ("IAE of the errors", f"{m.iae_m_s:.2f} m s"),
            ("control total variation", f"{m.control_tv:.1f} m/s^2"),
            ("control effort", f"{m.control_effort:.1f} m^2/s^3"),
            ("min separation", "-" if separation is None else f"{separation:.2f} m"),
            (
                "solve time p50 / p99 / max",
                f"{m.solve_ms.p50:.3f} / {m.solve_ms.p99:.3f} / {m.solve_ms.max:.3f} ms",
            ),
        ]
    msgs = summary.messages
    rows += [
        ("messages published / recorded", f"{msgs.published} / {msgs.recorded}"),
        ("wall time", f"{summary.wall_time_s:.2f} s"),
        ("recording", summary.mcap),
    ]
    if summary.exit is not None:  # swarm run
        sps, startup = summary.steps_per_s, summary.startup_s
        rows[-2:-2] = [
            ("lost / duplicated", f"{msgs.lost} / {msgs.duplicated}"),
            ("steps per second", "-" if sps is None else f"{sps:.1f}"),
            ("startup (launch to step 0)", "-" if startup is None else f"{startup:.2f} s"),
            ("agents lost", ", ".join(map(str, summary.lost_agents)) or "none"),
        ]
    for name, value in rows:
        table.add_row(name, value)
    out_console.print(table)


def _progress_bar() -> Progress:
    """A progress bar on stderr, shown only on a terminal (stdout stays clean for --json)."""
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=not err_console.is_terminal,
        transient=True,
    )


@app.command()
def sim(
    scenario: ScenarioArg = None,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    out: OutOpt = None,
    force: ForceOpt = False,
    as_json: JsonOpt = False,
    dropout: DropoutOpt = None,
    burst: BurstOpt = None,
    latency: LatencyOpt = None,
    jitter: JitterOpt = None,
    kill: KillOpt = None,
    restart: RestartOpt = None,
    fault: FaultOpt = None,
    set_: SetOpt = None,
) -> None:
    """Run world, agents and recorder in one process (in-memory bus, lockstep)."""
    from swarm.run.sim import run_sim

    resolved = resolve_scenario(
        scenario,
        controller=controller,
        seed=seed,
        steps=steps,
        agents=agents,
        faults=fault_options(dropout, burst, latency, jitter, kill, restart, fault),
        sets=set_,
    )
    path = _recording_path(scenario, resolved, out=out, force=force, mode="sim")
    with _progress_bar() as bar:
        task = bar.add_task(
            f"{resolved.name} ({resolved.controller.kind})", total=resolved.time.steps
        )
        try:
            result = run_sim(
                resolved, out=path, progress=lambda done, _total: bar.update(task, completed=done)
            )
        except OSError as exc:
            raise _fail(f"cannot write {path}: {exc}", code=1) from None
    if as_json:
        sys.stdout.write(strict_json.dumps(result.summary) + "\n")
    else:
        _print_summary(result.summary)
        _print_degraded(result.summary)
    if result.summary.degraded:
        raise typer.Exit(3)


def _print_degraded(summary: RunSummary) -> None:
    """Why a run is degraded: the agents lost, the controllers that failed."""
    if summary.lost_agents:
        err_console.print(f"[yellow]degraded:[/] agents lost during the run: {summary.lost_agents}")
    for f in summary.controller_errors:
        err_console.print(
            f"[yellow]degraded:[/] agent {f.agent}: controller failed from step "
            f"{f.first_step} ({f.periods} periods held the last command): {f.error}",
            highlight=False,
        )


@app.command()
def scenarios() -> None:
    """List the built-in scenarios."""
    table = Table(show_header=True)
    table.add_column("name", style="bold")
    table.add_column("UAVs", justify="right")
    table.add_column("steps", justify="right")
    table.add_column("description")
    for name in cfg.builtin_scenarios():
        s = cfg.load_scenario(name)
        table.add_row(name, str(s.n_agents), str(s.time.steps), s.description)
    out_console.print(table)
    out_console.print(
        "Any scenario with --agents N: a generated formation of N UAVs (tree sensing)."
    )


@app.command()
def controllers(as_json: JsonOpt = False) -> None:
    """List the controllers and neighbour estimators: built-ins and installed plugins, with
    their parameters (docs/controllers.md)."""
    from rich.markup import escape

    from agents.api import ControllerPlugin, EstimatorPlugin
    from agents.loading import available_controllers, available_estimators, parameter_defaults

    rows: list[dict[str, Any]] = []
    listed: list[tuple[str, str, str, ControllerPlugin | EstimatorPlugin | str]] = [
        ("controller", *r) for r in available_controllers()
    ]
    listed += [("estimator", *r) for r in available_estimators()]
    for role, name, origin, plugin in listed:
        if isinstance(plugin, ControllerPlugin | EstimatorPlugin):
            params = [
                {"name": p, "type": t, "default": d} for p, t, d in parameter_defaults(plugin)
            ]
            error = None
        else:
            params, error = [], plugin
        rows.append(
            {"role": role, "name": name, "origin": origin, "parameters": params, "error": error}
        )
    if as_json:
        sys.stdout.write(json.dumps(rows) + "\n")
        return
    table = Table(show_header=True)
    table.add_column("role")
    table.add_column("name", style="bold")
    table.add_column("origin")
    table.add_column("parameters (default)")
    for row in rows:
        text = row["error"] or ", ".join(
            f"{p['name']}: {p['type']} = {p['default']}" for p in row["parameters"]
        )
        table.add_row(row["role"], escape(row["name"]), escape(row["origin"]), escape(text or "-"))
    out_console.print(table)
    out_console.print(
        "Also: --controller module:attr or path/to/file.py:attr (docs/controllers.md)."
    )


@app.command()
def validate(
    scenario: ScenarioArg = None,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    dropout: DropoutOpt = None,
    burst: BurstOpt = None,
    latency: LatencyOpt = None,
    jitter: JitterOpt = None,
    kill: KillOpt = None,
    restart: RestartOpt = None,
    fault: FaultOpt = None,
    set_: SetOpt = None,
) -> None:
    """Validate a scenario (with overrides) and print the resolved configuration as JSON."""
    resolved = resolve_scenario(
        scenario,
        controller=controller,
        seed=seed,
        steps=steps,
        agents=agents,
        faults=fault_options(dropout, burst, latency, jitter, kill, restart, fault),
        sets=set_,
    )
    sys.stdout.write(json.dumps(json.loads(cfg.to_json(resolved)), indent=2) + "\n")


RunIdOpt = Annotated[str, typer.Option("--run-id", help="Run id shared by every process of a run.")]
ConnectOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--connect", help="zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447 (repeatable)."
    ),
]
ListenOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--listen", help="zenoh endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)."
    ),
]


def _setup_logging() -> None:
    import logging

    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(process)d %(name)s %(levelname)s: %(message)s"
    )


def _zenoh(mode: str, connect: list[str] | None, listen: list[str] | None) -> Any:
    from swarm.transport.zenoh_bus import ZenohOptions

    if mode not in ("peer", "client", "router"):
        raise _fail(f"--mode: one of peer, client, router, got {mode!r}")
    # A bounded first connection, so a process whose world never appears exits on its own.
    return ZenohOptions(
        mode=mode,  # type: ignore[arg-type]
        connect=tuple(connect or ()),
        listen=tuple(listen or ()),
        connect_timeout_s=120.0,
    )


@app.command()
def world(
    scenario: ScenarioArg = None,
    run_id: RunIdOpt = "run",
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    mode: Annotated[str, typer.Option("--mode", help="zenoh mode of this process.")] = "router",
    time_mode: Annotated[str, typer.Option("--time", help="lockstep or realtime.")] = "lockstep",
    speed: Annotated[float, typer.Option("--speed", help="Realtime speed factor.")] = 1.0,
    startup_timeout: Annotated[
        float, typer.Option("--startup-timeout", help="s to wait for every agent and the recorder.")
    ] = 30.0,
    step_timeout: Annotated[
        float,
        typer.Option("--step-timeout", help="Lockstep: s to wait for a live agent's command."),
    ] = 10.0,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
) -> None:
    """The world process: truth, wind, sensors and the clock; waits for every agent and the
    recorder before step 0."""
    from swarm.run.runtime import StopFlag, WorldSettings, run_world

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    if time_mode not in ("lockstep", "realtime"):
        raise _fail(f"--time: lockstep or realtime, got {time_mode!r}")
    if speed <= 0:
        raise _fail(f"--speed: must be > 0, got {speed}")
    _setup_logging()
    stop = StopFlag()
    stop.install()
    settings = WorldSettings(
        time_mode=time_mode,
        speed=speed,
        startup_timeout_s=startup_timeout,
        step_timeout_s=step_timeout,
    )
    raise typer.Exit(
        run_world(
            resolved,
            run_id=run_id,
            options=_zenoh(mode, connect, listen),
            settings=settings,
            stop=stop,
        )
    )


@app.command()
def agent(
    scenario: ScenarioArg = None,
    ids: Annotated[
        list[int], typer.Option("--id", help="UAV id(s) this process runs (repeatable).")
    ] = [1],  # noqa: B006
    run_id: RunIdOpt = "run",
    connect: ConnectOpt = None,
    listen: ListenOpt = None,
    mode: Annotated[str, typer.Option("--mode", help="zenoh mode of this process.")] = "client",
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    incarnation: Annotated[
        int, typer.Option("--incarnation", help="0; 1, 2, ... for a restart after a crash.")
    ] = 0,
    time_mode: Annotated[
        str,
        typer.Option(
            "--time",
            help="lockstep or realtime, as the world (lockstep: a bundle waits for the plans "
            "it overtook, communication mode).",
        ),
    ] = "lockstep",
) -> None:
    """An agent process: estimator and controller of one UAV (or several, each its own zenoh
    participant)."""
    from swarm.run.runtime import StopFlag, run_agents

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    bad = [i for i in ids if not 1 <= i <= resolved.n_agents]
    if bad:
        raise _fail(f"--id: {bad} not in 1..{resolved.n_agents}")
    if time_mode not in ("lockstep", "realtime"):
        raise _fail(f"--time: lockstep or realtime, got {time_mode!r}")
    _setup_logging()
    stop = StopFlag()
    stop.install()
    raise typer.Exit(
        run_agents(
            resolved,
            run_id=run_id,
            agents=ids,
            options=_zenoh(mode, connect, listen),
            stop=stop,
            incarnation=incarnation,
            lockstep=time_mode == "lockstep",
        )
    )


@app.command()
def record(
    scenario: ScenarioArg = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="MCAP file to write.")] = Path(
        "runs/run.mcap"
    ),
    run_id: RunIdOpt = "run",
    connect: ConnectOpt = None,
    listen: ListenOpt = None,
    mode: Annotated[str, typer.Option("--mode", help="zenoh mode of this process.")] = "client",
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
) -> None:
    """The recorder process: every key of the run into one MCAP file, finalised on exit."""
    from swarm.run.runtime import StopFlag, run_recorder
    from swarm.run.sim import run_metadata

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    _setup_logging()
    stop = StopFlag(grace_s=4.0)  # time to finalise the file
    stop.install()
    code = run_recorder(
        resolved,
        run_id=run_id,
        out=out,
        options=_zenoh(mode, connect, listen),
        stop=stop,
        metadata=run_metadata(resolved, mode="distributed"),
    )
    raise typer.Exit(code)


@app.command()
def router(
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
) -> None:
    """A zenoh router for runs that span machines (others connect to it)."""
    from swarm.run.runtime import StopFlag
    from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

    stop = StopFlag()
    stop.install()
    with ZenohBus(
        ZenohOptions(
            mode="router",
            listen=tuple(listen or ("tcp/0.0.0.0:7447",)),
            connect=tuple(connect or ()),
        )
    ):
        err_console.print(
            f"router listening on {', '.join(listen or ['tcp/0.0.0.0:7447'])}; Ctrl-C to stop"
        )
        stop.event.wait()


@app.command()
def run(
    scenario: ScenarioArg = None,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    out: OutOpt = None,
    force: ForceOpt = False,
    as_json: JsonOpt = False,
    time_mode: Annotated[
        str, typer.Option("--time", help="lockstep (deterministic) or realtime.")
    ] = "lockstep",
    speed: Annotated[float, typer.Option("--speed", help="Realtime speed factor.")] = 1.0,
    agents_per_process: Annotated[
        int | None,
        typer.Option(
            "--agents-per-process",
            help="Agents per process, each still its own zenoh participant. Default: one per "
            "process up to 8 agents, then packed into at most 8 processes.",
            show_default=False,
        ),
    ] = None,
    startup_timeout: Annotated[
        float, typer.Option("--startup-timeout", help="s for every process to come up.")
    ] = 30.0,
    run_id: Annotated[
        str | None, typer.Option("--run-id", help="Run id (default: a fresh one).")
    ] = None,
    dropout: DropoutOpt = None,
    burst: BurstOpt = None,
    latency: LatencyOpt = None,
    jitter: JitterOpt = None,
    kill: KillOpt = None,
    restart: RestartOpt = None,
    fault: FaultOpt = None,
    set_: SetOpt = None,
) -> None:
    """Run the swarm as processes over zenoh: recorder, world and one process per agent."""
    # First: a Ctrl-C from here on stops the run cleanly (exit 130), whatever it is doing; one
    # that came while the CLI was still importing counts too.
    stop = threading.Event()

    def on_signal(_signum: int, _frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    if EARLY_STOP.is_set():
        stop.set()

    from swarm.run.launcher import RunOptions, run_distributed

    resolved = resolve_scenario(
        scenario,
        controller=controller,
        seed=seed,
        steps=steps,
        agents=agents,
        faults=fault_options(dropout, burst, latency, jitter, kill, restart, fault),
        sets=set_,
    )
    if time_mode not in ("lockstep", "realtime"):
        raise _fail(f"--time: lockstep or realtime, got {time_mode!r}")
    if speed <= 0:
        raise _fail(f"--speed: must be > 0, got {speed}")
    if agents_per_process is not None and agents_per_process < 1:
        raise _fail(f"--agents-per-process: must be >= 1, got {agents_per_process}")
    path = _recording_path(scenario, resolved, out=out, force=force, mode="run")

    def on_event(event: Any) -> None:
        if event.kind in (
            "agent_lost",
            "agent_joined",
            "startup_failed",
            "command_timeout",
            "interrupted",
        ):
            err_console.print(
                f"[yellow]event[/] step {event.step}: {event.kind}: {event.detail}", highlight=False
            )

    def on_state(state: Any) -> None:
        if state.value == "compiling":
            err_console.print("compiling kernels (first run only)...", highlight=False)

    with _progress_bar() as bar:
        task = bar.add_task(
            f"{resolved.name} ({resolved.controller.kind}, {resolved.n_agents} agents)",
            total=resolved.time.steps,
        )
        result = run_distributed(
            resolved,
            out=path,
            options=RunOptions(
                time_mode=time_mode,
                speed=speed,
                agents_per_process=agents_per_process,
                startup_timeout_s=startup_timeout,
                run_id=run_id,
            ),
            progress=lambda done, _total: bar.update(task, completed=done + 1),
            on_event=on_event,
            stop=stop,
            on_state=on_state,
        )
    summary = result.summary
    if as_json:
        sys.stdout.write(strict_json.dumps(summary) + "\n")
    elif summary.steps == 0:
        _print_no_results(summary)
    else:
        _print_summary(summary)
        _print_degraded(summary)
        if summary.exit is not None and summary.exit.logs:
            err_console.print(f"logs kept: {summary.exit.logs}", highlight=False, soft_wrap=True)
    raise typer.Exit(result.exit_code)


_SWEEP_COLUMNS = (
    ("formation_rms_m", "RMS m", "{:.3f}"),
    ("formation_rms_last5_m", "last5 m", "{:.3f}"),
    ("iae_m_s", "IAE m s", "{:.1f}"),
    ("control_tv", "TV", "{:.0f}"),
    ("settling_time_s", "settle s", "{:.1f}"),
)


def _print_sweep_table(rows: list[dict[str, Any]], axes: Any, title: str) -> None:
    from swarm.run.sweep import point_means

    means = point_means(rows, axes, [metric for metric, _, _ in _SWEEP_COLUMNS])
    table = Table(
        title=title,
        box=None,
        header_style="bold underline",
        caption="RMS: formation error RMS (m), over the whole run and the last 5 s; IAE (m s); "
        "TV: control total variation (m/s^2); settle: mean of the seeds that settled (s)",
    )
    keys = [k for k in means[0] if k not in {m for m, _, _ in _SWEEP_COLUMNS}] if means else []
    for key in keys:
        table.add_column(key, style="bold", no_wrap=True)
    for _, header, _ in _SWEEP_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    for entry in means:
        cells = [str(entry[k]) for k in keys]
        cells += ["-" if entry[m] is None else fmt.format(entry[m]) for m, _, fmt in _SWEEP_COLUMNS]
        table.add_row(*cells)
    out_console.print(table)


@app.command()
def sweep(
    scenario: ScenarioArg = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="NAME=V1,V2,...",
            help="A swept parameter (repeatable; the runs are every combination): a dotted "
            "scenario path (faults.vision.loss_p, controller.dmpc.ants) or controller, dropout, "
            "burst, latency, jitter (as the options of the same names). Values in TOML.",
        ),
    ] = None,
    seeds: Annotated[
        int, typer.Option("--seeds", help="Seeds per grid point: scenario seed + 0..K-1.")
    ] = 1,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", help="Runs in parallel. Default: the number of CPUs."),
    ] = None,
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", help="Sweep directory (runs/, summary.csv, plots/); reused to resume."
        ),
    ] = Path("runs/sweep"),
    controller: ControllerOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    as_json: JsonOpt = False,
    dropout: DropoutOpt = None,
    burst: BurstOpt = None,
    latency: LatencyOpt = None,
    jitter: JitterOpt = None,
    kill: KillOpt = None,
    restart: RestartOpt = None,
    fault: FaultOpt = None,
    set_: SetOpt = None,
) -> None:
    """Run a grid of settings x seeds (in-process lockstep runs in parallel), resumably;
    write summary.csv/json and plots."""
    import os

    from rich.markup import escape

    from swarm.present.sweep_plots import make_plots
    from swarm.run import sweep as sw

    try:
        axes = sw.parse_grid(grid or [])
    except sw.SweepError as exc:
        raise _fail(escape(str(exc))) from None
    if controller is not None and any(a.name == "controller" for a in axes):
        raise _fail("--controller: the controller is also swept (--grid controller=...)")
    base = resolve_scenario(
        scenario, controller=controller, seed=None, steps=steps, agents=agents, sets=set_
    )
    source = scenario or cfg.DEFAULT_SCENARIO
    faults = fault_options(dropout, burst, latency, jitter, kill, restart, fault)
    try:
        plan = sw.plan_sweep(base, axes, seeds=seeds, out_dir=out, source=source, faults=faults)
    except (sw.SweepError, cfg.ScenarioError) as exc:
        raise _fail(escape(str(exc))) from None
    workers = jobs if jobs is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise _fail(f"--jobs: must be >= 1, got {workers}")
    try:
        sw.write_json_atomic(out / "sweep.json", sw.describe(plan))
    except OSError as exc:
        raise _fail(f"cannot write {out}: {exc}", code=1) from None

    with _progress_bar() as bar:
        task = bar.add_task(f"sweep {base.name}", total=len(plan.runs))

        def on_record(record: dict[str, Any]) -> None:
            bar.advance(task)
            if record["status"] == "failed":
                err_console.print(
                    f"[red]failed[/] {record['name']}: {record['error']}", highlight=False
                )

        try:
            outcome = sw.run_sweep(
                plan,
                jobs=workers,
                on_start=lambda skipped, _total: bar.update(task, completed=skipped),
                on_record=on_record,
            )
        except KeyboardInterrupt:
            err_console.print(
                f"interrupted: finished runs are kept in {out / 'runs'}; run the same command "
                "again to continue"
            )
            raise typer.Exit(130) from None
    rows = [sw.summary_row(r, axes) for r in outcome.records]
    csv_path, json_path = sw.write_summary(out, rows)
    plots = make_plots(rows, axes, out, scenario=base.name)
    if as_json:
        report = {
            "runs": len(plan.runs),
            "skipped": outcome.skipped,
            "failed": outcome.failed,
            "out": str(out),
            "summary_csv": str(csv_path),
            "summary_json": str(json_path),
            "plots": [str(p) for p in plots],
        }
        sys.stdout.write(json.dumps(report) + "\n")
    else:
        title = f"{base.name}: mean over {len(plan.seeds)} seed(s) per grid point"
        _print_sweep_table(rows, axes, title)
        out_console.print(
            f"{len(plan.runs)} runs ({outcome.skipped} skipped, {outcome.failed} failed); "
            f"{csv_path}, {json_path}, {len(plots)} plots in {out / 'plots'}",
            highlight=False,
        )
    if outcome.failed:
        raise typer.Exit(1)


@app.command()
def reproduce(
    what: Annotated[str, typer.Argument(help="What to reproduce: paper (section IV).")] = "paper",
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Directory for runs/, figures/ and report.md.")
    ] = Path("runs/reproduce"),
    steps: StepsOpt = None,
    figures: Annotated[
        bool, typer.Option("--figures/--no-figures", help="Plot every run (the paper's figures).")
    ] = True,
) -> None:
    """Run the paper's section IV (gain cases, straight, turn, 8 UAVs; Algorithms I and II and
    the QP), plot every run, and write report.md with each claim checked."""
    import time

    from swarm.present.reproduce import plan, run_all, write_report

    if what != "paper":
        raise _fail(f"reproduce: only 'paper' is known, got {what!r}")
    if steps is not None and steps < 1:
        raise _fail(f"--steps: must be >= 1, got {steps}")
    started = time.perf_counter()
    with _progress_bar() as bar:
        task = bar.add_task("reproduce", total=len(plan(steps)))

        def progress(label: str, done: int, _total: int) -> None:
            bar.update(task, completed=done, description=label)

        outcomes = run_all(out, steps=steps, figures=figures, progress=progress)
    report = write_report(outcomes, out, wall_time_s=time.perf_counter() - started)
    err_console.print(f"{len(outcomes)} runs; report: {report}", highlight=False)
    sys.stdout.write(f"{report}\n")


@app.command()
def plot(
    recording: Annotated[
        Path, typer.Argument(help="An MCAP recording (of swarm sim, run or sweep).")
    ],
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Directory for the PNG files. Default: <RECORDING without .mcap>-plots/.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Draw the paper's figures of a recording (position, velocity/angle errors, inputs, cost,
    3D trajectory, solve time; faults marked) as PNG files; print the files written."""
    from mcap.exceptions import McapError
    from rich.markup import escape

    from swarm.present.plots import plot_recording

    if not recording.is_file():
        raise _fail(f"{escape(str(recording))}: no such file")
    out_dir = out if out is not None else recording.with_name(f"{recording.stem}-plots")
    try:
        files = plot_recording(recording, out_dir)
    except OSError as exc:
        raise _fail(escape(f"{recording} -> {out_dir}: {exc}"), code=1) from None
    except (McapError, ValueError, cfg.ScenarioError) as exc:
        reason = str(exc) or type(exc).__name__
        raise _fail(escape(f"{recording}: not a readable swarm recording: {reason}")) from None
    for path in files:
        sys.stdout.write(f"{path}\n")


RecordingArg = Annotated[Path, typer.Argument(help="An MCAP recording (of swarm sim, run, sweep).")]


def _print_recording_warnings(warnings: list[str], prefix: str = "") -> None:
    from rich.markup import escape

    for warning in warnings:
        err_console.print(f"[yellow]warning:[/] {escape(prefix + warning)}", highlight=False)


@app.command()
def analyze(recording: RecordingArg, as_json: JsonOpt = False) -> None:
    """Analyse a recording alone, in one streaming pass: the run's metrics, per-agent metrics,
    messages and links, solve times, constraint violations, events (a cut file: as far as it
    goes, with a warning)."""
    from rich.markup import escape

    from swarm.present.analysis_view import report_tables
    from swarm.results.analysis import AnalysisError, analyze_recording

    try:
        result = analyze_recording(recording)
    except AnalysisError as exc:
        raise _fail(escape(str(exc))) from None
    _print_recording_warnings(result.report.warnings)
    if as_json:
        sys.stdout.write(strict_json.dumps(result.report) + "\n")
        return
    for table in report_tables(result.report):
        out_console.print(table)


@app.command()
def compare(
    recordings: Annotated[list[Path], typer.Argument(help="Two or more MCAP recordings.")],
    as_json: JsonOpt = False,
    out: Annotated[
        Path | None,
        typer.Option("--out", "-o", help="Directory for the overlay plot compare.png."),
    ] = None,
) -> None:
    """The metrics of several recordings side by side; with -o an overlay plot of the follower
    formation error and the leader tracking error against time."""
    from rich.markup import escape

    from swarm.present.analysis_view import comparison_table, plot_comparison
    from swarm.results.compare import compare_recordings
    from swarm.results.reading import AnalysisError

    if len(recordings) < 2:
        raise _fail("compare: give at least two recordings")
    try:
        analyses, report = compare_recordings(recordings)
    except AnalysisError as exc:
        raise _fail(escape(str(exc))) from None
    labels = [entry.label for entry in report.recordings]
    for entry in report.recordings:
        _print_recording_warnings(entry.warnings, prefix=f"{entry.label}: ")
    plot: str | None = None
    if out is not None:
        try:
            plot = str(plot_comparison(analyses, labels, out / "compare.png"))
        except OSError as exc:
            raise _fail(escape(f"cannot write {out}: {exc}"), code=1) from None
    if as_json:
        sys.stdout.write(strict_json.dumps(msgspec.structs.replace(report, plot=plot)) + "\n")
        return
    out_console.print(comparison_table(analyses, labels))
    if plot:
        out_console.print(f"plot: {escape(plot)}", highlight=False)


@app.command()
def export(
    recording: RecordingArg,
    fmt: Annotated[str, typer.Option("--format", "-f", help="csv or parquet.")] = "csv",
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            help="Output directory. Default: <RECORDING without .mcap>-export/.",
            show_default=False,
        ),
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Tidy tables of a recording for your own tools: states, reference, telemetry, messages,
    events, impairments (one file each, CSV or Parquet) and config.json."""
    from rich.markup import escape

    from swarm.results.export import ExportError, export_recording

    out_dir = out if out is not None else recording.with_name(f"{recording.stem}-export")
    try:
        result = export_recording(recording, out_dir, fmt=fmt)
    except ExportError as exc:
        raise _fail(escape(str(exc))) from None
    except OSError as exc:
        raise _fail(escape(f"cannot write {out_dir}: {exc}"), code=1) from None
    _print_recording_warnings(result.warnings)
    if as_json:
        tables = {
            name: {"file": str(path), "rows": result.rows.get(name)}
            for name, path in result.files.items()
        }
        report = {"format": fmt, "out": str(out_dir), "tables": tables}
        sys.stdout.write(json.dumps({**report, "warnings": result.warnings}) + "\n")
        return
    table = Table(title=escape(f"{recording} -> {out_dir}"))
    table.add_column("table", style="bold")
    table.add_column("rows", justify="right")
    table.add_column("file")
    for name, path in result.files.items():
        rows = result.rows.get(name)
        table.add_row(name, "-" if rows is None else str(rows), escape(str(path)))
    out_console.print(table)


log_app = typer.Typer(
    help="Inspect and repair MCAP recordings, damaged ones too (cut short, corrupted chunks).",
    no_args_is_help=True,
)
app.add_typer(log_app, name="log")


@log_app.command("info")
def log_info(
    recording: Annotated[Path, typer.Argument(help="An MCAP recording.", show_default=False)],
    as_json: JsonOpt = False,
    quick: Annotated[
        bool,
        typer.Option(
            "--quick", help="Trust a complete file's summary: skip the CRC check of every chunk."
        ),
    ] = False,
    linear: Annotated[
        bool, typer.Option("--linear", help="Ignore the summary: read every record (slower).")
    ] = False,
) -> None:
    """Channels, message counts, duration, run metadata, steps covered and configuration of a
    recording; truncation and corrupted chunks reported (a damaged file is read linearly)."""
    from rich.markup import escape

    from swarm.recording.damage import NotMcapError
    from swarm.recording.info import format_info, info_dict
    from swarm.recording.scan import scan

    if not recording.is_file():
        raise _fail(f"{escape(str(recording))}: no such file")
    try:
        result = scan(recording, verify=not quick, linear=linear)
    except NotMcapError as exc:
        raise _fail(escape(str(exc))) from None
    except OSError as exc:
        raise _fail(escape(f"cannot read {recording}: {exc}"), code=1) from None
    sys.stdout.write(json.dumps(info_dict(result)) + "\n" if as_json else format_info(result))


@log_app.command("recover")
def log_recover(
    source: Annotated[
        Path, typer.Argument(help="The damaged or truncated recording.", show_default=False)
    ],
    output: Annotated[
        Path, typer.Argument(help="The MCAP file to write (never SOURCE).", show_default=False)
    ],
    as_json: JsonOpt = False,
) -> None:
    """Write a complete, indexed copy of everything intact in SOURCE (schemas, channels,
    attachments, metadata, every intact message in order) plus a `recovered` metadata record
    saying what was lost."""
    from rich.markup import escape

    from swarm.recording.info import format_recover, recover_dict
    from swarm.recording.recover import recover

    if not source.is_file():
        raise _fail(f"{escape(str(source))}: no such file")
    try:
        result = recover(source, output)
    except ValueError as exc:  # not MCAP, or OUTPUT is SOURCE
        raise _fail(escape(str(exc))) from None
    except OSError as exc:
        raise _fail(escape(f"{source} -> {output}: {exc}"), code=1) from None
    sys.stdout.write(json.dumps(recover_dict(result)) + "\n" if as_json else format_recover(result))


def main() -> None:
    app()


if __name__ == "__main__":
    main()
