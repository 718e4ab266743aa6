"""The process roles the launcher starts (docs/architecture.md, "The distributed runtime"):
world, agent, record, and a zenoh router for runs across machines; each one zenoh
participant, stopped by SIGINT/SIGTERM ("Supervision"). With ``--tls DIR`` a role's every link
is mutually authenticated TLS with its certificate from DIR, and the session that listens (the
world, a router) enforces the access control of the certificates' names (docs/security.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from swarm.cli.console import err_console, fail
from swarm.cli.live_view import DEFAULT_LIVE_PORT, LIVE_HOST, start_live_view
from swarm.cli.options import (
    AgentsOpt,
    ControllerOpt,
    LiveHostOpt,
    LiveOpt,
    LivePortOpt,
    LiveWaitOpt,
    ScenarioArg,
    SeedOpt,
    StepsOpt,
)
from swarm.cli.scenario_input import resolve_scenario
from swarm.core.ingress import ingress_caps_hz

if TYPE_CHECKING:
    from collections.abc import Mapping

    from swarm.core import config as cfg
    from swarm.recording.live import LiveView
    from swarm.run.runtime import StopFlag
    from swarm.security.pins import Pin
    from swarm.transport.zenoh_bus import ZenohOptions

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
        "--listen",
        help="zenoh endpoint to listen on, e.g. tls/10.0.0.1:7447 (repeatable).",
    ),
]
TlsOpt = Annotated[
    Path | None,
    typer.Option(
        "--tls",
        metavar="DIR",
        help="Secure: mutual TLS with this role's certificate from DIR (swarm certs), "
        "endpoints tls/HOST:PORT; a listening role enforces the access control "
        "(docs/security.md).",
    ),
]
PinsOpt = Annotated[
    Path | None,
    typer.Option(
        "--pins",
        metavar="FILE",
        help="Open run: this role's zenoh session id from FILE (the pins.json form of "
        "swarm/security/pins.py; swarm run writes one for each of its runs); "
        "the world admits only the sessions FILE names, connected to it directly (not "
        "through swarm router, which has no pin; docs/security.md).",
    ),
]
ROUTER_LISTEN = "127.0.0.1:7447"
"""Where ``swarm router`` listens unless told otherwise: loopback only."""


def _setup_logging() -> None:
    """Log lines on stderr with the time and the process id."""
    import logging

    logging.basicConfig(
        level=logging.INFO, format="%(asctime)s %(process)d %(name)s %(levelname)s: %(message)s"
    )


def _zenoh_options(
    mode: str,
    connect: list[str] | None,
    listen: list[str] | None,
    *,
    tls: Path | None = None,
    pins: Path | None = None,
    role: str = "",
    run: str = "*",
    n_agents: int | None = None,
    ingress_caps_hz: dict[str, float] | None = None,
    connect_timeout_s: float | None = 120.0,
) -> ZenohOptions:
    """The zenoh session of this role: with ``tls``, ``role``'s certificate; with ``pins``,
    ``role``'s session id; and if it listens (not a client), the access control of run ``run``
    enforced (:func:`_access`). Exit 2 on a mode zenoh does not have, both ``tls`` and
    ``pins``, a missing certificate or pin, a bad pins file or an endpoint of the wrong
    scheme."""
    from swarm.security.certs import role_files
    from swarm.security.pins import read_pins, zid_of
    from swarm.transport.zenoh_bus import ZenohOptions

    if mode not in ("peer", "client", "router"):
        raise fail(f"--mode: one of peer, client, router, got {mode!r}")
    if tls is not None and pins is not None:
        raise fail("--pins is for open runs: with --tls the certificates name the roles")
    try:
        pinned = read_pins(pins) if pins is not None else None
        listening = mode != "client"
        # A bounded first connection, so a process whose world never appears exits on its own.
        return ZenohOptions(
            mode=mode,  # type: ignore[arg-type]
            connect=tuple(connect or ()),
            listen=tuple(listen or ()),
            connect_timeout_s=connect_timeout_s,
            tls=role_files(tls, role) if tls is not None else None,
            access_control=_access(tls, pinned, run=run, n_agents=n_agents) if listening else None,
            ingress_caps_hz=ingress_caps_hz if listen and listening else None,
            zid=zid_of(pinned, role) if pinned is not None else None,
        )
    except ValueError as exc:  # CertError and PinError too
        raise fail(str(exc)) from None


def _access(
    tls: Path | None, pinned: Mapping[str, Pin] | None, *, run: str, n_agents: int | None
) -> dict[str, Any] | None:
    """The access control of a listening role (swarm/security/acl.py): every role of the run,
    the agent certificates of DIR's roster; or, open, the sessions of the pins; None: neither
    (ValueError from a bad roster)."""
    from swarm.security.acl import access_control
    from swarm.security.certs import read_roster
    from swarm.security.pins import roster_of

    if pinned is not None:
        zids = {role: pin.zid for role, pin in pinned.items()}
        return access_control(roster_of(pinned), run=run, n_agents=n_agents, zids=zids)
    if tls is not None:
        return access_control(read_roster(tls), run=run, n_agents=n_agents)
    return None


def world(
    scenario: ScenarioArg = None,
    run_id: RunIdOpt = "run",
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    tls: TlsOpt = None,
    pins: PinsOpt = None,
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
        raise fail(f"--time: lockstep or realtime, got {time_mode!r}")
    if speed <= 0:
        raise fail(f"--speed: must be > 0, got {speed}")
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
            options=_zenoh_options(
                mode,
                connect,
                listen,
                tls=tls,
                pins=pins,
                role="world",
                run=run_id,
                n_agents=resolved.n_agents,
                # the run's router: a flood on one key is cut per link (docs/admission.md)
                ingress_caps_hz=ingress_caps_hz(run_id, resolved.n_agents),
            ),
            settings=settings,
            stop=stop,
        )
    )


def agent(
    scenario: ScenarioArg = None,
    ids: Annotated[
        list[int], typer.Option("--id", help="UAV id(s) this process runs (repeatable).")
    ] = [1],  # noqa: B006
    run_id: RunIdOpt = "run",
    connect: ConnectOpt = None,
    listen: ListenOpt = None,
    tls: TlsOpt = None,
    pins: PinsOpt = None,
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
    """An agent process: estimator and controller of one UAV (or several over one zenoh
    session). With --tls its certificate is agent-N (one --id) or agents-A-B (A the first
    --id, B the last)."""
    from swarm.run.runtime import StopFlag, run_agents
    from swarm.security.roles import agent_role

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    bad = [i for i in ids if not 1 <= i <= resolved.n_agents]
    if bad:
        raise fail(f"--id: {bad} not in 1..{resolved.n_agents}")
    if time_mode not in ("lockstep", "realtime"):
        raise fail(f"--time: lockstep or realtime, got {time_mode!r}")
    _setup_logging()
    stop = StopFlag()
    stop.install()
    raise typer.Exit(
        run_agents(
            resolved,
            run_id=run_id,
            agents=ids,
            options=_zenoh_options(
                mode,
                connect,
                listen,
                tls=tls,
                pins=pins,
                role=agent_role(ids),
                run=run_id,
                n_agents=resolved.n_agents,
            ),
            stop=stop,
            incarnation=incarnation,
            lockstep=time_mode == "lockstep",
        )
    )


def record(
    scenario: ScenarioArg = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="MCAP file to write.")] = Path(
        "runs/run.mcap"
    ),
    run_id: RunIdOpt = "run",
    connect: ConnectOpt = None,
    listen: ListenOpt = None,
    tls: TlsOpt = None,
    pins: PinsOpt = None,
    mode: Annotated[str, typer.Option("--mode", help="zenoh mode of this process.")] = "client",
    controller: ControllerOpt = None,
    seed: SeedOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
    live: LiveOpt = False,
    live_host: LiveHostOpt = LIVE_HOST,
    live_port: LivePortOpt = DEFAULT_LIVE_PORT,
    live_wait_s: LiveWaitOpt = 0.0,
) -> None:
    """The recorder process: every key of the run into one MCAP file, finalised on exit; with
    --live it also serves the run's Foxglove views (swarm/recording/live.py)."""
    from swarm.run.runtime import StopFlag

    resolved = resolve_scenario(
        scenario, controller=controller, seed=seed, steps=steps, agents=agents
    )
    _setup_logging()
    stop = StopFlag(grace_s=4.0)  # time to finalise the file
    stop.install()
    view = (
        start_live_view(host=live_host, port=live_port, wait_s=live_wait_s, stop=stop.event)
        if live
        else None
    )
    try:
        code = _record(resolved, out, run_id, connect, listen, tls, pins, mode, stop, view)
    finally:
        if view is not None:
            view.close()
    raise typer.Exit(code)


def _record(
    resolved: cfg.Scenario,
    out: Path,
    run_id: str,
    connect: list[str] | None,
    listen: list[str] | None,
    tls: Path | None,
    pins: Path | None,
    mode: str,
    stop: StopFlag,
    view: LiveView | None,
) -> int:
    from swarm.run.metadata import run_metadata
    from swarm.run.runtime import run_recorder

    return run_recorder(
        resolved,
        run_id=run_id,
        out=out,
        options=_zenoh_options(
            mode,
            connect,
            listen,
            tls=tls,
            pins=pins,
            role="recorder",
            run=run_id,
            n_agents=resolved.n_agents,
        ),
        stop=stop,
        metadata=run_metadata(resolved, mode="distributed"),
        live=view,
    )


def _is_loopback(endpoint: str) -> bool:
    host = endpoint.split("/", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1") or host.startswith("127.")


def router(
    listen: ListenOpt = None,
    connect: ConnectOpt = None,
    tls: TlsOpt = None,
) -> None:
    """A zenoh router for runs that span machines (others connect to it). Listens on
    127.0.0.1:7447 unless --listen says otherwise; with --tls it admits only certificates of
    DIR's CA and enforces what each may do (docs/security.md)."""
    from swarm.run.runtime import StopFlag
    from swarm.transport.zenoh_bus import ZenohBus

    scheme = "tls" if tls is not None else "tcp"
    endpoints = list(listen or [f"{scheme}/{ROUTER_LISTEN}"])
    options = _zenoh_options(
        "router",
        connect,
        endpoints,
        tls=tls,
        role="router",
        connect_timeout_s=None,
    )
    exposed = [e for e in endpoints if not _is_loopback(e)]
    if exposed and tls is None:
        err_console.print(
            f"[bold yellow]warning:[/] listening on {', '.join(exposed)} without --tls: anyone "
            "who reaches it can join and publish anything (docs/security.md)",
            highlight=False,
            soft_wrap=True,
        )
    stop = StopFlag()
    stop.install()
    with ZenohBus(options):
        err_console.print(
            f"router listening on {', '.join(endpoints)}; Ctrl-C to stop", highlight=False
        )
        stop.event.wait()
