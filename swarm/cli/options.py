"""The options several commands share, as ``Annotated`` types (one definition, the same
``--help`` everywhere), and the fault shorthands gathered into
:class:`swarm.faults.options.FaultOptions` (docs/faults.md; docs/architecture.md, "Layers")."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from swarm.core.config.presets import PRESETS

if TYPE_CHECKING:
    from swarm.faults.options import FaultOptions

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

PresetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--preset",
        metavar="NAME",
        help="A named set of --set assignments, applied before --set (which still wins): "
        + ", ".join(f"{name} ({PRESETS[name].description})" for name in sorted(PRESETS))
        + ". Listed by `swarm scenarios` (repeatable).",
    ),
]

SecureOpt = Annotated[
    bool,
    typer.Option(
        "--secure/--no-secure",
        help="Mutual TLS on every link with certificates made for this run, and zenoh's access "
        "control by certificate: agent N publishes only its own keys, only the world truth, "
        "sensors and clock (docs/security.md). --no-secure: plain TCP, sessions pinned unless "
        "--no-pin-sessions, for a process that "
        "connects without a certificate (docs/decisions.md, "
        '"Secure runs are the default (issue 13)").',
    ),
]

PinSessionsOpt = Annotated[
    bool,
    typer.Option(
        "--pin-sessions/--no-pin-sessions",
        help="With --no-secure: a zenoh session id made for each process of the run (an "
        "external agent's in its connection details), and the world admitting those sessions "
        "only, so a process the run did not start hears nothing and cannot publish on its "
        'keys (docs/security.md, "Open runs: pinned sessions"). --no-pin-sessions: anyone '
        "who reaches the world's port may publish and listen. Ignored with --secure.",
    ),
]

LiveOpt = Annotated[
    bool,
    typer.Option(
        "--live/--no-live",
        help="Serve the run to Foxglove while it flies (WebSocket, its 3D scene, poses, "
        "formation errors and event log; the server's time is the simulated time; prints the "
        "address; docs/foxglove.md).",
    ),
]
LiveHostOpt = Annotated[
    str,
    typer.Option("--live-host", help="Address the live view listens on (this machine only)."),
]
LivePortOpt = Annotated[
    int,
    typer.Option("--live-port", help="Port of the live view (0: one the kernel picks).", min=0),
]
LiveWaitOpt = Annotated[
    float,
    typer.Option(
        "--live-wait-s",
        help="Wait up to this many s for a viewer to subscribe before the flight starts "
        "(0: start at once).",
        min=0.0,
    ),
]

RecordingArg = Annotated[Path, typer.Argument(help="An MCAP recording (of swarm sim, run, sweep).")]


def fault_options(
    dropout: float | None,
    burst: float | None,
    latency: float | None,
    jitter: float | None,
    kill: list[str] | None,
    restart: list[str] | None,
    fault: list[str] | None,
) -> FaultOptions:
    """The fault shorthands of one command line (docs/faults.md), as given."""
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
