"""A rogue process for tests/integration/test_secure.py: it knows zenoh and the standard
library, nothing of the project (a test checks its imports), and tries to join a run, publish on
keys it was not granted and listen to keys it was not granted (docs/security.md, "Threat
model").

    python rogue_injector.py --connect tls/127.0.0.1:PORT --ca ca.crt [--cert C --key K]
        --put KEY[=HEX] ... [--listen KEY ...] [--seconds S]

It puts on every ``--put`` key (the payload HEX, decoded; default ``rogue``) every 5 ms until
``--seconds`` pass or SIGTERM/SIGINT, then prints one JSON line: whether it connected (and the
error if not), how many puts it made, and how many samples it heard on each ``--listen`` key.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

import zenoh


def _config(args: argparse.Namespace) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("connect/timeout_ms", str(int(args.connect_timeout * 1000)))
    conf.insert_json5("connect/exit_on_failure", "true")
    # retry often (zenoh's default back-off grows to seconds: a short run would be over)
    conf.insert_json5(
        "connect/retry",
        '{"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 1.5}',
    )
    tls: dict[str, object] = {"root_ca_certificate": args.ca}
    if args.cert:
        tls.update(
            {
                "enable_mtls": True,
                "connect_certificate": args.cert,
                "connect_private_key": args.key,
            }
        )
    conf.insert_json5("transport/link/tls", json.dumps(tls))
    return conf


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--connect", required=True)
    parser.add_argument("--ca", required=True)
    parser.add_argument("--cert")
    parser.add_argument("--key")
    parser.add_argument("--put", action="append", default=[])
    parser.add_argument("--listen", action="append", default=[])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--connect-timeout", type=float, default=3.0)
    args = parser.parse_args()
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    puts_asked = [spec.partition("=") for spec in args.put]
    heard = {key: 0 for key in args.listen}
    lock = threading.Lock()
    opened: list[zenoh.Session] = []
    failed: list[str] = []

    def connect() -> None:
        try:
            opened.append(zenoh.open(_config(args)))
        except Exception as exc:  # what a rogue without the right certificate meets
            failed.append(str(exc))

    # Off the main thread: a signal while zenoh is still trying must still get an answer.
    opener = threading.Thread(target=connect, daemon=True)
    opener.start()
    while opener.is_alive() and not stop.is_set():
        opener.join(0.05)
    if not opened:
        error = failed[0] if failed else "stopped before it could connect"
        print(json.dumps({"connected": False, "error": error, "puts": 0, "heard": heard}))
        return 0
    session = opened[0]

    def listener(key: str) -> object:
        def on_sample(_sample: zenoh.Sample) -> None:
            with lock:
                heard[key] += 1

        return session.declare_subscriber(key, on_sample)

    subscribers = [listener(key) for key in args.listen]
    publishers = [
        (session.declare_publisher(key), bytes.fromhex(hexed) or b"rogue")
        for key, _eq, hexed in puts_asked
    ]
    print("connected", flush=True)
    puts = 0
    deadline = time.monotonic() + args.seconds
    while not stop.is_set() and time.monotonic() < deadline:
        for pub, payload in publishers:
            pub.put(payload)
            puts += 1
        stop.wait(0.005)
    with lock:
        result = {"connected": True, "error": "", "puts": puts, "heard": dict(heard)}
    del subscribers
    session.close()
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
