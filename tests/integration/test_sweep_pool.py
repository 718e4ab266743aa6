"""``swarm sweep --jobs J``'s worker processes end with the sweep, however it ends: a SIGKILL
of the sweep, which no handler of it can see, leaves no worker behind (each asks the kernel
for a SIGTERM when its parent dies, swarm/run/parent_death.py). Every process started here is
stopped by its PID."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
from helpers.processes import stop_process

REPO = Path(__file__).resolve().parents[2]
START_WAIT_S = 120.0
"""Upper bound on the workers' start on a loaded machine (a bound, not an assertion)."""
END_WAIT_S = 30.0
"""Upper bound on a worker's end once its parent is gone (it ends at once: SIGTERM)."""


def _workers(sweep: psutil.Process) -> list[psutil.Process]:
    """The pool's workers: the children running multiprocessing's spawn entry point (not its
    resource tracker)."""
    found = []
    for child in sweep.children():
        with contextlib.suppress(psutil.Error):
            if any("spawn_main" in part for part in child.cmdline()):
                found.append(child)
    return found


def test_a_sigkilled_sweep_leaves_no_worker(tmp_path: Path) -> None:
    args = ["sweep", "paper-straight", "--grid", "dropout=0,0.1", "--steps", "3000"]
    path = os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])
    with open(tmp_path / "sweep.log", "wb") as log:
        sweep = subprocess.Popen(
            [sys.executable, "-m", "cli", *args, "--jobs", "2", "--out", str(tmp_path / "s")],
            cwd=REPO,
            env=os.environ | {"PYTHONPATH": path},
            stdout=log,
            stderr=log,
        )
    workers: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + START_WAIT_S
        while len(workers) < 2 and sweep.poll() is None and time.monotonic() < deadline:
            workers = _workers(psutil.Process(sweep.pid))
            time.sleep(0.1)
        assert len(workers) == 2, (tmp_path / "sweep.log").read_text()[-2000:]
        sweep.send_signal(signal.SIGKILL)  # that PID only
        sweep.wait(timeout=10.0)
        gone, alive = psutil.wait_procs(workers, timeout=END_WAIT_S)
        assert not alive, alive
        assert len(gone) == 2
    finally:
        stop_process(sweep)
        for worker in workers:
            with contextlib.suppress(psutil.Error):
                if worker.is_running():
                    worker.kill()  # a worker left by a failed assertion, by its PID
