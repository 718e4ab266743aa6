"""The offline commands, from a recording alone (docs/architecture.md, "Offline analysis"):
plot, analyze, compare, export, and ``log info`` / ``log recover`` for damaged files."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import msgspec
import typer
from rich.table import Table

from swarm.cli.console import fail, out_console
from swarm.cli.options import JsonOpt, RecordingArg
from swarm.cli.printers import print_recording_warnings
from swarm.core import config as cfg
from swarm.results import strict_json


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
        raise fail(f"{escape(str(recording))}: no such file")
    out_dir = out if out is not None else recording.with_name(f"{recording.stem}-plots")
    try:
        files = plot_recording(recording, out_dir)
    except OSError as exc:
        raise fail(escape(f"{recording} -> {out_dir}: {exc}"), code=1) from None
    except (McapError, ValueError, cfg.ScenarioError) as exc:
        reason = str(exc) or type(exc).__name__
        raise fail(escape(f"{recording}: not a readable swarm recording: {reason}")) from None
    for path in files:
        sys.stdout.write(f"{path}\n")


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
        raise fail(escape(str(exc))) from None
    print_recording_warnings(result.report.warnings)
    if as_json:
        sys.stdout.write(strict_json.dumps(result.report) + "\n")
        return
    for table in report_tables(result.report):
        out_console.print(table)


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
        raise fail("compare: give at least two recordings")
    try:
        analyses, report = compare_recordings(recordings)
    except AnalysisError as exc:
        raise fail(escape(str(exc))) from None
    labels = [entry.label for entry in report.recordings]
    for entry in report.recordings:
        print_recording_warnings(entry.warnings, prefix=f"{entry.label}: ")
    plot: str | None = None
    if out is not None:
        try:
            plot = str(plot_comparison(analyses, labels, out / "compare.png"))
        except OSError as exc:
            raise fail(escape(f"cannot write {out}: {exc}"), code=1) from None
    if as_json:
        sys.stdout.write(strict_json.dumps(msgspec.structs.replace(report, plot=plot)) + "\n")
        return
    out_console.print(comparison_table(analyses, labels))
    if plot:
        out_console.print(f"plot: {escape(plot)}", highlight=False)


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
        raise fail(escape(str(exc))) from None
    except OSError as exc:
        raise fail(escape(f"cannot write {out_dir}: {exc}"), code=1) from None
    print_recording_warnings(result.warnings)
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
        raise fail(f"{escape(str(recording))}: no such file")
    try:
        result = scan(recording, verify=not quick, linear=linear)
    except NotMcapError as exc:
        raise fail(escape(str(exc))) from None
    except OSError as exc:
        raise fail(escape(f"cannot read {recording}: {exc}"), code=1) from None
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
        raise fail(f"{escape(str(source))}: no such file")
    try:
        result = recover(source, output)
    except ValueError as exc:  # not MCAP, or OUTPUT is SOURCE
        raise fail(escape(str(exc))) from None
    except OSError as exc:
        raise fail(escape(f"{source} -> {output}: {exc}"), code=1) from None
    sys.stdout.write(json.dumps(recover_dict(result)) + "\n" if as_json else format_recover(result))
