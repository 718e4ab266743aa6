"""What one undecodable payload costs a receiver's own Python: the world's admission of a
command and the recorder's of anything, in one process, without zenoh (issue 13;
docs/admission.md, "Floods").

Distinct random payloads of 8-120 bytes (``random.Random(0)``) on agent 2's command key, the
flood ``bench_flood --kinds random`` sends, handed to ``WorldNode._on_command`` and
``Recorder.on_message`` on the in-memory bus; the first 10 (the rejections that are reported)
are not counted. Two measures:

- time per payload (default): the best of ``--reps`` passes over ``--payloads`` payloads. It
  moves with the machine (on a shared host, by a factor of two between runs minutes apart).
- ``--callgrind``: instructions per payload, counted by valgrind's callgrind (the difference
  between a probe that handles ``--payloads`` payloads and one that handles none, over the
  same pool, ``PYTHONHASHSEED=0``), which the machine's load does not move (two runs of one
  tree: the recorder's within 0.1 %, the world's 13-15 % apart). Needs valgrind; one to two
  minutes per probe.

``--reference TREE`` measures a checkout of other code beside this one (the probe is this file,
run with ``TREE`` first on the import path: it imports only the project's world, recorder and
bus, which every tree has).

``python -m benchmarks.bench_ingress [--callgrind] [--reference TREE] [--json]``
"""

from __future__ import annotations

import argparse
import io
import json
import logging
import os
import random
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

RECEIVERS = ("world", "recorder")
WARM = 10
"""Payloads handled before the count: the first rejection of a key and reason is reported (an
event, a log line), the rest only counted."""
THIS_TREE = Path(__file__).resolve().parent.parent


def _receiver(who: str) -> Any:
    """The handler of ``who``: ``(key, payload) -> ...``, on an in-memory bus."""
    from swarm.core import config as cfg
    from swarm.transport.bus import InMemoryBus

    if who == "world":
        from world.node import WorldNode

        scenario = cfg.apply_overrides(
            cfg.load_scenario("paper-straight"), source="bench", steps=60, controller="none"
        )
        world = WorldNode(InMemoryBus(), run_id="ingress", scenario=scenario)
        return world._on_command
    from swarm.recording.writer import Recorder

    recorder = Recorder(
        io.BytesIO(),
        run_id="ingress",
        config_json=b"{}",
        metadata={},
        log_time_ns=time.time_ns,
        sim_step_ns=100_000_000,
    )
    return recorder.on_message


def _payloads(n: int) -> list[bytes]:
    rng = random.Random(0)
    return [rng.randbytes(rng.randint(8, 120)) for _ in range(n)]


def probe(who: str, n: int, pool: int, reps: int) -> dict[str, Any]:
    """Handle ``WARM`` payloads, then ``n`` of a pool of ``pool`` (``reps`` passes, timed)."""
    from swarm.core import keys

    logging.disable(logging.CRITICAL)
    handle = _receiver(who)
    key = keys.command("ingress", 2)
    payloads = _payloads(WARM + pool)
    for payload in payloads[:WARM]:
        handle(key, payload)
    counted = payloads[WARM : WARM + n]
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        for payload in counted:
            handle(key, payload)
        best = min(best, time.perf_counter() - t0)
    return {"who": who, "n": n, "us_per_payload": best / n * 1e6 if n else float("nan")}


def _probe_argv(who: str, n: int, pool: int, reps: int) -> list[str]:
    return [str(Path(__file__).resolve()), "--probe", who, str(n), str(pool), str(reps)]


def _run(tree: Path, argv: list[str], prefix: list[str] | None = None) -> tuple[str, str]:
    """``python ARGV`` (after ``prefix``, e.g. valgrind) with ``tree`` first on the import
    path; its stdout and its stderr."""
    done = subprocess.run(
        [*(prefix or []), sys.executable, *argv],
        env={**os.environ, "PYTHONPATH": str(tree), "PYTHONHASHSEED": "0"},
        cwd=tree,
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} in {tree} failed: {done.stderr.strip()[-400:]}")
    return done.stdout, done.stderr


def timed(tree: Path, who: str, n: int, reps: int) -> float:
    """Microseconds per payload, the best of ``reps`` passes, in a fresh interpreter."""
    out, _err = _run(tree, _probe_argv(who, n, n, reps))
    return float(json.loads(out.strip().splitlines()[-1])["us_per_payload"])


_COLLECTED = re.compile(r"Collected : (\d+)")


def instructions(tree: Path, who: str, n: int) -> float:
    """Instructions per payload: callgrind's count of a probe handling ``n`` payloads, minus
    that of one handling none, over the same pool (imports and setup cancel)."""
    counts = []
    for handled in (0, n):
        _out, err = _run(
            tree,
            _probe_argv(who, handled, n, 1),
            prefix=["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null"],
        )
        found = _COLLECTED.search(err)  # valgrind reports on stderr
        if found is None:
            raise RuntimeError(f"no instruction count from callgrind in {tree}: {err[-400:]}")
        counts.append(int(found.group(1)))
    return (counts[1] - counts[0]) / n


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--payloads", type=int, default=20_000, help="payloads counted")
    parser.add_argument("--reps", type=int, default=5, help="timed passes (the best is kept)")
    parser.add_argument("--callgrind", action="store_true", help="instructions, not time")
    parser.add_argument("--reference", type=Path, help="a checkout measured beside this tree")
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--probe", nargs=4, metavar=("WHO", "N", "POOL", "REPS"), help=argparse.SUPPRESS
    )
    args = parser.parse_args(argv)
    if args.probe is not None:
        who, n, pool, reps = args.probe
        print(json.dumps(probe(who, int(n), int(pool), int(reps))))
        return
    if args.payloads < 2:  # one payload again and again would be the duplicate path
        parser.error("--payloads must be at least 2")
    if args.reps < 1:
        parser.error("--reps must be at least 1")
    if args.reference is not None and not (args.reference / "world").is_dir():
        parser.error(f"--reference {args.reference}: not a checkout of this project")
    if args.callgrind and shutil.which("valgrind") is None:
        parser.error("--callgrind needs valgrind on the PATH (Debian: apt-get install valgrind)")
    trees = [("this", THIS_TREE)]
    if args.reference is not None:
        trees.insert(0, ("reference", args.reference.resolve()))
    unit = "instructions" if args.callgrind else "us"
    rows: list[dict[str, Any]] = []
    for who in RECEIVERS:
        for name, tree in trees:
            print(f"  {who} in {name} ({tree})", file=sys.stderr, flush=True)
            value = (
                instructions(tree, who, args.payloads)
                if args.callgrind
                else timed(tree, who, args.payloads, args.reps)
            )
            rows.append({"receiver": who, "tree": name, "per_payload": value, "unit": unit})
    if args.json:
        print(json.dumps({"benchmark": "ingress", "payloads": args.payloads, "rows": rows}))
        return
    measure = "instructions (callgrind)" if args.callgrind else f"us, best of {args.reps}"
    print(f"one undecodable payload on agent 2's command key, {args.payloads} distinct, {measure}")
    print(f"{'receiver':<10} " + " ".join(f"{name:>12}" for name, _ in trees))
    for who in RECEIVERS:
        values = [r["per_payload"] for r in rows if r["receiver"] == who]
        cells = " ".join(f"{v:12.0f}" if args.callgrind else f"{v:12.2f}" for v in values)
        change = f"   ({values[1] / values[0] - 1:+.1%})" if len(values) == 2 else ""
        print(f"{who:<10} {cells}{change}")


if __name__ == "__main__":
    main()
