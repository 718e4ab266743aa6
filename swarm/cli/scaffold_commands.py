"""``swarm controller new NAME``: a new controller plugin package in one command
(agents/scaffold.py, docs/controllers.md "A new controller in one command")."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from swarm.cli.console import err_console, fail, out_console

controller_app = typer.Typer(
    help="Start your own controller: a plugin package to install (docs/controllers.md).",
    no_args_is_help=True,
)


@controller_app.command("new")
def new(
    name: Annotated[str, typer.Argument(help="The controller's name, e.g. my-pd.")],
    directory: Annotated[
        Path | None,
        typer.Option(
            "--dir",
            help="Where to write the package (default: ./NAME); must not exist or be empty.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Write a minimal installable plugin package: pyproject with the entry point, the
    controller and its parameters, a test that flies it on paper-straight, a README."""
    from agents.scaffold import ScaffoldError, package_name, write_scaffold

    target = directory if directory is not None else Path(name)
    try:
        written = write_scaffold(name, target)
    except ScaffoldError as exc:
        raise fail(str(exc)) from None
    except OSError as exc:
        raise fail(f"cannot write {target}: {exc}", code=1) from None
    for path in written:
        out_console.print(str(path), highlight=False, soft_wrap=True)
    err_console.print(
        f"next: pip install -e {target} && swarm controllers && "
        f"swarm sim paper-straight --controller {name}   (the law: "
        f"{target / 'src' / package_name(name) / '__init__.py'})",
        highlight=False,
        soft_wrap=True,
    )
