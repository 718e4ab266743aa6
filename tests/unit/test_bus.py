"""The Bus seam: key matching and the in-memory bus."""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from functools import cache

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm.core import keys
from swarm.core.messages import Clock, Command, decode
from swarm.transport.bus import Bus, InMemoryBus, Publisher, Subscription, key_matches

# -- key matching ----------------------------------------------------------------------------

MATCHES = [
    ("a", "a", True),
    ("a", "b", False),
    ("a/b", "a/b", True),
    ("a/b", "a", False),
    ("a", "a/b", False),
    ("a/b", "a/bc", False),
    ("*", "a", True),
    ("*", "a/b", False),
    ("a/*", "a/b", True),
    ("a/*", "a", False),
    ("a/*", "a/b/c", False),
    ("a/*/c", "a/b/c", True),
    ("a/*/c", "a/c", False),
    ("*/*", "a/b", True),
    ("**", "a", True),
    ("**", "a/b/c", True),
    ("a/**", "a", True),
    ("a/**", "a/b", True),
    ("a/**", "a/b/c/d", True),
    ("a/**", "b/a", False),
    ("a/**", "ab", False),
    ("**/c", "c", True),
    ("**/c", "a/b/c", True),
    ("**/c", "a/b/c/d", False),
    ("a/**/c", "a/c", True),
    ("a/**/c", "a/b/c", True),
    ("a/**/c", "a/b/x/c", True),
    ("a/**/c", "a/b/x/d", False),
    ("a/**/c", "a/c/c/c", True),
    ("a/**/c/d", "a/c/x/c/d", True),
    ("a/**/c/d", "a/c/d/c", False),
    ("a/**/*", "a", False),
    ("a/**/*", "a/b", True),
    ("a/**/*/c", "a/b/c", True),
    ("a/**/*/c", "a/c", False),
    ("**/b/**", "b", True),
    ("**/b/**", "a/b/c", True),
    ("**/b/**", "a/c", False),
    ("a/**/**/b", "a/b", True),
    ("swarm/r/**", "swarm/r/agent/1/cmd", True),
    ("swarm/r/**", "swarm/r2/agent/1/cmd", False),
    ("swarm/r/agent/*/cmd", "swarm/r/agent/12/cmd", True),
    ("swarm/r/agent/*/cmd", "swarm/r/agent/12/plan", False),
]


@pytest.mark.parametrize(("key_expr", "key", "expected"), MATCHES)
def test_key_matches_table(key_expr: str, key: str, expected: bool) -> None:
    assert key_matches(key_expr, key) is expected


def _reference(pattern: tuple[str, ...], key: tuple[str, ...]) -> bool:
    """Plain recursive definition of the semantics, exponential but obviously right."""

    @cache
    def go(p: int, k: int) -> bool:
        if p == len(pattern):
            return k == len(key)
        if pattern[p] == "**":
            return any(go(p + 1, j) for j in range(k, len(key) + 1))
        if k == len(key):
            return False
        return (pattern[p] in ("*", key[k])) and go(p + 1, k + 1)

    return go(0, 0)


@settings(max_examples=500, deadline=None)
@given(
    pattern=st.lists(st.sampled_from(["a", "b", "*", "**"]), min_size=1, max_size=7),
    key=st.lists(st.sampled_from(["a", "b"]), min_size=1, max_size=7),
)
def test_key_matches_agrees_with_reference(pattern: list[str], key: list[str]) -> None:
    assert key_matches("/".join(pattern), "/".join(key)) is _reference(tuple(pattern), tuple(key))


@pytest.mark.parametrize("key_expr", ["", "/a", "a/", "a//b", "a*", "a/*b", "***"])
def test_invalid_key_expressions(key_expr: str) -> None:
    with pytest.raises(ValueError):
        key_matches(key_expr, "a")
    with pytest.raises(ValueError):
        InMemoryBus().subscribe(key_expr, lambda k, p: None)


@pytest.mark.parametrize("key", ["", "/a", "a/", "a//b", "a/*", "**", "a/b*"])
def test_invalid_published_keys(key: str) -> None:
    bus = InMemoryBus()
    with pytest.raises(ValueError):
        bus.publish(key, b"")
    assert bus.published == 0


@settings(max_examples=30, deadline=None)
@given(run_id=st.from_regex(r"[A-Za-z0-9_-]{1,64}", fullmatch=True), agent=st.integers(0, 999))
def test_run_keys_match_run_expressions(run_id: str, agent: int) -> None:
    run_keys = [
        keys.clock(run_id),
        keys.truth(run_id),
        keys.events(run_id),
        keys.sensors(run_id, agent),
        keys.command(run_id, agent),
        keys.plan(run_id, agent),
        keys.telemetry(run_id, agent),
    ]
    for key in run_keys:
        assert key_matches(keys.all_keys(run_id), key)
        assert not key_matches(keys.all_keys(run_id + "x"), key)
        assert key_matches(keys.commands(run_id), key) is (key == keys.command(run_id, agent))


# -- in-memory bus ---------------------------------------------------------------------------

Log = list[tuple[str, str, bytes]]


def test_in_memory_bus_is_a_bus() -> None:
    bus = InMemoryBus()
    assert isinstance(bus, Bus)
    assert isinstance(bus.subscribe("a", lambda k, p: None), Subscription)


def test_delivery_order() -> None:
    bus = InMemoryBus()
    log: Log = []

    def logger(name: str) -> Callable[[str, bytes], None]:
        return lambda key, payload: log.append((name, key, payload))

    for name, expr in [("all", "**"), ("a_any", "a/*"), ("ab", "a/b"), ("none", "z")]:
        bus.subscribe(expr, logger(name))
    bus.publish("a/b", b"1")
    bus.publish("a/c", b"2")
    bus.publish("x", b"3")
    bus.publish("a/b", b"4")
    assert log == [
        ("all", "a/b", b"1"),
        ("a_any", "a/b", b"1"),
        ("ab", "a/b", b"1"),
        ("all", "a/c", b"2"),
        ("a_any", "a/c", b"2"),
        ("all", "x", b"3"),
        ("all", "a/b", b"4"),
        ("a_any", "a/b", b"4"),
        ("ab", "a/b", b"4"),
    ]
    assert bus.published == 4
    assert bus.delivered == len(log)


def test_same_callback_subscribed_twice_gets_two_deliveries() -> None:
    bus = InMemoryBus()
    got: list[str] = []
    bus.subscribe("a", lambda k, p: got.append(k))
    bus.subscribe("**", lambda k, p: got.append(k))
    bus.publish("a", b"")
    assert got == ["a", "a"]


def test_published_counts_every_publish() -> None:
    bus = InMemoryBus()
    bus.publish("nobody/listens", b"")
    assert bus.published == 1
    bus.subscribe("a", lambda k, p: bus.publish("b", p))
    bus.publish("a", b"")
    assert bus.published == 3
    assert bus.delivered == 1


def test_reentrant_publish_is_queued_fifo() -> None:
    """A reaction is delivered after its cause has reached every subscriber."""
    bus = InMemoryBus()
    log: list[tuple[str, str]] = []

    def first(key: str, payload: bytes) -> None:
        log.append(("first", key))
        if key == "ping":
            bus.publish("pong", b"")
            log.append(("first", "published pong"))

    bus.subscribe("**", first)
    bus.subscribe("**", lambda k, p: log.append(("second", k)))
    bus.publish("ping", b"")
    log.append(("outer", "returned"))
    assert log == [
        ("first", "ping"),
        ("first", "published pong"),  # the inner publish returned before delivering
        ("second", "ping"),
        ("first", "pong"),
        ("second", "pong"),
        ("outer", "returned"),  # ... but the outer one returns after everything is delivered
    ]


def test_long_reentrant_chain_does_not_recurse() -> None:
    bus = InMemoryBus()
    seen: list[int] = []

    def relay(key: str, payload: bytes) -> None:
        n = int(payload)
        seen.append(n)
        if n < 5000:
            bus.publish("n", str(n + 1).encode())

    bus.subscribe("n", relay)
    bus.publish("n", b"0")
    assert seen == list(range(5001))
    assert bus.published == 5001
    assert bus.callback_errors == 0


def test_raising_callback_is_isolated(caplog: pytest.LogCaptureFixture) -> None:
    bus = InMemoryBus()
    got: list[bytes] = []

    def bad(key: str, payload: bytes) -> None:
        raise RuntimeError("boom")

    bus.subscribe("a", bad)
    bus.subscribe("a", lambda k, p: got.append(p))
    with caplog.at_level(logging.ERROR, logger="swarm.transport.bus"):
        bus.publish("a", b"1")
        bus.publish("a", b"2")
    assert got == [b"1", b"2"]
    assert bus.callback_errors == 2
    errors = [
        r for r in caplog.records if r.name == "swarm.transport.bus" and r.levelno == logging.ERROR
    ]
    assert len(errors) == 2
    assert errors[0].exc_info is not None and "boom" in str(errors[0].exc_info[1])


def test_close_subscription_mid_delivery() -> None:
    bus = InMemoryBus()
    got: list[tuple[str, bytes]] = []
    later: list[Subscription] = []

    def closer(key: str, payload: bytes) -> None:
        got.append(("closer", payload))
        later[0].close()

    bus.subscribe("a", closer)
    later.append(bus.subscribe("a", lambda k, p: got.append(("victim", p))))
    bus.publish("a", b"1")
    bus.publish("a", b"2")
    assert got == [("closer", b"1"), ("closer", b"2")]


def test_subscription_closing_itself_and_idempotent_close() -> None:
    bus = InMemoryBus()
    got: list[bytes] = []
    subs: list[Subscription] = []

    def once(key: str, payload: bytes) -> None:
        got.append(payload)
        subs[0].close()

    subs.append(bus.subscribe("a", once))
    bus.publish("a", b"1")
    bus.publish("a", b"2")
    subs[0].close()
    assert got == [b"1"]


def test_subscribe_mid_delivery_gets_next_message() -> None:
    bus = InMemoryBus()
    got: list[tuple[str, bytes]] = []

    def spawner(key: str, payload: bytes) -> None:
        if payload == b"1":
            bus.subscribe("a", lambda k, p: got.append(("new", p)))
            bus.publish("a", b"2")

    bus.subscribe("a", spawner)
    bus.publish("a", b"1")
    assert got == [("new", b"2")]


def test_bus_close() -> None:
    bus = InMemoryBus()
    got: list[bytes] = []
    sub = bus.subscribe("**", lambda k, p: got.append(p))
    bus.publish("a", b"1")
    bus.close()
    bus.close()
    assert bus.closed
    with pytest.raises(RuntimeError):
        bus.publish("a", b"2")
    with pytest.raises(RuntimeError):
        bus.subscribe("a", lambda k, p: None)
    sub.close()
    assert got == [b"1"]
    assert bus.published == 1


def test_close_from_inside_a_callback_drops_queued_deliveries() -> None:
    bus = InMemoryBus()
    got: list[str] = []

    def closer(key: str, payload: bytes) -> None:
        got.append(key)
        if key == "a":
            bus.publish("b", b"")
            bus.close()

    bus.subscribe("**", closer)
    bus.publish("a", b"")
    assert got == ["a"]
    assert bus.callback_errors == 0


def test_publish_from_threads() -> None:
    bus = InMemoryBus()
    got: list[tuple[str, int]] = []
    inside = [0]
    overlaps = [0]

    def callback(key: str, payload: bytes) -> None:
        inside[0] += 1
        if inside[0] != 1:
            overlaps[0] += 1
        got.append((key, int(payload)))
        inside[0] -= 1

    bus.subscribe("t/*", callback)
    n_threads, n = 4, 500
    barrier = threading.Barrier(n_threads)

    def worker(i: int) -> None:
        barrier.wait()
        for j in range(n):
            bus.publish(f"t/{i}", str(j).encode())

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(n_threads)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert bus.published == n_threads * n
    assert len(got) == n_threads * n
    assert overlaps[0] == 0
    for i in range(n_threads):
        assert [j for key, j in got if key == f"t/{i}"] == list(range(n))


# -- publisher -------------------------------------------------------------------------------


def test_publisher_sequence_and_send() -> None:
    bus = InMemoryBus()
    got: list[tuple[str, bytes]] = []
    bus.subscribe(keys.all_keys("r"), lambda k, p: got.append((k, p)))
    pub = Publisher(bus, "world")
    assert pub.publisher == "world"
    assert [pub.next_seq() for _ in range(3)] == [0, 1, 2]
    clock = Clock(publisher=pub.publisher, step=0, seq=pub.next_seq(), t_s=0.0, state="running")
    cmd = Command(publisher=pub.publisher, step=0, seq=pub.next_seq(), agent=1, u_mps2=(1, 2, 3))
    pub.send(keys.clock("r"), clock)
    pub.send(keys.command("r", 1), cmd)
    assert [k for k, _ in got] == [keys.clock("r"), keys.command("r", 1)]
    assert decode(got[0][1], Clock) == clock
    assert decode(got[1][1], Command) == cmd
    assert (clock.seq, cmd.seq) == (3, 4)
    assert bus.published == 2


def test_publisher_sequence_is_thread_safe() -> None:
    pub = Publisher(InMemoryBus(), "p")
    seqs: list[list[int]] = [[] for _ in range(4)]

    def worker(i: int) -> None:
        for _ in range(1000):
            seqs[i].append(pub.next_seq())

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(s for part in seqs for s in part) == list(range(4000))
    assert all(part == sorted(part) for part in seqs)


# -- presence (liveliness tokens), the semantics of zenoh's --------------------------------


def _watch(bus: InMemoryBus, key_expr: str) -> list[tuple[str, bool]]:
    seen: list[tuple[str, bool]] = []
    bus.watch_alive(key_expr, lambda key, alive: seen.append((key, alive)))
    return seen


def test_a_watcher_sees_tokens_that_already_exist_and_new_ones() -> None:
    bus = InMemoryBus()
    bus.declare_alive("swarm/r/agent/1/alive")
    bus.declare_alive("swarm/r/world/alive")
    seen = _watch(bus, "swarm/r/agent/*/alive")
    assert seen == [("swarm/r/agent/1/alive", True)]
    bus.declare_alive("swarm/r/agent/2/alive")
    assert seen[-1] == ("swarm/r/agent/2/alive", True)
    assert len(seen) == 2


def test_an_undeclared_token_disappears_once() -> None:
    bus = InMemoryBus()
    seen = _watch(bus, "swarm/r/**")
    token = bus.declare_alive("swarm/r/agent/1/alive")
    token.undeclare()
    token.undeclare()  # idempotent
    assert seen == [("swarm/r/agent/1/alive", True), ("swarm/r/agent/1/alive", False)]
    later = _watch(bus, "swarm/r/**")
    assert later == []  # gone: a new watcher does not see it


def test_a_closed_bus_takes_its_tokens_with_it() -> None:
    owner = InMemoryBus()
    seen = _watch(owner, "a/**")
    owner.declare_alive("a/x")
    owner.close()
    assert seen == [("a/x", True), ("a/x", False)]


def test_a_stopped_watch_hears_nothing_more() -> None:
    bus = InMemoryBus()
    seen: list[tuple[str, bool]] = []
    watch = bus.watch_alive("a/*", lambda key, alive: seen.append((key, alive)))
    watch.close()
    bus.declare_alive("a/b")
    assert seen == []


def test_presence_changes_from_a_callback_are_queued_in_order() -> None:
    bus = InMemoryBus()
    order: list[str] = []

    def on_data(_key: str, _payload: bytes) -> None:
        bus.declare_alive("a/alive")
        order.append("data seen")

    bus.subscribe("a/data", on_data)
    bus.watch_alive("a/alive", lambda _k, alive: order.append(f"alive={alive}"))
    bus.publish("a/data", b"x")
    assert order == ["data seen", "alive=True"]


def test_routes_keep_subscription_order_across_exact_and_wildcard_changes() -> None:
    """Subscriptions without a wildcard are filed by key (swarm/transport/bus.py, _KeyIndex):
    delivery still follows subscription order, and a route changes with each subscription made
    or closed on its key or by a wildcard, between publications."""
    bus = InMemoryBus()
    log: list[str] = []

    def logger(name: str) -> Callable[[str, bytes], None]:
        return lambda _key, _payload: log.append(name)

    first = bus.subscribe("a/b", logger("exact1"))
    bus.subscribe("a/*", logger("wild"))
    bus.subscribe("a/b", logger("exact2"))
    bus.publish("a/b", b"1")
    assert log == ["exact1", "wild", "exact2"]
    log.clear()
    first.close()
    late = bus.subscribe("**", logger("all"))
    bus.subscribe("a/c", logger("other key"))
    bus.publish("a/b", b"2")
    assert log == ["wild", "exact2", "all"]
    log.clear()
    late.close()
    bus.publish("a/b", b"3")
    bus.publish("a/c", b"4")
    assert log == ["wild", "exact2", "wild", "other key"]


def test_a_new_watcher_sees_the_present_tokens_of_its_key_or_pattern() -> None:
    bus = InMemoryBus()
    tokens = [bus.declare_alive(k) for k in ("r/agent/2/alive", "r/agent/1/alive", "r/world")]
    bus.declare_alive("r/agent/2/alive")  # a second token on one key: one appearance
    seen: list[tuple[str, str, bool]] = []
    bus.watch_alive("r/agent/*/alive", lambda k, a: seen.append(("wild", k, a)))
    bus.watch_alive("r/world", lambda k, a: seen.append(("exact", k, a)))
    bus.watch_alive("r/nothing", lambda k, a: seen.append(("none", k, a)))
    assert seen == [
        ("wild", "r/agent/2/alive", True),
        ("wild", "r/agent/1/alive", True),
        ("exact", "r/world", True),
    ]
    seen.clear()
    tokens[0].undeclare()  # agent 2 still has its second token
    tokens[2].undeclare()
    assert seen == [("exact", "r/world", False)]
