"""``swarm sweep --cluster`` on real Dask processes on loopback (docs/sweeps.md).

A scheduler and two workers (``dask scheduler`` / ``dask worker --no-nanny``, ports the kernel
picks) are started by the test; one worker is killed (SIGKILL) while it runs a run, right after
the first record arrives, and the sweep still completes with every run's record and recording
exactly once. ``--cluster local:K`` starts and stops its own LocalCluster, also when the sweep
is interrupted. Every process started here is stopped by its PID.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import scenario as built_in_scenario
from helpers.processes import stop_process
from typer.testing import CliRunner

from cli import app
from swarm.run import cluster as cl
from swarm.run import sweep as sw

runner = CliRunner()
SOURCE = "paper-straight"
REPO = Path(__file__).resolve().parents[2]
START_WAIT_S = 120.0
"""Upper bound on a process's start on a loaded machine (a bound, not an assertion)."""


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    env = os.environ | {"PYTHONPATH": path}  # the workers import swarm from this repository
    with open(log, "wb") as stream:
        return subprocess.Popen(
            [sys.executable, "-m", *args], cwd=REPO, env=env, stdout=stream, stderr=stream
        )


@pytest.fixture
def scheduler_and_workers(tmp_path: Path) -> Iterator[tuple[str, list[subprocess.Popen[bytes]]]]:
    """A scheduler on 127.0.0.1 (port 0) and two single-thread workers without a nanny (so the
    worker PIDs are the processes started here); its address and the workers."""
    info = tmp_path / "scheduler.json"
    started: list[subprocess.Popen[bytes]] = []
    try:
        started.append(
            _spawn(
                [
                    "distributed.cli.dask_scheduler",
                    *("--host", "127.0.0.1", "--port", "0", "--no-dashboard"),
                    # its HTTP routes (health, metrics) too: not on the default port 8787
                    *("--dashboard-address", "127.0.0.1:0"),
                    *("--scheduler-file", str(info)),
                ],
                tmp_path / "scheduler.log",
            )
        )
        deadline = time.monotonic() + START_WAIT_S
        while not info.is_file() and started[0].poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert info.is_file(), (tmp_path / "scheduler.log").read_text()
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(2):
            started.append(
                _spawn(
                    [
                        "distributed.cli.dask_worker",
                        address,
                        *("--nthreads", "1", "--no-nanny", "--no-dashboard"),
                        *("--host", "127.0.0.1", "--name", f"worker-{i}"),
                    ],
                    tmp_path / f"worker-{i}.log",
                )
            )
        yield address, started[1:]
    finally:
        for process in reversed(started):
            stop_process(process)


def _plan(out: Path) -> sw.SweepPlan:
    axes = sw.parse_grid(["dropout=0,0.1,0.2"])
    base = built_in_scenario(SOURCE, steps=30)
    return sw.plan_sweep(base, axes, seeds=2, out_dir=out, source=SOURCE)


def _each_once(plan: sw.SweepPlan) -> None:
    """Every planned run: one ok record, one recording, and nothing else in runs/."""
    names = sorted(s.name for s in plan.runs)
    files = sorted(p.name for p in plan.runs_dir.iterdir())
    assert files == sorted([*(f"{n}.json" for n in names), *(f"{n}.mcap" for n in names)])
    for spec in plan.runs:
        assert json.loads(spec.record.read_text())["status"] == "ok"


def test_a_killed_worker_loses_only_its_running_runs(
    tmp_path: Path, scheduler_and_workers: tuple[str, list[subprocess.Popen[bytes]]]
) -> None:
    address, workers = scheduler_and_workers
    plan = _plan(tmp_path / "sweep")
    assert len(plan.runs) == 6
    killed: dict[str, Any] = {}
    arrived: list[str] = []

    with cl.dask_executor(cl.parse_cluster(address)) as executor:
        client = executor.client
        client.wait_for_workers(2, timeout=START_WAIT_S)
        pid_of: dict[str, int] = client.run(os.getpid)  # worker address -> its PID
        assert sorted(pid_of.values()) == sorted(w.pid for w in workers)

        def on_record(record: dict[str, Any]) -> None:
            arrived.append(record["name"])
            if killed:
                return
            # The first result: kill a worker that is running a run (SIGKILL: it is lost,
            # not shut down), by the PID this test started.
            for worker, keys in client.processing().items():
                if keys:
                    os.kill(pid_of[worker], signal.SIGKILL)
                    killed.update(worker=worker, keys=list(keys), pid=pid_of[worker])
                    return
            raise AssertionError("no worker was running a run after the first result")

        outcome = sw.run_sweep(plan, executor=executor, on_record=on_record)

    assert killed, "no worker was killed"
    victim = next(w for w in workers if w.pid == killed["pid"])
    assert victim.wait(30) == -signal.SIGKILL
    assert (outcome.skipped, outcome.failed) == (0, 0)
    assert sorted(arrived) == sorted(s.name for s in plan.runs)  # each run's record once
    lost = [n for n in (s.name for s in plan.runs) if any(n in k for k in killed["keys"])]
    assert lost, killed  # the killed worker was running a run; it was run again, elsewhere
    _each_once(plan)

    # The CLI, on the same scheduler (one worker left): a deleted record is run again, once.
    plan.runs[0].record.unlink()
    args = ["sweep", SOURCE, "--grid", "dropout=0,0.1,0.2", "--seeds", "2", "--steps", "30"]
    result = runner.invoke(app, [*args, "--out", str(plan.out_dir), "--cluster", address, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert (report["runs"], report["skipped"], report["failed"]) == (6, 5, 0)
    rows = json.loads((plan.out_dir / "summary.json").read_text())
    assert sorted(r["run"] for r in rows) == sorted(s.name for s in plan.runs)
    _each_once(plan)


def _children() -> set[int]:
    """This process's descendants, but for multiprocessing's resource tracker (started by the
    first spawned process of any pool, ``--jobs`` too; it lives as long as this process)."""
    return {
        p.pid
        for p in psutil.Process().children(recursive=True)
        if "multiprocessing.resource_tracker" not in " ".join(p.cmdline())
    }


def test_a_local_cluster_is_stopped_when_interrupted_and_when_done(tmp_path: Path) -> None:
    plan = _plan(tmp_path / "sweep")
    before = _children()

    def interrupt(_record: dict[str, Any]) -> None:
        raise KeyboardInterrupt

    with (
        pytest.raises(KeyboardInterrupt),
        cl.dask_executor(cl.parse_cluster("local:2")) as executor,
    ):
        sw.run_sweep(plan, executor=executor, on_record=interrupt)
    assert _children() <= before  # the LocalCluster's workers are gone
    kept = [s for s in plan.runs if sw.load_record(s) is not None]
    assert kept  # the first run's record is kept for the resume

    args = ["sweep", SOURCE, "--grid", "dropout=0,0.1,0.2", "--seeds", "2", "--steps", "30"]
    result = runner.invoke(
        app, [*args, "--out", str(plan.out_dir), "--cluster", "local:2", "--json"]
    )
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert (report["runs"], report["failed"]) == (6, 0)
    assert report["skipped"] >= len(kept)
    assert _children() <= before
    _each_once(plan)
    rows = json.loads((plan.out_dir / "summary.json").read_text())
    assert sorted(r["run"] for r in rows) == sorted(s.name for s in plan.runs)


def test_an_unreachable_scheduler_is_exit_1_and_loses_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import socket

    with socket.socket() as probe:  # a port the kernel picked, then closed: nobody listens
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    monkeypatch.setattr(cl, "CONNECT_TIMEOUT_S", 2.0)
    out = tmp_path / "sweep"
    args = ["sweep", SOURCE, "--grid", "dropout=0,0.1", "--steps", "5", "--out", str(out)]
    result = runner.invoke(app, [*args, "--cluster", f"tcp://127.0.0.1:{port}"])
    assert result.exit_code == 1, result.output
    assert "no Dask scheduler answered" in " ".join(result.output.split())
    assert not (out / "runs").exists()


def _interrupt_sweep(out: Path, sig: signal.Signals, log: Path) -> dict[str, Any]:
    """``swarm sweep --cluster local:2 --json`` as a process of its own; once it has recorded a
    run of this command (a record newer than the ones there before), ``sig`` to its PID only.
    Its exit code, stdout's JSON, stderr, and every process it had started (seen while it ran)."""
    args = ["cli", "sweep", SOURCE, "--grid", "dropout=0,0.1", "--seeds", "6", "--steps", "100"]
    before = {p.name for p in (out / "runs").glob("*.json")}
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    with open(log, "wb") as stderr:
        sweep = subprocess.Popen(
            [sys.executable, "-m", *args, "--cluster", "local:2", "--out", str(out), "--json"],
            cwd=REPO,
            env=os.environ | {"PYTHONPATH": path},
            stdout=subprocess.PIPE,
            stderr=stderr,
        )
    try:
        started: dict[int, psutil.Process] = {}
        deadline = time.monotonic() + START_WAIT_S
        while sweep.poll() is None and time.monotonic() < deadline:
            for child in psutil.Process(sweep.pid).children(recursive=True):
                started.setdefault(child.pid, child)
            if {p.name for p in (out / "runs").glob("*.json")} - before:
                break
            time.sleep(0.05)
        assert sweep.poll() is None, "the sweep ended before it was interrupted"
        assert len(started) >= 2, started  # the two workers (and nothing else needed)
        sweep.send_signal(sig)
        if sig == signal.SIGINT:  # as a terminal's Ctrl-C: to every process of the group
            for child in started.values():
                with contextlib.suppress(psutil.NoSuchProcess):
                    child.send_signal(sig)
        stdout, _ = sweep.communicate(timeout=START_WAIT_S)
    finally:
        stop_process(sweep)
    return {
        "code": sweep.returncode,
        "report": json.loads(stdout),
        "stderr": log.read_text(),
        "started": list(started.values()),
    }


def test_sigterm_and_sigint_stop_a_local_cluster_sweep_cleanly(tmp_path: Path) -> None:
    """SIGTERM to a ``--cluster local:2`` sweep while its workers run, then SIGINT to the same
    command given again (it resumes), to it and its workers as a terminal's Ctrl-C would: each
    time exit 130, no traceback, every process it started gone, and what was done reported
    (the finished runs kept, the resume skips them)."""
    out = tmp_path / "sweep"
    done = 0
    for sig in (signal.SIGTERM, signal.SIGINT):
        stopped = _interrupt_sweep(out, sig, tmp_path / f"{sig.name}.log")
        assert stopped["code"] == 130, stopped["stderr"]
        assert "Traceback" not in stopped["stderr"], stopped["stderr"]
        assert "ERROR" not in stopped["stderr"], stopped["stderr"]
        assert not [p for p in stopped["started"] if p.is_running()]
        report = stopped["report"]
        assert report["interrupted"] == sig.name
        assert (report["runs"], report["failed"]) == (12, 0)
        assert done < report["done"] < 12  # a run more than before, and some left
        assert report["left"] == 12 - report["done"]
        assert f"interrupted ({sig.name}): {report['done']} of 12 runs done" in " ".join(
            stopped["stderr"].split()
        )
        kept = [p for p in (out / "runs").iterdir() if p.suffix in (".json", ".mcap")]
        assert len(kept) == 2 * report["done"]  # a record and a recording each
        assert not list((out / "runs").glob(".*.part")), list((out / "runs").iterdir())
        done = report["done"]
