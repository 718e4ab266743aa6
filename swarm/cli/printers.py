"""What a run prints on the console: the summary table, why a run that never stepped has no
results, the degraded lines, a recording's warnings (docs/architecture.md, "Supervision" for
how a run ends; the numbers come typed from swarm/results/summary.py)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from rich.table import Table

from swarm.cli.console import err_console, out_console
from swarm.core.metrics import separation_text

if TYPE_CHECKING:
    from swarm.results.summary import RunSummary


def print_external_agent(details: dict[str, Any], path: Path, timeout_s: float) -> None:
    """What an external agent needs to connect (swarm/run/external.py), on stderr, before the
    run waits for it (docs/protocol.md, "Connection details")."""
    from swarm.run.external import hint

    agent, keys = details["agent"], details["keys"]
    lines = [
        f"[bold]external agent {agent}[/]: waiting up to {timeout_s:g} s for it to join",
        f"  protocol: {details['protocol_version']}",
        f"  endpoint: {details['endpoint']}",
        f"  run id:   {details['run_id']}",
        f"  keys:     receive {keys['sensors']}, send {keys['command']}, "
        f"liveliness {keys['alive']}",
        f"  details:  {path}",
        f"  start it: {hint(path)}",
    ]
    tls = details.get("tls")
    if tls is not None:  # a secure run: the agent's own certificate of this run's CA
        lines[-2:-2] = [f"  tls:      CA {tls['ca']}, certificate {tls['cert']}, key {tls['key']}"]
    for line in lines:
        err_console.print(line, highlight=False, soft_wrap=True)


def print_no_results(summary: RunSummary) -> None:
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


def print_summary(summary: RunSummary) -> None:
    """The summary of a sim or a run as a table on stdout (a run adds its messages lost,
    speed, startup and agents lost)."""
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
        settle = m.settling_time_s
        rows += [
            ("formation error RMS", f"{m.formation_rms_m:.3f} m"),
            ("formation error RMS, last 5 s", f"{m.formation_rms_last5_m:.3f} m"),
            ("formation error, final (max)", f"{m.formation_final_m:.3f} m"),
            ("leader tracking RMS", f"{m.leader_tracking_rms_m:.3f} m"),
            ("settling time (< 0.5 m)", "never" if settle is None else f"{settle:.1f} s"),
            ("IAE of the errors", f"{m.iae_m_s:.2f} m s"),
            ("control total variation", f"{m.control_tv:.1f} m/s^2"),
            ("control effort", f"{m.control_effort:.1f} m^2/s^3"),
            ("min separation", separation_text(m)),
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
            ("commands late / missing", _command_timing(summary)),
        ]
    for name, value in rows:
        table.add_row(name, value)
    out_console.print(table)


def _command_timing(summary: RunSummary) -> str:
    """Per agent with any: its commands applied late / its steps without one."""
    late = [f"agent {c.agent}: {c.late} / {c.missing}" for c in summary.commands]
    return "; ".join(late) or "none"


def print_degraded(summary: RunSummary) -> None:
    """Why a run is degraded: the agents lost, the controllers that failed, the agents that did
    not answer a lockstep step."""
    if summary.lost_agents:
        err_console.print(f"[yellow]degraded:[/] agents lost during the run: {summary.lost_agents}")
    if (summary.events or {}).get("command_missing"):
        silent = [f"agent {c.agent} ({c.missing} steps)" for c in summary.commands if c.missing]
        err_console.print(
            "[yellow]degraded:[/] lockstep steps integrated without a command (not answered"
            f" within the step timeout; the UAV held its input): {', '.join(silent) or '?'}",
            highlight=False,
        )
    for f in summary.controller_errors:
        err_console.print(
            f"[yellow]degraded:[/] agent {f.agent}: controller failed from step "
            f"{f.first_step} ({f.periods} periods held the last command): {f.error}",
            highlight=False,
        )


def print_recording_warnings(warnings: list[str], prefix: str = "") -> None:
    """A recording read as far as it goes: each warning on stderr."""
    from rich.markup import escape

    for warning in warnings:
        err_console.print(f"[yellow]warning:[/] {escape(prefix + warning)}", highlight=False)
