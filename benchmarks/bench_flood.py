"""Lockstep throughput under a flood on one key (issue 13; docs/admission.md, "Floods").

Run ``python -m benchmarks.bench_flood`` (``--json`` for one JSON object). Lockstep runs of
paper-straight over zenoh on loopback, one at a time, ``--reps`` rounds of: unflooded; flooded
on agent 2's command key with one garbage payload again and again, with distinct random bytes
(no receiver can set them aside as repeats), with one well-formed forged command (publisher
``agent/2``, a far-future step); flooded on the world's truth key. ``--kinds`` chooses, and adds
the baselines: ``alone`` (the flooder publishing into a session connected to nothing: its own
CPU on the shared cores) and ``elsewhere`` (through the world's router to a key no process
subscribes to). The flood is a zenoh client of its own in this process, publishing at
``--rate`` messages per second in batches every 10 ms from the moment it connects until the
run has ended. Printed per kind (the run of median steps/s): the run's steps/s (from its
summary, computed from the recording), the throughput relative to the unflooded run, the
messages sent and their rate, the world's rejection count on the key.

Open runs pin their sessions by default (``--no-secure``: swarm/security/pins.py), so the
flooder, a session of its own, is sent nothing and its messages never leave its process or
are dropped by the world's router; ``--unpinned`` measures open runs without pins, where the
flood reaches the receivers and their own checks reject it.

``--reference DIR`` compares a checkout (e.g. ``git worktree add /tmp/ref <commit>``) with this
tree, run by run in turn: the unflooded run and each of ``--kinds`` (forged unless given; with
``--secure``, secure runs: the reference needs a ``one_run`` that takes ``secure``), ``--reps``
each, medians printed.

Wall-clock figures on this machine, with whatever else it is running.
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from benchmarks.process_watch import CpuWatch
from benchmarks.trees import json_in, trees
from swarm.core import config as cfg
from swarm.core import keys
from swarm.core.messages import Command, Truth, encode
from swarm.run.launcher import Child, RunOptions, run_distributed
from swarm.security.certs import RoleFiles, role_files
from swarm.transport.zenoh_bus import ZenohBus, ZenohOptions

BATCH_S = 0.01


KINDS = ("garbage", "random", "forged", "truth")
"""The floods of the default run; ``--kinds`` adds the baselines of :data:`BASELINES`."""
BASELINES = ("alone", "elsewhere")
"""What a flood costs before any process of the run reads it: ``alone`` publishes the same
messages into a zenoh session connected to nothing (the flooder's own CPU on the shared
cores), ``elsewhere`` through the world's router on a key outside the run (no subscriber:
the router's receiving and dropping them too)."""
SECURE_KINDS = ("garbage", "random", "forged", "elsewhere")
"""What a certificate holder may flood in a secure run: its own agent's keys (the ACL drops
the rest, docs/security.md), and the baseline ``elsewhere``: a key outside the run, which the
world's router decrypts and its ACL denies (what the flood costs before any process of the run
sees a message: TLS at both ends and the ACL, on the same cores)."""
RANDOM_POOL = 4096
"""Distinct random payloads a ``random`` flood cycles through (none equal to the last one on
its key, so no receiver can set it aside as a repeat)."""


def _payloads(kind: str) -> list[bytes]:
    if kind in ("garbage", "alone", "elsewhere"):
        return [b"\x00\xff not a command"]
    if kind == "random":
        rng = random.Random(0)
        return [rng.randbytes(rng.randint(8, 120)) for _ in range(RANDOM_POOL)]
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


def _flood(
    endpoint: str,
    key: str,
    kind: str,
    rate: float,
    stop: threading.Event,
    started: list[float],
    tls: RoleFiles | None = None,
) -> int:
    """Publish on ``key`` at ``rate`` per second until ``stop``; returns how many were sent.
    Appends to ``started`` the time of the first message (once the session is open). ``tls``:
    the certificate the flooder holds (a secure run)."""
    payloads = _payloads(kind)
    options = (
        ZenohOptions(mode="peer")  # connected to nothing
        if kind == "alone"
        else ZenohOptions(mode="client", connect=(endpoint,), tls=tls)
    )
    deadline = time.monotonic() + 60.0
    while True:
        try:
            bus = ZenohBus(options)
            break
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    sent = 0
    per_batch = max(int(rate * BATCH_S), 1)
    with bus:
        t0 = time.monotonic()
        started.append(t0)
        while not stop.is_set():
            for i in range(sent, sent + per_batch):
                bus.publish(key, payloads[i % len(payloads)])
            sent += per_batch
            ahead = t0 + sent / rate - time.monotonic()
            if ahead > 0:
                stop.wait(ahead)
    return sent


def _agent_2_files(children: list[Child]) -> RoleFiles:
    """The certificate of the process that holds agent 2, from its command line: what a
    flooder that took over that process, or stole its key, would hold."""
    holder = next(c for c in children if c.role != "world" and "2" in _ids(c.argv))
    return role_files(Path(holder.argv[holder.argv.index("--tls") + 1]), holder.role)


def _ids(argv: list[str]) -> list[str]:
    return [argv[i + 1] for i, a in enumerate(argv) if a == "--id"]


def one_run(
    steps: int, kind: str | None, rate: float, secure: bool = False, pinned: bool = True
) -> dict[str, Any]:
    """One lockstep run under ``kind``'s flood (None: none); ``secure``: a secure run, the
    flooder holding the certificate of agent 2's process (docs/security.md); else an open run,
    ``pinned`` its sessions (the default of ``--no-secure``: the flooder's session is not one
    of the run's) or not (anyone may publish: the receivers' checks do the work)."""
    s = cfg.apply_overrides(cfg.load_scenario("paper-straight"), source="bench", steps=steps)
    run_id = f"flood-{kind or 'none'}"
    if kind == "truth":
        key = keys.truth(run_id)
    elif kind == "elsewhere":
        key = "elsewhere/flood"  # outside every run's swarm/<run>/**
    else:
        key = keys.command(run_id, 2)
    stop = threading.Event()
    sent: list[int] = []
    threads: list[threading.Thread] = []
    started: list[float] = []

    cpu = CpuWatch(steps)

    def spawned(children: list[Child]) -> None:
        cpu.spawned(children)
        if kind is None:
            return
        world = next(c for c in children if c.role == "world")
        endpoint = world.argv[world.argv.index("--listen") + 1]

        tls = _agent_2_files(children) if secure else None

        def body() -> None:
            sent.append(_flood(endpoint, key, kind, rate, stop, started, tls))

        t = threading.Thread(target=body, daemon=True)
        t.start()
        threads.append(t)

    with tempfile.TemporaryDirectory() as tmp:
        result = run_distributed(
            s,
            out=Path(tmp) / "run.mcap",
            options=RunOptions(run_id=run_id, secure=secure, pin_sessions=pinned),
            progress=lambda step, _total: cpu.progress(step),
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
        "secure": secure,
        "pinned": pinned and not secure,
        "flood": kind or "none",
        "key": key.split("/", 2)[-1],
        "exit_code": result.exit_code,
        "steps": summary.steps,
        "steps_per_s": summary.steps_per_s,
        "sent": sent[0] if sent else 0,
        "rate_per_s": (sent[0] / flood_s) if sent and flood_s > 0 else 0.0,
        "world_rejected": rejected,
        # ms of CPU per step by process over the steady state (benchmarks/process_watch.py);
        # "launcher" is this process: the launcher and the flooder's thread
        "cpu_ms_per_step": cpu.result(),
    }


def _run_in(
    tree: Path, steps: int, kind: str | None, rate: float, secure: bool, pinned: bool
) -> dict[str, Any]:
    """:func:`one_run` of ``tree``'s bench_flood, in a process of its own (its code imported).
    ``secure`` and ``pinned`` are passed only when they differ from the defaults: a tree older
    than them has a one_run without them (and its open runs are unpinned)."""
    extra = ", secure=True" if secure else ""
    code = (
        "import inspect, json, sys; from benchmarks.bench_flood import one_run; "
        # an older tree's open runs are unpinned and its one_run has no `pinned`
        f"kw = {{}} if {pinned!r} or 'pinned' not in inspect.signature(one_run).parameters "
        "else {'pinned': False}; "
        f"print(json.dumps(one_run({steps}, {kind!r}, {rate!r}{extra}, **kw)))"
    )
    return json_in(tree, ["-c", code])


def side_by_side(
    reference: Path,
    steps: int,
    rate: float,
    reps: int,
    kinds: list[str],
    secure: bool,
    pinned: bool = True,
) -> None:
    """The reference tree and this one in turn, run by run (reference none, this none,
    reference kind, this kind, ... ``reps`` times), so that a drift of the machine's load
    hits both alike; the medians of each tree's steps/s and each flood's relative to the
    unflooded run of its tree."""
    runs: dict[tuple[str, str], list[float]] = {}
    for rep in range(reps):
        for kind in (None, *kinds):
            for name, tree in trees(reference):
                row = _run_in(tree, steps, kind, rate, secure, pinned)
                rate_s = row["steps_per_s"] or 0.0
                runs.setdefault((name, row["flood"]), []).append(rate_s)
                print(f"  rep {rep} {name:<9} {row['flood']:<9} {rate_s:7.1f} steps/s", flush=True)
    # a reference older than pinned sessions runs its open runs unpinned, whatever is asked
    mode = "secure" if secure else f"open; this tree {'pinned' if pinned else 'unpinned'}"
    print(f"lockstep paper-straight ({mode}), {steps} steps, flood {rate:.0f} msg/s on one key")
    heads = "".join(f" {kind + '/s':>12} {'relative':>9}" for kind in kinds)
    print(f"{'tree':<10} {'none/s':>8}{heads}")
    for name in ("reference", "this"):
        none = statistics.median(runs[(name, "none")])
        line = f"{name:<10} {none:8.1f}"
        for kind in kinds:
            flooded = statistics.median(runs[(name, kind)])
            relative = f"{flooded / none:9.2f}" if none else f"{'-':>9}"
            line += f" {flooded:12.1f} {relative}"
        print(line)


def _mode(secure: bool, pinned: bool) -> str:
    if secure:
        return "secure"
    return "open, pinned sessions" if pinned else "open, unpinned"


def _flooded(
    steps: int,
    kinds: list[str],
    rate: float,
    reps: int,
    *,
    verbose: bool,
    secure: bool = False,
    pinned: bool = True,
) -> list[dict[str, Any]]:
    """``reps`` rounds of an unflooded run and one run per kind, in turn (a drift of the
    machine's load hits every kind alike); per kind the run of median steps/s."""
    runs: dict[str, list[dict[str, Any]]] = {}
    for rep in range(reps):
        for kind in (None, *kinds):
            row = one_run(steps, kind, rate, secure, pinned)
            runs.setdefault(row["flood"], []).append(row)
            if verbose and reps > 1:
                print(f"  rep {rep} {row['flood']:<9} {row['steps_per_s'] or 0:7.1f} steps/s")
    return [
        sorted(rows, key=lambda r: r["steps_per_s"] or 0.0)[len(rows) // 2]
        for rows in runs.values()
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--rate", type=float, default=20_000.0)
    parser.add_argument("--json", action="store_true")
    parser.add_argument(
        "--reference",
        type=Path,
        help="a checkout to compare with: unflooded and flooded runs (--kinds; forged unless "
        "given) of both trees in turn",
    )
    parser.add_argument("--reps", type=int, default=3, help="runs per kind")
    parser.add_argument(
        "--kinds",
        nargs="+",
        choices=(*BASELINES, *KINDS),
        default=None,
        help=f"the floods, each beside an unflooded run (default: {' '.join(KINDS)}; "
        f"--secure: {' '.join(SECURE_KINDS)}; --reference: forged); the baselines: "
        "alone (the flooder's own CPU), elsewhere (through the router, to no subscriber)",
    )
    parser.add_argument(
        "--secure",
        action="store_true",
        help="a secure run, the flooder holding the certificate of agent 2's process "
        f"(--kinds {' '.join(SECURE_KINDS)})",
    )
    parser.add_argument(
        "--unpinned",
        action="store_true",
        help="open runs without pinned sessions (--no-pin-sessions): the flood reaches the "
        "receivers, whose own checks reject it (the default pins them: the world's router "
        "drops the flooder's messages)",
    )
    args = parser.parse_args(argv)
    if args.secure and args.unpinned:
        parser.error("--unpinned is for open runs (a secure run is pinned by its certificates)")
    if args.secure and set(args.kinds or ()) - set(SECURE_KINDS):
        parser.error(f"--secure floods agent 2's keys only: --kinds {' '.join(SECURE_KINDS)}")
    if args.reference is not None:
        kinds = args.kinds or ["forged"]
        side_by_side(
            args.reference, args.steps, args.rate, args.reps, kinds, args.secure, not args.unpinned
        )
        return
    kinds = args.kinds or list(SECURE_KINDS if args.secure else KINDS)
    rows = _flooded(
        args.steps,
        kinds,
        args.rate,
        args.reps,
        verbose=not args.json,
        secure=args.secure,
        pinned=not args.unpinned,
    )
    base = next(r for r in rows if r["flood"] == "none")["steps_per_s"] or 0.0
    for row in rows:
        row["relative"] = (row["steps_per_s"] or 0.0) / base if base else None
    if args.json:
        print(json.dumps({"benchmark": "flood", "rate": args.rate, "runs": rows}))
        return
    mode = (
        "secure, the flooder holding agent 2's process certificate"
        if args.secure
        else _mode(False, not args.unpinned)
    )
    rate = f"{args.rate:.0f} msg/s"
    print(f"lockstep paper-straight ({mode}), {args.steps} steps, flood {rate} on one key")
    head = f"{'flood':<9} {'key':<14} {'steps/s':>8} {'relative':>8} {'sent':>8} {'msg/s':>8}"
    print(f"{head} {'rejected':>9}")
    for r in rows:
        rel = f"{r['relative']:.2f}" if r["relative"] is not None else "-"
        print(
            f"{r['flood']:<9} {r['key']:<14} {r['steps_per_s'] or 0:8.1f} {rel:>8} {r['sent']:8d}"
            f" {r['rate_per_s']:8.0f} {r['world_rejected']:9d}"
        )
    print("CPU per step by process, ms (steady state, from /proc; launcher: this process, the")
    print("flooder's thread included), the same runs:")
    print(f"{'flood':<9} {'world':>7} {'recorder':>8} {'agents':>7} {'launcher':>8} {'total':>7}")
    for r in rows:
        c = r["cpu_ms_per_step"]
        if c is None:
            print(f"{r['flood']:<9} (not measured: the run ended before its steady state)")
            continue
        print(
            f"{r['flood']:<9} {c['world']:7.2f} {c['recorder']:8.2f} {c['agents']:7.2f}"
            f" {c['launcher']:8.2f} {c['total']:7.2f}"
        )


if __name__ == "__main__":
    main()
