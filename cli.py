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

import typer

from swarm.cli import batch, certs, offline, roles, run_commands, scaffold_commands
from swarm.cli.scenario_input import resolve_scenario

__all__ = ["EARLY_STOP", "app", "main", "resolve_scenario"]

app = typer.Typer(
    name="swarm",
    help="Software-in-the-loop swarm emulator for UAV formation control (DMPC + ACO, "
    "backstepping, QP) with communication faults.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
# The commands, in the order `swarm --help` lists them; each module is one concept of
# swarm/cli/ (docs/architecture.md, "Layers").
app.command()(run_commands.sim)
app.command()(run_commands.scenarios)
app.command()(run_commands.controllers)
app.add_typer(scaffold_commands.controller_app, name="controller")
app.command()(run_commands.validate)
app.command()(roles.world)
app.command()(roles.agent)
app.command()(roles.record)
app.command()(roles.router)
app.command("run")(run_commands.run_command(EARLY_STOP))
app.command()(batch.sweep)
app.command()(batch.reproduce)
app.command()(offline.plot)
app.command()(offline.analyze)
app.command()(offline.compare)
app.command()(offline.export)
app.add_typer(offline.log_app, name="log")
app.add_typer(certs.certs_app, name="certs")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
