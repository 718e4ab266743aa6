"""The transport seam: a small Bus protocol and its in-memory implementation
(docs/architecture.md, "Roles and the bus").

Every process talks to the others through :class:`Bus` only. The zenoh implementation lives in
its own module (the only one that imports zenoh); :class:`InMemoryBus` drives the same code in
tests and in the single-process runner (``swarm sim``).

Key expressions follow zenoh: a key is a ``/``-separated list of non-empty chunks; in a
subscription, ``*`` matches exactly one chunk and ``**`` matches zero or more chunks.

Presence follows zenoh's liveliness tokens (docs/architecture.md, "Roles and the bus"): a process
declares a token on a key for as long as it is up; a watcher is told of every matching token
that exists when it starts watching and of every later appearance and disappearance - a token
disappears when it is undeclared or when the bus that declared it closes (over zenoh: when its
process dies).
"""

from __future__ import annotations

import itertools
import logging
import threading
from collections import deque
from collections.abc import Callable
from typing import Generic, Protocol, TypeVar, runtime_checkable

from swarm.core.messages import Message, encode

__all__ = [
    "AliveToken",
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

Callback = Callable[[str, bytes], object]
"""Called with (concrete key, payload) for every matching publication; its result is ignored."""

AliveCallback = Callable[[str, bool], None]
"""Called with (concrete key, alive) for every appearance or disappearance of a matching token."""


@runtime_checkable
class Subscription(Protocol):
    def close(self) -> None:
        """Stop receiving. Idempotent."""
        ...


@runtime_checkable
class AliveToken(Protocol):
    def undeclare(self) -> None:
        """Withdraw the token (watchers see it disappear). Idempotent."""
        ...


@runtime_checkable
class Bus(Protocol):
    def publish(self, key: str, payload: bytes) -> None:
        """Publish ``payload`` on the concrete ``key``."""
        ...

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        """Call ``callback(key, payload)`` for every publication whose key matches ``key_expr``."""
        ...

    def declare_alive(self, key: str) -> AliveToken:
        """Declare a presence token on the concrete ``key`` until it is undeclared or the bus
        closes."""
        ...

    def watch_alive(self, key_expr: str, on_change: AliveCallback) -> Subscription:
        """Call ``on_change(key, alive)`` for every matching token: those that exist now
        (``alive=True``), then each appearance and disappearance."""
        ...

    def close(self) -> None:
        """Close every subscription, undeclare every token, close the bus. Idempotent."""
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


class _Interest(Protocol):
    """A subscription or a watch, as :class:`_KeyIndex` files it."""

    pattern: list[str]
    order: int


_I = TypeVar("_I", bound=_Interest)


class _KeyIndex(Generic[_I]):
    """Subscriptions (or watches) by key expression, for the keys they match in the order
    they were made (the bus's delivery order). One without a wildcard is filed under its key,
    so finding the matches of a key costs a look-up plus a scan of the wildcard ones only: a
    swarm of N agents, each subscribing to its own keys, routes in O(N) instead of O(N^2)."""

    def __init__(self) -> None:
        self._exact: dict[str, dict[_I, None]] = {}
        self._wild: dict[_I, None] = {}

    @staticmethod
    def _exact_key(item: _I) -> str | None:
        pattern = item.pattern
        return None if any(c in ("*", "**") for c in pattern) else "/".join(pattern)

    def add(self, item: _I) -> str | None:
        """File ``item``; returns its key when it has no wildcard (only that key's matches
        change), None otherwise (any key's may)."""
        key = self._exact_key(item)
        if key is None:
            self._wild[item] = None
        else:
            self._exact.setdefault(key, {})[item] = None
        return key

    def remove(self, item: _I) -> tuple[bool, str | None]:
        """Unfile ``item``: (whether it was filed, its key or None as :meth:`add`)."""
        key = self._exact_key(item)
        bucket = self._wild if key is None else self._exact.get(key, {})
        if item not in bucket:
            return False, key
        del bucket[item]
        if key is not None and not bucket:
            del self._exact[key]
        return True, key

    def matching(self, key: str) -> list[_I]:
        """Every filed item whose expression matches the concrete ``key``, oldest first."""
        exact = list(self._exact.get(key, ()))
        chunks = key.split("/")
        wild = [w for w in self._wild if _match_chunks(w.pattern, chunks)]
        if not wild:
            return exact
        if not exact:
            return wild
        return sorted(exact + wild, key=lambda item: item.order)

    def items(self) -> list[_I]:
        every = [i for bucket in self._exact.values() for i in bucket] + list(self._wild)
        return sorted(every, key=lambda item: item.order)

    def clear(self) -> None:
        self._exact.clear()
        self._wild.clear()


_ORDER = itertools.count()
"""Creation order of subscriptions and watches (their delivery order)."""


class _MemorySubscription:
    def __init__(self, bus: InMemoryBus, key_expr: str, callback: Callback) -> None:
        self.key_expr = key_expr
        self.pattern = check_key_expr(key_expr)
        self.callback = callback
        self.closed = False
        self.order = next(_ORDER)
        self._bus = bus

    def close(self) -> None:
        self._bus._remove(self)


class _MemoryWatch:
    def __init__(self, bus: InMemoryBus, key_expr: str, on_change: AliveCallback) -> None:
        self.key_expr = key_expr
        self.pattern = check_key_expr(key_expr)
        self.on_change = on_change
        self.closed = False
        self.order = next(_ORDER)
        self._bus = bus

    def close(self) -> None:
        self._bus._unwatch(self)


class _MemoryToken:
    def __init__(self, bus: InMemoryBus, key: str) -> None:
        self.key = key
        self.undeclared = False
        self._bus = bus

    def undeclare(self) -> None:
        self._bus._undeclare(self)


class InMemoryBus:
    """A synchronous, deterministic, in-process :class:`Bus`.

    Delivery: ``publish()`` delivers to every matching open subscription, in subscription order,
    before it returns. A publish made from inside a callback (re-entrant) is *queued*: it is
    delivered after the message being delivered has reached every subscriber, and before the
    outermost ``publish()`` returns. Every subscriber therefore sees all messages in the one
    global publish order (breadth-first, FIFO), never a reaction before its cause.

    Presence: a token's appearance or disappearance is delivered to the matching watchers in the
    same global order as publications (queued likewise when it happens inside a callback). Two
    tokens on one key show as two appearances and one disappearance, when the last one goes.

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
        self._subs: _KeyIndex[_MemorySubscription] = _KeyIndex()
        self._routes: dict[str, tuple[_MemorySubscription, ...]] = {}
        """Matching subscriptions per key, in subscription order (a key's entry goes when a
        subscription on it changes; every entry when a wildcard one does)."""
        self._queue: deque[tuple[str, bytes | bool]] = deque()
        """Pending deliveries: (key, payload) of a publication, or (key, alive) of a token."""
        self._watches: _KeyIndex[_MemoryWatch] = _KeyIndex()
        self._tokens: list[_MemoryToken] = []
        self._token_keys: dict[str, int] = {}
        """Tokens per key, keys in the order of their first declaration."""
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
            self._enqueue(key, bytes(payload))

    def _enqueue(self, key: str, item: bytes | bool) -> None:
        """Queue a delivery and, unless one is under way, deliver until the queue is empty
        (called with the lock held)."""
        self._queue.append((key, item))
        if self._draining:
            return
        self._draining = True
        try:
            while self._queue:
                key, item = self._queue.popleft()
                if isinstance(item, bool):
                    self._deliver_presence(key, item)
                else:
                    self._deliver(key, item)
        finally:
            # Only reached with a non-empty queue if a BaseException (KeyboardInterrupt)
            # escaped a callback: drop the rest rather than deliver it on some later publish.
            self._queue.clear()
            self._draining = False

    def _deliver_presence(self, key: str, alive: bool) -> None:
        for watch in self._watches.matching(key):
            if watch.closed:
                continue
            self.delivered += 1
            try:
                watch.on_change(key, alive)
            except Exception:
                self.callback_errors += 1
                _log.exception("presence watcher %r raised on key %r", watch.key_expr, key)

    def _deliver(self, key: str, payload: bytes) -> None:
        route = self._routes.get(key)
        if route is None:
            route = self._routes[key] = tuple(self._subs.matching(key))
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
            self._forget_routes(self._subs.add(sub))
        return sub

    def _forget_routes(self, key: str | None) -> None:
        """The routes a subscription change touches: its key's, or all for a wildcard."""
        if key is None:
            self._routes.clear()
        else:
            self._routes.pop(key, None)

    def _remove(self, sub: _MemorySubscription) -> None:
        with self._lock:
            sub.closed = True
            filed, key = self._subs.remove(sub)
            if filed:
                self._forget_routes(key)

    def declare_alive(self, key: str) -> AliveToken:
        check_key(key)
        token = _MemoryToken(self, key)
        with self._lock:
            if self._closed:
                raise RuntimeError("declare_alive on a closed bus")
            self._tokens.append(token)
            self._token_keys[key] = self._token_keys.get(key, 0) + 1
            self._enqueue(key, True)
        return token

    def _undeclare(self, token: _MemoryToken) -> None:
        with self._lock:
            if token.undeclared:
                return
            token.undeclared = True
            self._tokens.remove(token)
            left = self._token_keys[token.key] - 1
            if left:
                self._token_keys[token.key] = left
            else:
                del self._token_keys[token.key]
                self._enqueue(token.key, False)

    def watch_alive(self, key_expr: str, on_change: AliveCallback) -> Subscription:
        watch = _MemoryWatch(self, key_expr, on_change)
        with self._lock:
            if self._closed:
                raise RuntimeError("watch_alive on a closed bus")
            self._watches.add(watch)
            # The present tokens, once a key, in the order their keys were first declared.
            exact = "/".join(watch.pattern) if "*" not in watch.key_expr else None
            if exact is not None:
                if exact in self._token_keys:
                    self._deliver_history(watch, exact)
            else:
                for key in list(self._token_keys):
                    if _match_chunks(watch.pattern, key.split("/")):
                        self._deliver_history(watch, key)
        return watch

    def _deliver_history(self, watch: _MemoryWatch, key: str) -> None:
        """The history of a new watcher: delivered to it alone, at once (zenoh's history=True)."""
        self.delivered += 1
        try:
            watch.on_change(key, True)
        except Exception:
            self.callback_errors += 1
            _log.exception("presence watcher %r raised on key %r", watch.key_expr, key)

    def _unwatch(self, watch: _MemoryWatch) -> None:
        with self._lock:
            watch.closed = True
            self._watches.remove(watch)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            # Its tokens go first, so that the watchers see them disappear (an owner that
            # closes, as zenoh's session close).
            for token in list(self._tokens):
                self._undeclare(token)
            self._closed = True
            for watch in self._watches.items():
                watch.closed = True
            self._watches.clear()
            for sub in self._subs.items():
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
