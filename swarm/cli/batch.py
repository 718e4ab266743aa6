"""Many runs from one command: sweep (a grid of settings x seeds, resumable;
swarm/run/sweep.py) and reproduce (the paper's section IV and its report;
swarm/present/reproduce.py, docs/reproduce/)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from swarm.cli.console import err_console, fail, out_console, progress_bar
from swarm.cli.interrupts import INTERRUPTED_EXIT_CODE, interrupts_raise
from swarm.cli.options import (
    AgentsOpt,
    BurstOpt,
    ControllerOpt,
    DropoutOpt,
    FaultOpt,
    JitterOpt,
    JsonOpt,
    KillOpt,
    LatencyOpt,
    PresetOpt,
    RestartOpt,
    ScenarioArg,
    SetOpt,
    StepsOpt,
    fault_options,
)
from swarm.cli.scenario_input import resolve_scenario
from swarm.core import config as cfg

if TYPE_CHECKING:
    from swarm.run.sweep import RunExecutor, SweepOutcome, SweepPlan

_SWEEP_COLUMNS = (
    ("formation_rms_m", "RMS m", "{:.3f}"),
    ("formation_rms_last5_m", "last5 m", "{:.3f}"),
    ("iae_m_s", "IAE m s", "{:.1f}"),
    ("control_tv", "TV", "{:.0f}"),
    ("settling_time_s", "settle s", "{:.1f}"),
)


def _print_sweep_table(rows: list[dict[str, Any]], axes: Any, title: str) -> None:
    """The mean of every grid point over its seeds, one row each."""
    from swarm.run.sweep import point_means

    means = point_means(rows, axes, [metric for metric, _, _ in _SWEEP_COLUMNS])
    table = Table(
        title=title,
        box=None,
        header_style="bold underline",
        caption="RMS: formation error RMS (m), over the whole run and the last 5 s; IAE (m s); "
        "TV: control total variation (m/s^2); settle: mean of the seeds that settled (s)",
    )
    keys = [k for k in means[0] if k not in {m for m, _, _ in _SWEEP_COLUMNS}] if means else []
    for key in keys:
        table.add_column(key, style="bold", no_wrap=True)
    for _, header, _ in _SWEEP_COLUMNS:
        table.add_column(header, justify="right", no_wrap=True)
    for entry in means:
        cells = [str(entry[k]) for k in keys]
        cells += ["-" if entry[m] is None else fmt.format(entry[m]) for m, _, fmt in _SWEEP_COLUMNS]
        table.add_row(*cells)
    out_console.print(table)


def _run_with_progress(plan: SweepPlan, executor: RunExecutor, *, name: str) -> SweepOutcome:
    """Run the sweep with its progress bar; a failed run is printed as it arrives. A
    KeyboardInterrupt (Ctrl-C, SIGTERM: swarm/cli/interrupts.py) goes up once the executor has
    stopped its runs."""
    from swarm.run.sweep import run_sweep

    with progress_bar() as bar:
        task = bar.add_task(f"sweep {name}", total=len(plan.runs))

        def on_record(record: dict[str, Any]) -> None:
            bar.advance(task)
            if record["status"] == "failed":
                err_console.print(
                    f"[red]failed[/] {record['name']}: {record['error']}", highlight=False
                )

        return run_sweep(
            plan,
            executor=executor,
            on_start=lambda skipped, _total: bar.update(task, completed=skipped),
            on_record=on_record,
        )


def _report_interrupted(plan: SweepPlan, signal_name: str, *, as_json: bool) -> None:
    """What an interrupted sweep did, from the records on disk: runs done, failed, left (the
    same command continues with those left)."""
    from swarm.run.sweep import load_record, stored_record

    done = sum(1 for spec in plan.runs if load_record(spec) is not None)
    failed = sum(
        1
        for spec in plan.runs
        if (record := stored_record(spec)) is not None and record.get("status") == "failed"
    )
    left = len(plan.runs) - done
    if as_json:
        report = {
            "runs": len(plan.runs),
            "done": done,
            "failed": failed,
            "left": left,
            "out": str(plan.out_dir),
            "interrupted": signal_name,
        }
        sys.stdout.write(json.dumps(report) + "\n")
    err_console.print(
        f"interrupted ({signal_name}): {done} of {len(plan.runs)} runs done, {failed} failed, "
        f"{left} left; the finished runs are kept in {plan.runs_dir}; run the same command "
        "again to continue",
        highlight=False,
        soft_wrap=True,
    )


def sweep(
    scenario: ScenarioArg = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            "--grid",
            metavar="NAME=V1,V2,...",
            help="A swept parameter (repeatable; the runs are every combination): a dotted "
            "scenario path (faults.vision.loss_p, controller.dmpc.ants) or controller, dropout, "
            "burst, latency, jitter (as the options of the same names). Values in TOML.",
        ),
    ] = None,
    seeds: Annotated[
        int, typer.Option("--seeds", help="Seeds per grid point: scenario seed + 0..K-1.")
    ] = 1,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", help="Runs in parallel. Default: the number of CPUs."),
    ] = None,
    cluster: Annotated[
        str | None,
        typer.Option(
            "--cluster",
            metavar="ADDRESS",
            help="Run on a Dask cluster instead of local processes: a scheduler's address "
            "(tcp://host:port; the sweep directory on a filesystem every worker shares) or "
            "local:K (a LocalCluster of K workers). Needs pip install 'uav-swarm-sil[cluster]'.",
        ),
    ] = None,
    out: Annotated[
        Path,
        typer.Option(
            "--out", "-o", help="Sweep directory (runs/, summary.csv, plots/); reused to resume."
        ),
    ] = Path("runs/sweep"),
    controller: ControllerOpt = None,
    steps: StepsOpt = None,
    agents: AgentsOpt = None,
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
) -> None:
    """Run a grid of settings x seeds (in-process lockstep runs in parallel, here or on a Dask
    cluster), resumably; write summary.csv/json and plots."""
    import contextlib
    import os

    from rich.markup import escape

    from swarm.present.sweep_plots import make_plots
    from swarm.run import cluster as cl
    from swarm.run import sweep as sw

    try:
        axes = sw.parse_grid(grid or [])
        address = None if cluster is None else cl.parse_cluster(cluster)
        if address is not None:
            cl.require_dask()
    except (sw.SweepError, cl.ClusterError) as exc:
        raise fail(escape(str(exc))) from None
    if address is not None and jobs is not None:
        raise fail("--jobs and --cluster: the cluster's workers run the runs; give one of them")
    if controller is not None and any(a.name == "controller" for a in axes):
        raise fail("--controller: the controller is also swept (--grid controller=...)")
    base = resolve_scenario(
        scenario,
        controller=controller,
        seed=None,
        steps=steps,
        agents=agents,
        presets=preset,
        sets=set_,
    )
    source = scenario or cfg.DEFAULT_SCENARIO
    faults = fault_options(dropout, burst, latency, jitter, kill, restart, fault)
    try:
        plan = sw.plan_sweep(base, axes, seeds=seeds, out_dir=out, source=source, faults=faults)
    except (sw.SweepError, cfg.ScenarioError) as exc:
        raise fail(escape(str(exc))) from None
    workers = jobs if jobs is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise fail(f"--jobs: must be >= 1, got {workers}")
    try:
        sw.write_json_atomic(out / "sweep.json", sw.describe(plan))
    except OSError as exc:
        raise fail(f"cannot write {out}: {exc}", code=1) from None

    # Ctrl-C and SIGTERM alike: the queued runs cancelled, every process started here stopped,
    # what was done printed, exit 130 (swarm/cli/interrupts.py, docs/sweeps.md).
    with interrupts_raise() as interrupts:
        try:
            with contextlib.ExitStack() as stack:  # a cluster started here is closed at the end
                executor: sw.RunExecutor = sw.LocalPool(workers)
                if address is not None:
                    try:
                        # a LocalCluster's start is not cut in the middle (a remote
                        # scheduler's connection may be: nothing of ours to leave behind)
                        hold = address.local_workers is not None
                        with interrupts.deferred() if hold else contextlib.nullcontext():
                            dask_executor = stack.enter_context(cl.dask_executor(address))
                    except cl.ClusterUnreachableError as exc:
                        raise fail(escape(str(exc)), code=1) from None
                    executor = dask_executor
                outcome = _run_with_progress(plan, executor, name=base.name)
                if address is not None:
                    dask_executor.close_in_background()  # while the summary and plots are written
                rows = [sw.summary_row(r, axes) for r in outcome.records]
                csv_path, json_path = sw.write_summary(out, rows)
                plots = make_plots(rows, axes, out, scenario=base.name)
        except KeyboardInterrupt:
            _report_interrupted(plan, interrupts.name, as_json=as_json)
            raise typer.Exit(INTERRUPTED_EXIT_CODE) from None
    if as_json:
        report = {
            "runs": len(plan.runs),
            "skipped": outcome.skipped,
            "failed": outcome.failed,
            "out": str(out),
            "summary_csv": str(csv_path),
            "summary_json": str(json_path),
            "plots": [str(p) for p in plots],
        }
        sys.stdout.write(json.dumps(report) + "\n")
    else:
        title = f"{base.name}: mean over {len(plan.seeds)} seed(s) per grid point"
        _print_sweep_table(rows, axes, title)
        out_console.print(
            f"{len(plan.runs)} runs ({outcome.skipped} skipped, {outcome.failed} failed); "
            f"{csv_path}, {json_path}, {len(plots)} plots in {out / 'plots'}",
            highlight=False,
        )
    if outcome.failed:
        raise typer.Exit(1)


def reproduce(
    what: Annotated[
        str,
        typer.Argument(
            help="What to reproduce: paper (section IV) or sensitivity (paper-8's input "
            "limits x reference speed, docs/reproduce/sensitivity.md)."
        ),
    ] = "paper",
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Directory for runs/, figures/ and report.md.")
    ] = Path("runs/reproduce"),
    steps: StepsOpt = None,
    seeds: Annotated[
        int, typer.Option("--seeds", help="Seeds per run (paper): 0..K-1, at least 5 for claims.")
    ] = 5,
    jobs: Annotated[
        int | None,
        typer.Option("--jobs", "-j", help="Runs in parallel. Default: the number of CPUs."),
    ] = None,
    run_figures: Annotated[
        bool,
        typer.Option(
            "--run-figures/--no-run-figures",
            help="Also plot every run of the first seed (six figures each, figures/<run>/).",
        ),
    ] = False,
) -> None:
    """Run the paper's section IV over seeds (gain cases, straight, turn, 8 UAVs; Algorithm I
    as printed (eq. 31) and with eq. 25, Algorithm II, the QP), in parallel, and write
    report.md with every claim checked over the seeds, Fig. 4 and the I-vs-II overlays."""
    import os
    import time

    from rich.markup import escape

    if what not in ("paper", "sensitivity"):
        raise fail(f"reproduce: 'paper' or 'sensitivity', got {what!r}")
    if steps is not None and steps < 1:
        raise fail(f"--steps: must be >= 1, got {steps}")
    if seeds < 1:
        raise fail(f"--seeds: must be >= 1, got {seeds}")
    workers = jobs if jobs is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise fail(f"--jobs: must be >= 1, got {workers}")
    started = time.perf_counter()
    with progress_bar() as bar:
        task = bar.add_task(f"reproduce {what}", total=None)

        def progress(label: str, done: int, total: int) -> None:
            bar.update(task, completed=done, total=total, description=escape(label))

        try:
            if what == "sensitivity":
                from swarm.present.sensitivity import run_sensitivity

                report = run_sensitivity(out, steps=steps, jobs=workers, progress=progress)
            else:
                from swarm.present.reproduce import run_all, write_report

                outcomes = run_all(out, steps=steps, seeds=seeds, jobs=workers, progress=progress)
                if run_figures:
                    from swarm.present.plots import plot_recording

                    first = min(o.seed for o in outcomes)
                    for o in outcomes:
                        if o.seed == first:
                            plot_recording(o.mcap, out / "figures" / o.run.stem)
                report = write_report(
                    outcomes, out, wall_time_s=time.perf_counter() - started, jobs=workers
                )
        except KeyboardInterrupt:
            err_console.print(
                f"interrupted: finished runs are kept in {out / 'runs'}; run the same command "
                "again to continue"
            )
            raise typer.Exit(130) from None
        except RuntimeError as exc:
            raise fail(escape(str(exc)), code=1) from None
    err_console.print(f"report: {report} ({time.perf_counter() - started:.0f} s)", highlight=False)
    sys.stdout.write(f"{report}\n")
