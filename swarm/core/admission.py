"""What a receiver admits from the bus, in an open (unauthenticated) run (docs/admission.md).

Every receiver - the world for commands, an agent for its sensor bundle and its neighbours'
plans, the recorder and the offline analysis for everything - applies the same rules, each an
integer comparison or a dictionary look-up on a message it has decoded anyway:

- **publisher vs key** (:func:`publisher_may_send`): ``world/*`` and ``agent/<i>/sensors`` come
  from the world only; ``agent/<i>/{cmd,plan,telemetry,faults}`` from agent i (any incarnation,
  ``agent/<i>~<n>``); ``events`` from the world, the launcher, the recorder or an agent.
- **content vs key**: the ``agent`` field of a message on ``agent/<i>/...`` is i (checked by the
  receivers).
- **steps within the receiver's clock**: the windows below; a step beyond them is rejected and
  counted, never adopted as the receiver's "now".
- **seq is for counting, never for admission**: one forged huge seq cannot lock a real sender
  out (:data:`SEQ_JUMP_MAX` bounds what the analysis trusts).
- **values bounded before use** (:func:`command_bound_mps2`): a huge input is rejected, not
  clipped.
- **conflicts**: a second, different message for the same key and step is a conflict: counted,
  the first kept, the run degraded (:data:`CONFLICT_KIND`).

Rejections are counted per key and reason (:class:`RejectionBook`, :data:`REASONS`) and
published as ``rejected_message`` events carrying the running count (``Event.reason``,
``Event.count``), at most one per key, reason and step.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from typing import Final, TypeAlias

__all__ = [
    "COMMANDS_LATE_KIND",
    "COMMANDS_MISSING_KIND",
    "COMMAND_BOUND_FACTOR",
    "CONFLICT_KIND",
    "LAUNCHER_PUBLISHER",
    "OTHER_KEYS",
    "PLAN_AHEAD_LOCKSTEP",
    "PLAN_AHEAD_REALTIME",
    "REALTIME_LATE_STEPS",
    "REANCHOR_BUNDLES",
    "REASONS",
    "RECORDER_PUBLISHER",
    "REJECTED_KIND",
    "SEQ_JUMP_MAX",
    "WORLD_PUBLISHER",
    "Detail",
    "LastPayloads",
    "RejectionBook",
    "agent_of_publisher",
    "command_bound_mps2",
    "detail_text",
    "publisher_may_send",
]

WORLD_PUBLISHER: Final = "world"
LAUNCHER_PUBLISHER: Final = "launcher"
RECORDER_PUBLISHER: Final = "recorder"

REJECTED_KIND: Final = "rejected_message"
"""The event kind of a rejection (its ``reason`` and running ``count`` in the event)."""
CONFLICT_KIND: Final = "message_conflict"
"""The event kind of a conflict: a second, different message for a key and step already
answered. It degrades the run (swarm/results/accumulate.py, ``DEGRADING_EVENTS``)."""

COMMANDS_LATE_KIND: Final = "commands_late"
"""The event kind, at the end of a realtime run, of an agent's commands applied one step or more
after the step they were made for (its ``count``; ``source``: the agent's command key)."""
COMMANDS_MISSING_KIND: Final = "commands_missing"
"""The event kind, at the end of a run, of the steps at which a live agent's command had not
arrived when the world integrated (its ``count``; ``source``: the agent's command key): the UAV
held its last input (docs/protocol.md, "A late, missing or bad command")."""

REASONS: Final = (
    "undecodable",  # not a valid message of the key's type (bad JSON, schema, non-finite)
    "foreign_key",  # not a message key of this run
    "impostor",  # a publisher that cannot send on this key
    "mismatch",  # the content names another agent than the key
    "out_of_bounds",  # a value beyond its bound (an input larger than command_bound_mps2)
    "far_future",  # a step beyond the receiver's window
    "stale",  # a step before the receiver's window, or older than one already accepted
    "duplicate",  # the same message again (harmless)
    "conflict",  # a different message for a key and step already answered
)
"""Why a message was rejected (docs/admission.md, "Reasons")."""

REALTIME_LATE_STEPS: Final = 10
"""Realtime: the world applies a command for step s while it is at step k if k - 10 <= s <= k
(one second at Ts = 0.1 s); lockstep: s == k only."""
PLAN_AHEAD_LOCKSTEP: Final = 1
"""A neighbour's plan may be at most this many steps ahead of the agent's own last bundle
(lockstep: it is made from the bundle of the same step, which may overtake this agent's)."""
PLAN_AHEAD_REALTIME: Final = REALTIME_LATE_STEPS
"""The same in realtime, where a neighbour may run ahead of a slow agent."""
REANCHOR_BUNDLES: Final = 3
"""An agent adopts a step outside its window only after this many bundles in a row with
consecutive steps there (a restarted agent's first steps, a forged first bundle): one message
never moves its clock."""
SEQ_JUMP_MAX: Final = 1 << 16
"""The analysis trusts a sequence number at most this far beyond a publisher's highest one; a
larger jump is counted (``seq_jumps``), never taken as that many lost messages."""
COMMAND_BOUND_FACTOR: Final = 100.0
"""An input component beyond 100 x the vehicle's |a_max| on its axis is rejected (the world
saturates every input it applies to a_max; a real controller's unsaturated output stays far
below this)."""

_AGENT_NAME = re.compile(r"agent/([0-9]{1,9})(?:~[0-9]{1,9})?")
_KEY = re.compile(
    r"swarm/[A-Za-z0-9_-]{1,64}/"
    r"(?:(world/(?:clock|truth|faults))|agent/([0-9]{1,9})/(sensors|cmd|plan|telemetry|faults)"
    r"|(events))"
)
_EVENT_PUBLISHERS: Final = frozenset({WORLD_PUBLISHER, LAUNCHER_PUBLISHER, RECORDER_PUBLISHER})
_CACHE_LIMIT: Final = 4096


def command_bound_mps2(a_max_mps2: tuple[float, float, float]) -> tuple[float, float, float]:
    """The largest |u| per axis a receiver admits in a command or a plan, m/s^2."""
    return (
        COMMAND_BOUND_FACTOR * abs(a_max_mps2[0]),
        COMMAND_BOUND_FACTOR * abs(a_max_mps2[1]),
        COMMAND_BOUND_FACTOR * abs(a_max_mps2[2]),
    )


def agent_of_publisher(publisher: str) -> int | None:
    """The agent id of an agent's publisher name (``agent/3``, ``agent/3~1``), else None."""
    m = _AGENT_NAME.fullmatch(publisher)
    return int(m.group(1)) if m is not None else None


def _may_send(key: str, publisher: str) -> bool:
    m = _KEY.fullmatch(key)
    if m is None:
        return False
    world_key, agent, suffix, events = m.groups()
    if events is not None:
        return publisher in _EVENT_PUBLISHERS or agent_of_publisher(publisher) is not None
    if world_key is not None or suffix == "sensors":
        return publisher == WORLD_PUBLISHER
    return agent_of_publisher(publisher) == int(agent)


_cache: dict[tuple[str, str], bool] = {}


def publisher_may_send(key: str, publisher: str) -> bool:
    """Whether ``publisher`` can have sent a message on ``key`` (the module's first rule).

    A look-up in a cache of the (key, publisher) pairs met; a flood of new names is answered
    without growing it beyond 4096 entries.
    """
    pair = (key, publisher)
    known = _cache.get(pair)
    if known is not None:
        return known
    verdict = _may_send(key, publisher)
    if len(_cache) < _CACHE_LIMIT:
        _cache[pair] = verdict
    return verdict


Detail: TypeAlias = str | Callable[[], str]
"""Why a message was rejected: its text, or how to make it (an undecodable payload's reason is
only worked out when it is reported, docs/admission.md "Floods")."""


def detail_text(detail: Detail) -> str:
    """The text of a :data:`Detail`."""
    return detail if isinstance(detail, str) else detail()


class LastPayloads:
    """The last payload seen on each key, to tell a byte-identical repeat before decoding it
    (docs/admission.md, "Floods"), in a bounded table: at most ``max_keys`` keys (the first
    met stay: a flood of made-up keys can neither grow it nor push a run's own keys out) and
    ``max_bytes`` of payloads in all (a payload that does not fit is not kept: if it repeats,
    it is decoded again). Not thread-safe: its owner calls it from one thread at a time."""

    def __init__(self, max_keys: int = 16_384, max_bytes: int = 64 << 20) -> None:
        self._last: dict[str, bytes] = {}
        self._bytes = 0
        self._max_keys = max_keys
        self._max_bytes = max_bytes

    def repeat(self, key: str, payload: bytes) -> bool:
        """Whether ``payload`` equals the last one kept on ``key``; if not, it becomes the
        one kept (when it fits)."""
        old = self._last.get(key)
        if old == payload:
            return True
        kept = 0 if old is None else len(old)
        fits = self._bytes - kept + len(payload) <= self._max_bytes
        if fits and (old is not None or len(self._last) < self._max_keys):
            self._last[key] = payload
            self._bytes += len(payload) - kept
        elif old is not None:  # the kept one is no longer the last on its key
            del self._last[key]
            self._bytes -= kept
        return False

    def __len__(self) -> int:
        return len(self._last)

    @property
    def bytes_kept(self) -> int:
        return self._bytes


OTHER_KEYS: Final = "(other keys)"
"""Where a :class:`RejectionBook` counts the keys beyond its limit."""


class RejectionBook:
    """Rejections per (key, reason), with what has not been published yet.

    At most ``max_keys`` distinct keys are named; the rest count under :data:`OTHER_KEYS`, so a
    flood of random keys costs a bounded table. Not thread-safe: its owner holds its lock.
    """

    def __init__(self, max_keys: int = 64) -> None:
        self.counts: dict[tuple[str, str], int] = {}
        self._keys: set[str] = set()
        self._max_keys = max_keys
        self._unpublished: set[tuple[str, str]] = set()

    def note(self, key: str, reason: str) -> tuple[str, int]:
        """Count one rejection; returns (the key it was counted under, its new count)."""
        if key not in self._keys:
            if len(self._keys) >= self._max_keys:
                key = OTHER_KEYS
            else:
                self._keys.add(key)
        pair = (key, reason)
        count = self.counts.get(pair, 0) + 1
        self.counts[pair] = count
        self._unpublished.add(pair)
        return key, count

    def published(self, key: str, reason: str) -> None:
        """The count of (key, reason) has just been published."""
        self._unpublished.discard((key, reason))

    def take_unpublished(self) -> Iterator[tuple[str, str, int]]:
        """(key, reason, count) of every pair counted since it was last published, sorted."""
        pending, self._unpublished = sorted(self._unpublished), set()
        for key, reason in pending:
            yield key, reason, self.counts[(key, reason)]

    @property
    def total(self) -> int:
        return sum(self.counts.values())
