"""The ``swarm`` command line. It composes; the logic lives in swarm/, world/ and agents/."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from swarm import config as cfg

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
        "--controller", "-c", help="dmpc (Algorithm II), backstepping (Algorithm I) or qp."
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
        help="MCAP file to write. Default: runs/<scenario>-<controller>-seed<S>.mcap.",
    ),
]
JsonOpt = Annotated[
    bool, typer.Option("--json", help="Print one JSON object on stdout instead of a table.")
]


def _fail(message: str, code: int = 2) -> typer.Exit:
    err_console.print(f"[bold red]error:[/] {message}", highlight=False)
    return typer.Exit(code)


def resolve_scenario(
    scenario: str | None,
    *,
    controller: str | None,
    seed: int | None,
    steps: int | None,
    agents: int | None,
) -> cfg.Scenario:
    """Load, override and validate a scenario; exit 2 naming the field on any problem."""
    source = scenario or cfg.DEFAULT_SCENARIO
    try:
        loaded = cfg.load_scenario(scenario)
        return cfg.apply_overrides(
            loaded, source=source, steps=steps, seed=seed, controller=controller, agents=agents
        )
    except cfg.ScenarioError as exc:
        raise _fail(str(exc)) from None


def _print_summary(summary: dict[str, Any]) -> None:
    m = summary["metrics"]
    table = Table(title=f"{summary['scenario']} - {summary['controller']}", show_header=False)
    table.add_column("metric", style="bold")
    table.add_column("value", justify="right")
    settle = m["settling_time_s"]
    rows = [
        ("agents x steps", f"{summary['agents']} x {summary['steps']} (Ts = {summary['dt']} s)"),
        ("seed", str(summary["seed"])),
        ("formation error RMS", f"{m['formation_rms_m']:.3f} m"),
        ("formation error, final (max)", f"{m['formation_final_m']:.3f} m"),
        ("leader tracking RMS", f"{m['leader_tracking_rms_m']:.3f} m"),
        ("settling time (< 0.5 m)", "never" if settle is None else f"{settle:.1f} s"),
        ("IAE of the errors", f"{m['iae_m_s']:.2f} m s"),
        ("control total variation", f"{m['control_tv']:.1f} m/s^2"),
        ("control effort", f"{m['control_effort']:.1f} m^2/s^3"),
        ("min separation", f"{m['min_separation_m']:.2f} m"),
        (
            "solve time p50 / p99 / max",
            " / ".join(f"{m['solve_ms'][k]:.3f}" for k in ("p50", "p99", "max")) + " ms",
        ),
        (
            "messages published / recorded",
            f"{summary['messages']['published']} / {summary['messages']['recorded']}",
        ),
        ("wall time", f"{summary['wall_time_s']:.2f} s"),
        ("recording", summary["mcap"]),
    ]
    for name, value in rows:
        table.add_row(name, value)
    out_console.print(table)


@app.command()
def sim(
    scenario: ScenarioArg = None,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    out: OutOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Run world, agents and recorder in one process (in-memory bus, lockstep)."""
    from swarm.sim import run_sim

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    path = (
        out or Path("runs") / f"{resolved.name}-{resolved.controller.kind}-seed{resolved.seed}.mcap"
    )
    show_progress = err_console.is_terminal
    with Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err_console,
        disable=not show_progress,
        transient=True,
    ) as bar:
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
        sys.stdout.write(json.dumps(result.summary) + "\n")
    else:
        _print_summary(result.summary)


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
def validate(
    scenario: ScenarioArg = None,
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
) -> None:
    """Validate a scenario (with overrides) and print the resolved configuration as JSON."""
    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    sys.stdout.write(json.dumps(json.loads(cfg.to_json(resolved)), indent=2) + "\n")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
