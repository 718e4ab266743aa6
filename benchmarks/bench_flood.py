"""Lockstep throughput under a flood on one key (issue 13; docs/admission.md, "Reasons").

Run ``python -m benchmarks.bench_flood`` (``--json`` for one JSON object). Three lockstep runs
of paper-straight over zenoh on loopback, one at a time: unflooded; flooded with garbage on agent
2's command key; flooded with well-formed forged commands there (publisher ``agent/2``, a
far-future step). The flood is a zenoh client of its own in this process, publishing at
``--rate`` messages per second in batches every 10 ms for as long as the run lasts. Printed: the
run's steps/s (from its summary, computed from the recording), the flood's achieved rate, the
world's rejection count on the key, and the throughput relative to the unflooded run.

``--reference DIR`` compares a checkout (e.g. ``git worktree add /tmp/ref <commit>``) with this
tree, run by run in turn: the unflooded and the forged-command runs only, ``--reps`` each,
medians printed.

Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks.trees import json_in, trees
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Command, Truth, encode
from swarm.run.launcher import Child, RunOptions, run_distributed
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

BATCH_S = 0.01


def _payloads(kind: str) -> list[bytes]:
    if kind == "garbage":
        return [b"\x00\xff not a command"]
    if kind == "truth":  # the world's own key, impersonated: capped at the world's session
        states = [(0.0, 0.0, 0.0, 10.0, 0.0, 0.0)] * 4
        truth = Truth(
            publisher="world", step=10**12, seq=0, t_s=0.0, states=states,
            inputs_mps2=[(0.0, 0.0, 0.0)] * 4, wind_mps=[(0.0, 0.0, 0.0)] * 4,
            reference_pos_m=(0.0, 0.0, 0.0), reference_state=(10.0, 0.0, 0.0),
        )  # fmt: skip
        return [encode(truth)]
    forged = Command(publisher="agent/2", step=10**12, seq=0, agent=2, u_mps2=(5.0, 5.0, 0.0))
    return [encode(forged)]


def _flood(endpoint: str, key: str, kind: str, rate: float, stop: threading.Event) -> int:
    """Publish on ``key`` at ``rate`` per second until ``stop``; returns how many were sent."""
    payload = _payloads(kind)[0]
    deadline = time.monotonic() + 60.0
    while True:
        try:
            bus = ZenohBus(ZenohOptions(mode="client", connect=(endpoint,)))
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    sent = 0
    per_batch = max(int(rate * BATCH_S), 1)
    with bus:
        t0 = time.monotonic()
        while not stop.is_set():
            for _ in range(per_batch):
                bus.publish(key, payload)
            sent += per_batch
            ahead = t0 + sent / rate - time.monotonic()
            if ahead > 0:
                stop.wait(ahead)
    return sent


def one_run(steps: int, kind: str | None, rate: float) -> dict[str, Any]:
    s = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="bench", steps=steps)
    run_id = f"flood-{kind or 'none'}"
    key = keys.truth(run_id) if kind == "truth" else keys.command(run_id, 2)
    stop = threading.Event()
    sent: list[int] = []
    threads: list[threading.Thread] = []
    started: list[float] = []

    def spawned(children: list[Child]) -> None:
        if kind is None:
            return
        world = next(c for c in children if c.role == "world")
        endpoint = world.argv[world.argv.index("--listen") + 1]

        def body() -> None:
            started.append(time.monotonic())
            sent.append(_flood(endpoint, key, kind, rate, stop))

        t = threading.Thread(target=body, daemon=True)
        t.start()
        threads.append(t)

    with tempfile.TemporaryDirectory() as tmp:
        result = run_distributed(
            s,
            out=Path(tmp) / "run.mcap",
            options=RunOptions(run_id=run_id, secure=False),
            on_spawned=spawned,
        )
    ended = time.monotonic()
    stop.set()
    for t in threads:
        t.join(timeout=30)
    summary = result.summary
    # commands: what the world refused; truth: what the analysis set aside of what got through
    receiver = "analysis" if kind == "truth" else "world"
    rejected = sum(r.count for r in summary.rejections if r.receiver == receiver and r.key == key)
    flood_s = ended - started[0] if started else 0.0
    return {
        "flood": kind or "none",
        "key": key.split("/", 2)[-1],
        "exit_code": result.exit_code,
        "steps": summary.steps,
        "steps_per_s": summary.steps_per_s,
        "sent": sent[0] if sent else 0,
        "rate_per_s": (sent[0] / flood_s) if sent and flood_s > 0 else 0.0,
        "world_rejected": rejected,
    }


def _run_in(tree: Path, steps: int, kind: str | None, rate: float) -> dict[str, Any]:
    """:func:`one_run` of ``tree``'s bench_flood, in a process of its own (its code imported)."""
    code = (
        "import json, sys; from benchmarks.bench_flood import one_run; "
        f"print(json.dumps(one_run({steps}, {kind!r}, {rate!r})))"
    )
    return json_in(tree, ["-c", code])


def side_by_side(reference: Path, steps: int, rate: float, reps: int) -> None:
    """The reference tree and this one in turn, run by run (reference none, this none,
    reference forged, this forged, ... ``reps`` times), so that a drift of the machine's load
    hits both alike; the medians of each tree's steps/s and the forged flood's relative to the
    unflooded run."""
    runs: dict[tuple[str, str], list[float]] = {}
    for rep in range(reps):
        for kind in (None, "forged"):
            for name, tree in trees(reference):
                row = _run_in(tree, steps, kind, rate)
                rate_s = row["steps_per_s"] or 0.0
                runs.setdefault((name, row["flood"]), []).append(rate_s)
                print(f"  rep {rep} {name:<9} {row['flood']:<6} {rate_s:7.1f} steps/s", flush=True)
    print(f"lockstep paper-straight, {steps} steps, flood {rate:.0f} msg/s on agent/2/cmd")
    print(f"{'tree':<10} {'none/s':>8} {'forged/s':>9} {'relative':>9}")
    for name in ("reference", "this"):
        none = statistics.median(runs[(name, "none")])
        forged = statistics.median(runs[(name, "forged")])
        print(f"{name:<10} {none:8.1f} {forged:9.1f} {forged / none:9.2f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--rate", type=float, default=20_000.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--reference",
        type=Path,
        help="a checkout to compare with: unflooded and forged runs of both trees in turn",
    )
    parser.add_argument("--reps", type=int, default=3, help="with --reference: runs per kind")
    args = parser.parse_args(argv)
    if args.reference is not None:
        side_by_side(args.reference, args.steps, args.rate, args.reps)
        return
    rows = [one_run(args.steps, k, args.rate) for k in (None, "garbage", "forged", "truth")]
    base = rows[0]["steps_per_s"] or 0.0
    for row in rows:
        row["relative"] = (row["steps_per_s"] or 0.0) / base if base else None
    if args.json:
        print(json.dumps({"benchmark": "flood", "rate": args.rate, "runs": rows}))
        return
    print(f"lockstep paper-straight, {args.steps} steps, flood {args.rate:.0f} msg/s on one key")
    head = f"{'flood':<8} {'key':<14} {'steps/s':>8} {'relative':>8} {'sent':>8} {'msg/s':>8}"
    print(f"{head} {'rejected':>9}")
    for r in rows:
        rel = f"{r['relative']:.2f}" if r["relative"] is not None else "-"
        print(
            f"{r['flood']:<8} {r['key']:<14} {r['steps_per_s'] or 0:8.1f} {rel:>8} {r['sent']:8d}"
            f" {r['rate_per_s']:8.0f} {r['world_rejected']:9d}"
        )


if __name__ == "__main__":
    main()
