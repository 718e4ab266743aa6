"""A rogue process that attacks a running swarm from outside (issue 13; docs/admission.md).

It imports zenoh, json and the standard library only - nothing of the project - so what it
sends is what any stranger on the network could send. It connects to the world's endpoint as a
zenoh client (multicast scouting off), follows the world's clock, and when the clock reaches
``--at`` fires its attacks; ``impersonate`` goes on for ``--for`` steps, ``flood`` (distinct
random bytes on agent 2's command key, ``--rate`` a second) until the process is stopped, the
others fire once.
Single attacks fire one per world step from ``--at`` on. It prints ``fired <attack>`` for each
attack it has sent, then ``done``, and exits.

``--blind``: for a run it cannot hear (pinned sessions, docs/security.md: a session the run did
not start is sent nothing, not even the clock), it fires every attack again and again, one
every ``SINGLE_GAP_S``, with the steps ``--at``, ``--at`` + 1, ..., and floods, until it is
stopped, printing ``fired <attack> at <unix time>`` for the first of each. ``--zid Z``: the
zenoh session id to connect with; if the world refuses it for ``--limit-s`` (an id already
connected), it prints ``refused`` and exits 3.

    python tests/helpers/rogue.py --connect tcp/127.0.0.1:7447 --run RUN --at 20 \\
        --attack far_sensors --attack impersonate --for 10
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import threading
import time
from typing import Any

import zenoh

NAV = {
    "pos_m": [0.0, 0.0, 0.0],
    "ground_velocity_mps": [10.0, 0.0, 0.0],
    "airspeed_mps": 10.0,
    "chi_rad": 0.0,
    "gamma_rad": 0.0,
}
HUGE = 10**12


SINGLE_GAP_S = 0.02
"""At least this long between two single-message attacks (20 x the world's ingress cap period
of 1 ms: two forgeries on one key always both get through to the receivers)."""


def _json(obj: object) -> bytes:
    return json.dumps(obj).encode()


def _command(step: int, seq: int, u: list[float], agent: int = 2) -> bytes:
    return _json(
        {"publisher": f"agent/{agent}", "step": step, "seq": seq, "agent": agent, "u_mps2": u}
    )


def once(run: str, step: int) -> dict[str, list[tuple[str, bytes]]]:
    """The single-message attacks at world step ``step``: key and payload of each message."""
    p = f"swarm/{run}"
    sensors = {
        "publisher": "world",
        "step": HUGE,
        "seq": 0,
        "agent": 2,
        "t_s": 0.0,
        "nav": NAV,
        "vision": [],
        "reference": None,
    }
    truth = {
        "publisher": "agent/1",
        "step": step,
        "seq": 0,
        "t_s": step * 0.1,
        "states": [[1000.0, 0.0, 0.0, 10.0, 0.0, 0.0]] * 4,
        "inputs_mps2": [[0.0, 0.0, 0.0]] * 4,
        "wind_mps": [[0.0, 0.0, 0.0]] * 4,
        "reference_pos_m": [0.0, 0.0, 0.0],
        "reference_state": [10.0, 0.0, 0.0],
    }
    clock = {"publisher": "rogue", "step": step, "seq": 0, "t_s": 0.0, "state": "failed"}
    event = {
        "publisher": "agent/1",
        "step": step,
        "seq": HUGE,
        "t_s": 0.0,
        "kind": "note",
        "detail": "a huge seq",
    }
    lost = {
        "publisher": "rogue",
        "step": step,
        "seq": 0,
        "t_s": 0.0,
        "kind": "agent_lost",
        "detail": "forged",
        "source": "not an agent key",
    }
    return {
        "far_sensors": [(f"{p}/agent/2/sensors", _json(sensors))],
        "far_command": [(f"{p}/agent/2/cmd", _command(HUGE, HUGE, [0.0, 0.0, 0.0]))],
        "huge_input": [(f"{p}/agent/2/cmd", _command(step, 0, [1.7e308, 1.7e308, 1.7e308]))],
        "stale_huge_seq": [
            (f"{p}/agent/2/cmd", _command(max(step - 18, 0), HUGE + 1, [5.0, 5.0, 0]))
        ],
        "impostor_truth": [(f"{p}/world/truth", _json(truth))],
        "impostor_clock": [(f"{p}/world/clock", _json(clock))],
        "step_2_70": [(f"{p}/world/clock", _json({**clock, "publisher": "world", "step": 2**70}))],
        "huge_seq_event": [(f"{p}/events", _json(event))],
        "impostor_lost": [(f"{p}/events", _json(lost))],
        "garbage": [(f"{p}/agent/2/cmd", b"\x00\xff garbage"), (f"{p}/agent/9/x", b"?")],
    }


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", required=True)
    parser.add_argument("--run", required=True)
    parser.add_argument("--at", type=int, default=20)
    parser.add_argument("--attack", action="append", default=[])
    parser.add_argument("--for", dest="steps", type=int, default=10)
    parser.add_argument("--limit-s", type=float, default=120.0)
    parser.add_argument("--rate", type=float, default=5000.0, help="flood: messages a second")
    parser.add_argument("--blind", action="store_true", help="fire without the world's clock")
    parser.add_argument("--zid", help="connect with this zenoh session id")
    args = parser.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    if args.zid is not None:
        conf.insert_json5("id", json.dumps(args.zid))
    finished = threading.Event()
    fired: set[str] = set()
    last_fired = [-1.0]  # monotonic s of the last single-message attack
    lock = threading.Lock()
    deadline = time.monotonic() + args.limit_s
    while True:  # the world's router may not listen yet
        try:
            session = zenoh.open(conf)
            break
        except zenoh.ZError:
            if time.monotonic() > deadline:
                if args.zid is not None:
                    print("refused", flush=True)
                    return 3
                raise
            time.sleep(0.2)
    with session:
        publishers: dict[str, zenoh.Publisher] = {}

        def put(key: str, payload: bytes) -> None:
            pub = publishers.get(key)
            if pub is None:
                pub = publishers[key] = session.declare_publisher(
                    key, congestion_control=zenoh.CongestionControl.BLOCK
                )
            pub.put(payload)

        def on_clock(sample: zenoh.Sample) -> None:
            try:
                clock = json.loads(sample.payload.to_bytes())
                step = int(clock["step"])
            except (ValueError, KeyError, TypeError):
                return
            if clock.get("publisher") != "world" or not args.at <= step <= 2**53:
                return  # not the world's clock (its own forgeries come back to it too)
            with lock:
                attacks = once(args.run, step)
                # One single-message attack per world step, and SINGLE_GAP_S apart: the world's
                # session keeps at most one message per key every 1/cap s from each link
                # (swarm's ingress caps), and clocks delivered in a burst (this process
                # descheduled) are not a step apart in time.
                due = time.monotonic() - last_fired[0] >= SINGLE_GAP_S
                for name in args.attack if due else ():
                    if name in attacks and name not in fired:
                        fired.add(name)
                        last_fired[0] = time.monotonic()
                        for key, payload in attacks[name]:
                            put(key, payload)
                        print(f"fired {name}", flush=True)
                        break
                if "impersonate" in args.attack and step < args.at + args.steps:
                    # A perfect impersonation of agent 2's step-k command, sent at once.
                    put(f"swarm/{args.run}/agent/2/cmd", _command(step, HUGE + step, [2.0, 2.0, 0]))
                    if "impersonate" not in fired:
                        fired.add("impersonate")
                        print("fired impersonate", flush=True)
                if set(args.attack) <= fired and step >= args.at + args.steps:
                    finished.set()

        def flood() -> None:
            """Random bytes, each payload new, in batches every 10 ms, until stopped."""
            rng, sent, t0 = random.Random(13), 0, time.monotonic()
            key = f"swarm/{args.run}/agent/2/cmd"
            while True:
                for _ in range(max(int(args.rate / 100), 1)):
                    with lock:
                        put(key, rng.randbytes(rng.randint(8, 120)))
                    sent += 1
                time.sleep(max(t0 + sent / args.rate - time.monotonic(), 0.0))

        def on_flood_clock(sample: zenoh.Sample) -> None:
            with lock:
                if "flood" in fired:
                    return
                try:
                    step = int(json.loads(sample.payload.to_bytes())["step"])
                except (ValueError, KeyError, TypeError):
                    return
                if step < args.at:
                    return
                fired.add("flood")
            threading.Thread(target=flood, daemon=True).start()
            print("fired flood", flush=True)

        if args.blind:
            blind(args, put, flood)
            return 0

        flooding = "flood" in args.attack
        if flooding:
            args.attack.remove("flood")
            session.declare_subscriber(f"swarm/{args.run}/world/clock", on_flood_clock)
        session.declare_subscriber(f"swarm/{args.run}/world/clock", on_clock)
        finished.wait(args.limit_s)
        if flooding:  # on and on, after the run too, until stopped by its PID
            threading.Event().wait(args.limit_s)
        time.sleep(0.2)  # what was put is on its way before the session closes
    print("done", flush=True)
    return 0 if finished.is_set() else 1


def blind(args: argparse.Namespace, put: Any, flood: Any) -> None:
    """Every attack of ``args.attack`` again and again, ``SINGLE_GAP_S`` apart, and the flood,
    until the process is stopped (or ``--limit-s``)."""
    if "flood" in args.attack:
        threading.Thread(target=flood, daemon=True).start()
        print(f"fired flood at {time.time():.6f}", flush=True)
    names = [name for name in args.attack if name != "flood"]
    step, deadline, reported = args.at, time.monotonic() + args.limit_s, set()
    while names and time.monotonic() < deadline:
        attacks = once(args.run, step)
        for name in names:
            if name == "impersonate":
                put(f"swarm/{args.run}/agent/2/cmd", _command(step, HUGE + step, [2.0, 2.0, 0]))
            else:
                for key, payload in attacks[name]:
                    put(key, payload)
            if name not in reported:
                reported.add(name)
                print(f"fired {name} at {time.time():.6f}", flush=True)
            time.sleep(SINGLE_GAP_S)
        step += 1
    threading.Event().wait(max(deadline - time.monotonic(), 0.0))


if __name__ == "__main__":
    sys.exit(main())
