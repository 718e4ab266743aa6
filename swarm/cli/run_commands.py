"""The commands that run a scenario or describe what can run: sim (one process, lockstep),
run (the distributed runtime, docs/architecture.md "The distributed runtime"), validate,
scenarios and controllers (docs/controllers.md)."""

from __future__ import annotations

import json
import signal
import sys
import threading
from collections.abc import Callable
from typing import Annotated, Any

import typer
from rich.table import Table

from swarm.cli.console import err_console, fail, out_console, progress_bar
from swarm.cli.live_view import DEFAULT_LIVE_PORT, LIVE_HOST, start_live_view
from swarm.cli.options import (
    AgentsOpt,
    BurstOpt,
    ControllerOpt,
    DropoutOpt,
    FaultOpt,
    ForceOpt,
    JitterOpt,
    JsonOpt,
    KillOpt,
    LatencyOpt,
    LiveHostOpt,
    LiveOpt,
    LivePortOpt,
    LiveWaitOpt,
    OutOpt,
    PinSessionsOpt,
    PresetOpt,
    RestartOpt,
    ScenarioArg,
    SecureOpt,
    SeedOpt,
    SetOpt,
    StepsOpt,
    fault_options,
)
from swarm.cli.printers import (
    print_degraded,
    print_external_agent,
    print_no_results,
    print_summary,
)
from swarm.cli.scenario_input import recording_path, resolve_scenario
from swarm.core import config as cfg
from swarm.core.config.presets import describe
from swarm.results import strict_json
from swarm.run.external import EXTERNAL_STARTUP_TIMEOUT_S, check_external_agents
from swarm.run.sim_recorder import RecorderProcessError
from swarm.security import SECURE_BY_DEFAULT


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
    preset: PresetOpt = None,
    set_: SetOpt = None,
    live: LiveOpt = False,
    live_host: LiveHostOpt = LIVE_HOST,
    live_port: LivePortOpt = DEFAULT_LIVE_PORT,
    live_wait_s: LiveWaitOpt = 0.0,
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
        presets=preset,
        sets=set_,
    )
    path = recording_path(scenario, resolved, out=out, force=force, mode="sim")
    view = start_live_view(host=live_host, port=live_port, wait_s=live_wait_s) if live else None
    try:
        with progress_bar() as bar:
            task = bar.add_task(
                f"{resolved.name} ({resolved.controller.kind})", total=resolved.time.steps
            )
            try:
                result = run_sim(
                    resolved,
                    out=path,
                    progress=lambda done, _total: bar.update(task, completed=done),
                    live=view,
                )
            except OSError as exc:
                raise fail(f"cannot write {path}: {exc}", code=1) from None
            except RecorderProcessError as exc:
                raise fail(f"recording {path}: {exc}", code=1) from None
    finally:
        if view is not None:
            view.close()
    if as_json:
        sys.stdout.write(strict_json.dumps(result.summary) + "\n")
    else:
        print_summary(result.summary)
        print_degraded(result.summary)
    if result.summary.degraded:
        raise typer.Exit(3)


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
    presets = Table(show_header=True, title="presets (--preset NAME on sim, run, sweep, validate)")
    presets.add_column("name", style="bold")
    presets.add_column("sets")
    presets.add_column("description")
    for name in sorted(cfg.PRESETS):
        p = cfg.PRESETS[name]
        presets.add_row(name, describe(p), p.description)
    out_console.print(presets)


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
    preset: PresetOpt = None,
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
        presets=preset,
        sets=set_,
    )
    sys.stdout.write(json.dumps(json.loads(cfg.to_json(resolved)), indent=2) + "\n")


def run_command(early_stop: threading.Event) -> Callable[..., None]:
    """The ``run`` command, seeing ``early_stop``: the event cli.py sets on a SIGINT/SIGTERM
    that came while it was still importing (docs/architecture.md, "Supervision")."""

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
                help="Agents per process (one zenoh session per process). Default: as many "
                "processes as cores, one more per 16 agents, at most 8 processes.",
                show_default=False,
            ),
        ] = None,
        startup_timeout: Annotated[
            float | None,
            typer.Option(
                "--startup-timeout",
                help="s for every process to come up. Default: 30, or "
                f"{EXTERNAL_STARTUP_TIMEOUT_S:g} with --external-agent (started by hand).",
                show_default=False,
            ),
        ] = None,
        external_agent: Annotated[
            list[int] | None,
            typer.Option(
                "--external-agent",
                help="Do not start agent I: an agent written elsewhere takes its place "
                "(docs/protocol.md); prints what it needs to connect. Repeatable.",
                show_default=False,
            ),
        ] = None,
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
        preset: PresetOpt = None,
        set_: SetOpt = None,
        secure: SecureOpt = SECURE_BY_DEFAULT,
        pin_sessions: PinSessionsOpt = True,
        live: LiveOpt = False,
        live_host: LiveHostOpt = LIVE_HOST,
        live_port: LivePortOpt = DEFAULT_LIVE_PORT,
        live_wait_s: LiveWaitOpt = 0.0,
    ) -> None:
        """Run the swarm as processes over zenoh: recorder, world and the agents' processes."""
        # First: a Ctrl-C from here on stops the run cleanly (exit 130), whatever it is doing; one
        # that came while the CLI was still importing counts too.
        stop = threading.Event()

        def on_signal(_signum: int, _frame: object) -> None:
            stop.set()

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        if early_stop.is_set():
            stop.set()

        from swarm.run.launcher import RunOptions, free_port, run_distributed

        resolved = resolve_scenario(
            scenario,
            controller=controller,
            seed=seed,
            steps=steps,
            agents=agents,
            faults=fault_options(dropout, burst, latency, jitter, kill, restart, fault),
            presets=preset,
            sets=set_,
        )
        if time_mode not in ("lockstep", "realtime"):
            raise fail(f"--time: lockstep or realtime, got {time_mode!r}")
        if speed <= 0:
            raise fail(f"--speed: must be > 0, got {speed}")
        if agents_per_process is not None and agents_per_process < 1:
            raise fail(f"--agents-per-process: must be >= 1, got {agents_per_process}")
        external = tuple(sorted(set(external_agent or ())))
        refused = check_external_agents(resolved, external)
        if refused is not None:
            raise fail(refused)
        if startup_timeout is None:
            startup_timeout = EXTERNAL_STARTUP_TIMEOUT_S if external else 30.0
        if startup_timeout <= 0:
            raise fail(f"--startup-timeout: must be > 0, got {startup_timeout}")
        path = recording_path(scenario, resolved, out=out, force=force, mode="run")
        # The recorder process serves the live view; a port is picked here (as for zenoh's
        # endpoint) so that the address can be printed before the processes start.
        port = (live_port or free_port(live_host)) if live else None
        if port is not None:
            err_console.print(f"live view: ws://{live_host}:{port}", highlight=False)

        def on_event(event: Any) -> None:
            if event.kind in (
                "agent_lost",
                "agent_joined",
                "startup_failed",
                "command_timeout",
                "interrupted",
            ):
                err_console.print(
                    f"[yellow]event[/] step {event.step}: {event.kind}: {event.detail}",
                    highlight=False,
                )

        def on_state(state: Any) -> None:
            if state.value == "compiling":
                err_console.print("compiling kernels (first run only)...", highlight=False)

        with progress_bar() as bar:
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
                    secure=secure,
                    pin_sessions=pin_sessions,
                    external_agents=external,
                    live_port=port,
                    live_host=live_host,
                    live_wait_s=live_wait_s,
                ),
                progress=lambda done, _total: bar.update(task, completed=done + 1),
                on_event=on_event,
                stop=stop,
                on_state=on_state,
                on_external=lambda details, path: print_external_agent(
                    details, path, startup_timeout
                ),
            )
        summary = result.summary
        if as_json:
            sys.stdout.write(strict_json.dumps(summary) + "\n")
        elif summary.steps == 0:
            print_no_results(summary)
        else:
            print_summary(summary)
            print_degraded(summary)
            if summary.exit is not None and summary.exit.logs:
                err_console.print(
                    f"logs kept: {summary.exit.logs}", highlight=False, soft_wrap=True
                )
        raise typer.Exit(result.exit_code)

    return run
