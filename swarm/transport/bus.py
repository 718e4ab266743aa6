"""The transport seam: a small Bus protocol and its in-memory implementation
(docs/architecture.md, "Roles and the bus").

Every process talks to the others through :class:`Bus` only. The zenoh implementation lives in
its own module (the only one that imports zenoh); :class:`InMemoryBus` drives the same code in
tests and in the single-process runner (``swarm sim``).

Key expressions follow zenoh: a key is a ``/``-separated list of non-empty chunks; in a
subscription, ``*`` matches exactly one chunk and ``**`` matches zero or more chunks.
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from swarm.core.messages import Message, encode

__all__ = [
    "Bus",
    "Callback",
    "InMemoryBus",
    "Publisher",
    "Subscription",
    "check_key",
    "check_key_expr",
    "key_matches",
]

_log = logging.getLogger(__name__)

Callback = Callable[[str, bytes], None]
"""Called with (concrete key, payload) for every matching publication."""


@runtime_checkable
class Subscription(Protocol):
    def close(self) -> None:
        """Stop receiving. Idempotent."""
        ...


@runtime_checkable
class Bus(Protocol):
    def publish(self, key: str, payload: bytes) -> None:
        """Publish ``payload`` on the concrete ``key``."""
        ...

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        """Call ``callback(key, payload)`` for every publication whose key matches ``key_expr``."""
        ...

    def close(self) -> None:
        """Close every subscription and the bus. Idempotent."""
        ...


def _chunks(text: str, what: str) -> list[str]:
    chunks = text.split("/")
    if any(c == "" for c in chunks):
        raise ValueError(f"invalid {what} {text!r}: empty chunk (leading, trailing or '//')")
    return chunks


def check_key(key: str) -> list[str]:
    """Split a concrete key into chunks; raise ValueError if it is empty or holds a wildcard."""
    chunks = _chunks(key, "key")
    if any("*" in c for c in chunks):
        raise ValueError(f"invalid key {key!r}: a published key cannot contain '*'")
    return chunks


def check_key_expr(key_expr: str) -> list[str]:
    """Split a key expression into chunks; '*' and '**' are only allowed as whole chunks."""
    chunks = _chunks(key_expr, "key expression")
    for c in chunks:
        if "*" in c and c not in ("*", "**"):
            raise ValueError(
                f"invalid key expression {key_expr!r}: chunk {c!r} (only '*' or '**' as a chunk)"
            )
    return chunks


def _match_chunks(pattern: list[str], key: list[str]) -> bool:
    # Wildcard matching with single backtracking point: '**' plays the role of glob '*',
    # '*' that of glob '?'. Backtracking to the latest '**' is enough because any earlier '**'
    # can absorb whatever a later one would have: O(len(pattern) * len(key)) in the worst case.
    p = k = 0
    star_p = -1
    star_k = 0
    while k < len(key):
        if p < len(pattern) and pattern[p] == "**":
            star_p, star_k = p, k
            p += 1
        elif p < len(pattern) and (pattern[p] == "*" or pattern[p] == key[k]):
            p += 1
            k += 1
        elif star_p >= 0:
            star_k += 1
            p, k = star_p + 1, star_k
        else:
            return False
    while p < len(pattern) and pattern[p] == "**":
        p += 1
    return p == len(pattern)


def key_matches(key_expr: str, key: str) -> bool:
    """True if the concrete ``key`` is matched by ``key_expr`` (zenoh semantics).

    ``*`` matches exactly one chunk, ``**`` zero or more: ``a/**`` matches ``a`` and ``a/b/c``;
    ``a/**/c`` matches ``a/c`` and ``a/b/x/c``; ``a/*/c`` matches ``a/b/c`` only. Raises
    ValueError for a malformed expression or key.
    """
    return _match_chunks(check_key_expr(key_expr), check_key(key))


class _MemorySubscription:
    def __init__(self, bus: InMemoryBus, key_expr: str, callback: Callback) -> None:
        self.key_expr = key_expr
        self.pattern = check_key_expr(key_expr)
        self.callback = callback
        self.closed = False
        self._bus = bus

    def close(self) -> None:
        self._bus._remove(self)


class InMemoryBus:
    """A synchronous, deterministic, in-process :class:`Bus`.

    Delivery: ``publish()`` delivers to every matching open subscription, in subscription order,
    before it returns. A publish made from inside a callback (re-entrant) is *queued*: it is
    delivered after the message being delivered has reached every subscriber, and before the
    outermost ``publish()`` returns. Every subscriber therefore sees all messages in the one
    global publish order (breadth-first, FIFO), never a reaction before its cause.

    A callback that raises is logged and counted in ``callback_errors``; delivery continues to
    the other subscribers. A subscription closed during a delivery receives nothing more, not
    even the message in flight; one opened during a delivery receives the next message.

    Thread safety: one re-entrant lock is held for the whole of a delivery, so publishes from
    several threads are serialised (each delivered completely, in lock order). A callback must
    therefore not block waiting for another thread that publishes on the same bus.
    """

    def __init__(self) -> None:
        self.published = 0
        """Number of publish() calls accepted."""
        self.delivered = 0
        """Number of callback invocations (successful or not)."""
        self.callback_errors = 0
        """Number of callbacks that raised."""
        self._subs: list[_MemorySubscription] = []
        self._routes: dict[str, tuple[_MemorySubscription, ...]] = {}
        """Matching subscriptions per key, in subscription order (cleared when they change)."""
        self._queue: deque[tuple[str, bytes]] = deque()
        self._lock = threading.RLock()
        self._draining = False
        self._closed = False

    @property
    def closed(self) -> bool:
        return self._closed

    def publish(self, key: str, payload: bytes) -> None:
        check_key(key)
        with self._lock:
            if self._closed:
                raise RuntimeError("publish on a closed bus")
            self.published += 1
            self._queue.append((key, bytes(payload)))
            if self._draining:
                return
            self._draining = True
            try:
                while self._queue:
                    self._deliver(*self._queue.popleft())
            finally:
                # Only reached with a non-empty queue if a BaseException (KeyboardInterrupt)
                # escaped a callback: drop the rest rather than deliver it on some later publish.
                self._queue.clear()
                self._draining = False

    def _deliver(self, key: str, payload: bytes) -> None:
        route = self._routes.get(key)
        if route is None:
            chunks = key.split("/")
            route = tuple(s for s in self._subs if _match_chunks(s.pattern, chunks))
            self._routes[key] = route
        for sub in route:
            if sub.closed:
                continue
            self.delivered += 1
            try:
                sub.callback(key, payload)
            except Exception:
                self.callback_errors += 1
                _log.exception("subscriber %r raised on key %r", sub.key_expr, key)

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        sub = _MemorySubscription(self, key_expr, callback)
        with self._lock:
            if self._closed:
                raise RuntimeError("subscribe on a closed bus")
            self._subs.append(sub)
            self._routes.clear()
        return sub

    def _remove(self, sub: _MemorySubscription) -> None:
        with self._lock:
            sub.closed = True
            if sub in self._subs:
                self._subs.remove(sub)
                self._routes.clear()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            for sub in self._subs:
                sub.closed = True
            self._subs.clear()
            self._routes.clear()

    def __enter__(self) -> InMemoryBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Publisher:
    """A named publisher: hands out its per-publisher sequence numbers and sends messages.

    The caller builds each message with ``publisher=pub.publisher`` and ``seq=pub.next_seq()``;
    :meth:`send` encodes and publishes it unchanged.
    """

    def __init__(self, bus: Bus, publisher: str) -> None:
        self.bus = bus
        self.publisher = publisher
        self._seq = 0
        self._lock = threading.Lock()

    def next_seq(self) -> int:
        """0, 1, 2, ... (thread-safe)."""
        with self._lock:
            seq = self._seq
            self._seq += 1
        return seq

    def send(self, key: str, message: Message) -> None:
        self.bus.publish(key, encode(message))
