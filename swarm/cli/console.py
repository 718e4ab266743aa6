"""The two consoles every command prints on, the error exit and the progress bar
(docs/architecture.md, "Layers": stdout carries the result, stderr the rest)."""

from __future__ import annotations

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

err_console = Console(stderr=True)
out_console = Console()


def fail(message: str, code: int = 2) -> typer.Exit:
    """Print ``error: MESSAGE`` on stderr; the exit to raise (2: bad input, 1: I/O)."""
    # soft_wrap: an error names a path or a field; the terminal may wrap it, rich must not
    # break it with newlines of its own (a path cut in two cannot be pasted back).
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


def progress_bar() -> Progress:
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
