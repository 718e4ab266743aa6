"""The transport's own floor: a lockstep round trip over zenoh with no work at all.

One router process (the world's role) publishes one 400-byte message to each of N client
processes (the agents' role) and waits for every answer; the clients answer at once. The same
zenoh configuration as the runtime (router + clients on loopback, multicast off, reliable, BLOCK,
zenoh-python's default callbacks). Compare with `bench_runtime`'s floor (the same round trip with
the emulator's world, agents and recorder, solver replaced by nothing) to see how much of a step
is transport and how much is the emulator's own per-step work.

    python -m benchmarks.bench_transport [--agents 8] [--steps 2000]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import threading
import time
from typing import Any

import zenoh

from swarm.run.launcher import free_port

PAYLOAD = b"x" * 400


def _config(mode: str, *, listen: str | None = None, connect: str | None = None) -> Any:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    conf.insert_json5("connect/endpoints", json.dumps([connect] if connect else []))
    return conf


def _publisher(session: Any, key: str) -> Any:
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
    )


def client(endpoint: str, agent: int) -> None:
    """An agent's role: answer every message at once, until told to end."""
    session = zenoh.open(_config("client", connect=endpoint))
    answer = _publisher(session, f"bench/cmd/{agent}")
    done = threading.Event()

    def on_sample(sample: Any) -> None:
        data = sample.payload.to_bytes()
        if data == b"end":
            done.set()
        else:
            answer.put(data)

    session.declare_subscriber(f"bench/sensors/{agent}", on_sample)
    session.liveliness().declare_token(f"bench/alive/{agent}")
    done.wait()
    session.close()


def run(agents: int, steps: int) -> dict[str, Any]:
    endpoint = f"tcp/127.0.0.1:{free_port('127.0.0.1')}"
    session = zenoh.open(_config("router", listen=endpoint))
    answered: set[str] = set()
    alive: set[str] = set()
    cond = threading.Condition()

    def on_answer(sample: Any) -> None:
        with cond:
            answered.add(str(sample.key_expr))
            if len(answered) == agents:
                cond.notify()

    session.declare_subscriber("bench/cmd/*", on_answer)
    session.liveliness().declare_subscriber(
        "bench/alive/*", lambda s: alive.add(str(s.key_expr)), history=True
    )
    publishers = [_publisher(session, f"bench/sensors/{i}") for i in range(agents)]
    argv = [sys.executable, "-m", "benchmarks.bench_transport", "--client", endpoint]
    children = [subprocess.Popen([*argv, str(i)]) for i in range(agents)]
    try:
        deadline = time.monotonic() + 60
        while len(alive) < agents and time.monotonic() < deadline:
            time.sleep(0.01)
        time.sleep(0.3)  # subscriptions settle behind the tokens
        started = time.perf_counter()
        for _ in range(steps):
            with cond:
                answered.clear()
            for p in publishers:
                p.put(PAYLOAD)
            with cond:
                if not cond.wait_for(lambda: len(answered) == agents, 10.0):
                    raise RuntimeError("a client did not answer within 10 s")
        elapsed = time.perf_counter() - started
        for p in publishers:
            p.put(b"end")
    finally:
        for child in children:
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
        session.close()
    return {
        "benchmark": "transport",
        "agents": agents,
        "steps": steps,
        "steps_per_s": steps / elapsed,
        "ms_per_step": 1e3 * elapsed / steps,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=8)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--client", nargs=2, metavar=("ENDPOINT", "AGENT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.client:
        client(args.client[0], int(args.client[1]))
        return
    out = run(args.agents, args.steps)
    if args.json:
        print(json.dumps(out))
        return
    print("transport floor: lockstep round trip over zenoh on loopback, no work, 400-byte messages")
    rate, step_ms = out["steps_per_s"], out["ms_per_step"]
    print(f"  N={out['agents']}: {rate:.0f} steps/s ({step_ms:.3f} ms per step)")


if __name__ == "__main__":
    main()
