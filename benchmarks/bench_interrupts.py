"""Interrupts at random moments: SIGINT or SIGTERM to a real ``swarm run``, startup included.

Issue 13's number: "signals at 20 random moments (lockstep and realtime, startup included): 20 of
20 stop within 5 s with a readable MCAP and no traceback". Each trial starts ``python -m cli run
paper-8`` as its own process (world, recorder and eight agent processes over zenoh on loopback),
waits a random delay drawn uniformly from ``[0, --max-delay-s]`` (the default, 8 s, covers the
start - imports, the numba cache, the processes coming up - and the first seconds of flight), sends
SIGINT or SIGTERM (alternately) to the launcher's PID only, and measures:

- ``stop_s``: from the signal to the launcher's exit (the bound: 5 s, the launcher's own stop
  budget, docs/architecture.md "Supervision");
- ``exit_code``: 130 (the CLI's code for an interrupted run, whichever of the two signals);
- ``traceback``: whether "Traceback" appears in the launcher's output;
- ``readable`` and ``run_end``: the MCAP read back with
  :func:`swarm.recording.reader.read_recording` and its ``run_end`` status ("interrupted");
- ``left``: processes of the run still alive after the launcher's exit (found by the run id in
  their command lines; SIGKILLed by PID, and counted as a failure).

Trials alternate lockstep and realtime. ``python -m benchmarks.bench_interrupts`` runs 20 and
prints each trial and the count that met every bound; it is not in ``python -m benchmarks``'s
plan (minutes of real runs), like the recorder's crash trials (benchmarks/bench_recorder_kill.py).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from swarm.recording.reader import read_recording

STOP_BOUND_S = 5.0
"""Issue 13: every interrupted run stops within 5 s."""

INTERRUPTED_EXIT_CODE = 130


@dataclass(frozen=True)
class Trial:
    """One interrupted run and what it left."""

    index: int
    time_mode: str
    signal_name: str
    delay_s: float
    stop_s: float
    exit_code: int
    traceback: bool
    readable: bool
    run_end: str | None
    left: int

    @property
    def ok(self) -> bool:
        return (
            self.stop_s <= STOP_BOUND_S
            and self.exit_code == INTERRUPTED_EXIT_CODE
            and not self.traceback
            and self.readable
            and self.run_end == "interrupted"
            and self.left == 0
        )


def pids_of_run(run_id: str) -> list[int]:
    """PIDs whose command line carries this run's id (the processes the launcher started)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if run_id.encode() in cmdline:
            pids.append(int(entry.name))
    return pids


def _run_end(mcap: Path) -> tuple[bool, str | None]:
    try:
        recording = read_recording(mcap)
    except Exception:  # any failure to read is what this trial measures
        return False, None
    run_end = recording.metadata.get("run_end", {})
    return True, run_end.get("status")


def trial(index: int, time_mode: str, sig: signal.Signals, delay_s: float, work: Path) -> Trial:
    """One run of paper-8 interrupted ``delay_s`` after it was started."""
    out = work / f"trial{index}.mcap"
    run_id = f"intr{os.getpid()}t{index}"
    argv = [sys.executable, "-m", "cli", "run", "paper-8", "--steps", "100000", "-o", str(out)]
    argv += ["--run-id", run_id, "--time", time_mode, "--force"]
    launcher = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        time.sleep(delay_s)
        launcher.send_signal(sig)
        sent = time.monotonic()
        try:
            output, _ = launcher.communicate(timeout=60.0)
        except subprocess.TimeoutExpired:
            launcher.kill()
            output, _ = launcher.communicate()
        stop_s = time.monotonic() - sent
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
    left = [pid for pid in pids_of_run(run_id) if pid != launcher.pid]
    for pid in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    readable, run_end = _run_end(out)
    return Trial(
        index=index,
        time_mode=time_mode,
        signal_name=sig.name,
        delay_s=round(delay_s, 3),
        stop_s=round(stop_s, 3),
        exit_code=launcher.returncode,
        traceback=b"Traceback" in output,
        readable=readable,
        run_end=run_end,
        left=len(left),
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--max-delay-s", type=float, default=8.0)
    parser.add_argument("--seed", type=int, default=0, help="of the delays")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rng = random.Random(args.seed)
    signals = (signal.SIGINT, signal.SIGTERM)
    modes = ("lockstep", "realtime")
    trials = []
    with tempfile.TemporaryDirectory(prefix="bench-interrupts-") as tmp:
        for i in range(args.trials):
            delay_s = rng.uniform(0.0, args.max_delay_s)
            t = trial(i, modes[i % 2], signals[(i // 2) % 2], delay_s, Path(tmp))
            trials.append(t)
            if not args.json:
                print(
                    f"trial {i:2d} {t.time_mode:8s} {t.signal_name:7s} at {t.delay_s:5.2f} s:"
                    f" stopped in {t.stop_s:5.2f} s, exit {t.exit_code}, run_end {t.run_end},"
                    f" traceback {t.traceback}, left {t.left} -> {'ok' if t.ok else 'FAILED'}",
                    flush=True,
                )
    passed = sum(t.ok for t in trials)
    slowest = max((t.stop_s for t in trials), default=0.0)
    load = os.getloadavg()[0]
    if args.json:
        out = {
            "benchmark": "interrupts",
            "trials": [asdict(t) | {"ok": t.ok} for t in trials],
            "passed": passed,
            "slowest_stop_s": slowest,
            "load_average_1min": load,
        }
        print(json.dumps(out, indent=2))
    else:
        print(
            f"{passed} of {len(trials)} stopped within {STOP_BOUND_S:.0f} s with exit"
            f" {INTERRUPTED_EXIT_CODE}, a readable MCAP ending 'interrupted', no traceback and no"
            f" process left; slowest stop {slowest:.2f} s (load average {load:.1f})"
        )


if __name__ == "__main__":
    main()
