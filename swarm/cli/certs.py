"""``swarm certs``: the CA and the roles' certificates of secure runs across machines
(swarm/security/certs.py; docs/security.md, "Certificates")."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.console import err_console, fail, out_console

certs_app = typer.Typer(
    help="Certificates for secure runs: a CA, then one certificate per role (docs/security.md).",
    no_args_is_help=True,
)

DaysOpt = Annotated[float | None, typer.Option("--days", help="Validity, days.")]


@certs_app.command("init")
def init(
    directory: Annotated[Path, typer.Argument(help="Directory of the CA (created).")],
    days: DaysOpt = None,
) -> None:
    """Make a CA (EC P-256) in DIR: ca.crt to copy to every machine, ca.key (0600) to keep."""
    from swarm.security import certs

    try:
        path = certs.init_ca(directory, days=certs.CA_DAYS if days is None else days)
    except ValueError as exc:
        raise fail(str(exc)) from None
    out_console.print(str(path), highlight=False, soft_wrap=True)
    err_console.print(f"CA made; now: swarm certs issue ROLE --dir {directory}", highlight=False)


@certs_app.command("issue")
def issue(
    role: Annotated[
        str,
        typer.Argument(
            help="world, recorder, launcher, router, agent-N or agents-A-B (the certificate's "
            "common name: what its holder may do)."
        ),
    ],
    directory: Annotated[Path, typer.Option("--dir", help="Directory of the CA.")] = Path("certs"),
    hosts: Annotated[
        list[str] | None,
        typer.Option(
            "--host",
            help="A name or address others connect to this role by (besides localhost and "
            "127.0.0.1; repeatable).",
        ),
    ] = None,
    days: DaysOpt = None,
) -> None:
    """Issue ROLE's certificate and key (0600), signed by the CA of --dir."""
    from swarm.security import certs

    try:
        files = certs.issue(
            directory, role, hosts=hosts or (), days=certs.ROLE_DAYS if days is None else days
        )
    except ValueError as exc:
        raise fail(str(exc)) from None
    out_console.print(str(files.cert), highlight=False, soft_wrap=True)
    out_console.print(str(files.key), highlight=False, soft_wrap=True)
