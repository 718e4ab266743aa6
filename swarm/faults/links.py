"""Per-link impairment models: loss, delay and down windows of one directed link, pure and seeded.

Every directed link (kind, source j, target i) has its own generator (:func:`link_rng`), derived
from the run seed, and decides the fate of its messages one at a time in send order
(:meth:`Link.decide`), so a seeded run replays exactly whatever else draws random numbers.

Loss models, stepped once per message:

- Bernoulli: each message is lost with probability p, independently of the others.
- Gilbert-Elliott: a two-state Markov chain (good, bad) that starts good. Per message, first the
  transition (good -> bad with probability p, bad -> good with r), then the delivery: delivered
  with probability k in the good state and h in the bad one. The chain is in the bad state a
  fraction p / (p + r) of the messages, so the loss rate is
  (1 - k) r / (p + r) + (1 - h) p / (p + r); with k = 1, h = 0 (the "simple Gilbert" model)
  that is p / (p + r), every bad message is lost and the mean burst length is 1 / r messages.

Delay: ``latency_s`` plus a jitter draw (uniform on [-jitter_s, +jitter_s], normal with standard
deviation jitter_s, or exponential with mean jitter_s), never below 0 s. Without ``reorder`` a
link is FIFO (:class:`DelayLine`): a message waits for every message sent before it.

Down windows: during [start_s, end_s) a link carries nothing.

Draws: a link draws only what can change a message's fate, so a link that cannot impair
anything leaves its generator untouched, and so does a message dropped by a down window.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

import numpy as np

from swarm.core.config.faults import LINK_KINDS, FaultsConfig, LinkFaults, LinkKind

Reason = Literal["ok", "lost", "link_down"]

DUE_TOLERANCE_S = 1e-9
"""A message due within this of now counts as due (the clock advances by float sums)."""

_LINK_STREAM = 2
"""First spawn key of link generators (agents use 1: agents.agent.agent_rng)."""


def link_rng(seed: int, kind: LinkKind, source: int, target: int) -> np.random.Generator:
    """The generator of the directed link ``kind`` from UAV ``source`` to UAV ``target``."""
    key = (_LINK_STREAM, LINK_KINDS.index(kind), source, target)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def _check_probability(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


class Bernoulli:
    """Independent loss: each message is lost with probability ``p``."""

    def __init__(self, p: float, rng: np.random.Generator) -> None:
        _check_probability("p", p)
        self.p = p
        self._rng = rng

    def delivered(self) -> bool:
        """The fate of the next message (one draw)."""
        return bool(self._rng.random() >= self.p)


class GilbertElliott:
    """Bursty loss: the two-state Markov chain with the (p, r, h, k) convention.

    p: P(good -> bad) per message; r: P(bad -> good) per message; h: P(delivered | bad);
    k: P(delivered | good). Starts in the good state.
    """

    def __init__(self, p: float, r: float, h: float, k: float, rng: np.random.Generator) -> None:
        for name, value in (("p", p), ("r", r), ("h", h), ("k", k)):
            _check_probability(name, value)
        self.p, self.r, self.h, self.k = p, r, h, k
        self._rng = rng
        self._bad = False

    @property
    def bad(self) -> bool:
        """The current state: True in the bad state (after the last message's transition)."""
        return self._bad

    def delivered(self) -> bool:
        """The fate of the next message: the transition, then the delivery (two draws)."""
        # Two draws every message, whatever the state, so the stream stays aligned message by
        # message and one parameter change does not shift every later draw.
        leave = self._rng.random() < (self.r if self._bad else self.p)
        if leave:
            self._bad = not self._bad
        return bool(self._rng.random() < (self.h if self._bad else self.k))


def make_loss(faults: LinkFaults, rng: np.random.Generator) -> Bernoulli | GilbertElliott:
    """The loss model named by ``faults.loss``, drawing from ``rng``."""
    if faults.loss == "gilbert_elliott":
        return GilbertElliott(faults.loss_p, faults.ge_r, faults.ge_h, faults.ge_k, rng)
    return Bernoulli(faults.loss_p, rng)


def sample_delay(faults: LinkFaults, rng: np.random.Generator) -> float:
    """One message's delay, s: ``latency_s`` plus a jitter draw, clipped at 0.

    No draw at all when ``jitter_s`` is 0.
    """
    j = faults.jitter_s
    if j == 0.0:
        return max(faults.latency_s, 0.0)
    if faults.jitter == "uniform":
        extra = rng.uniform(-j, j)
    elif faults.jitter == "normal":
        extra = rng.normal(0.0, j)
    else:
        extra = rng.exponential(j)
    return max(faults.latency_s + float(extra), 0.0)


def can_lose(faults: LinkFaults) -> bool:
    """True if the loss model of ``faults`` can ever drop a message."""
    if faults.loss == "gilbert_elliott":
        # The chain starts good: it loses in the good state if k < 1, and in the bad one only if
        # it can get there (p > 0) and h < 1.
        return faults.ge_k < 1.0 or (faults.loss_p > 0.0 and faults.ge_h < 1.0)
    return faults.loss_p > 0.0


def can_delay(faults: LinkFaults) -> bool:
    """True if ``faults`` can ever delay a message."""
    return faults.latency_s > 0.0 or faults.jitter_s > 0.0


@dataclass(frozen=True)
class Verdict:
    """The fate of one message."""

    delivered: bool
    delay_s: float
    """Delay from sending to delivery, s (0 if not delivered); FIFO may add to it."""
    reason: Reason


_DELIVERED_NOW = Verdict(True, 0.0, "ok")
_LOST = Verdict(False, 0.0, "lost")
_LINK_DOWN = Verdict(False, 0.0, "link_down")


class Link:
    """One directed link: decides each message's fate, in send order."""

    def __init__(
        self,
        faults: LinkFaults,
        *,
        rng: np.random.Generator,
        down: Sequence[tuple[float, float]] = (),
    ) -> None:
        self.faults = faults
        self.down: tuple[tuple[float, float], ...] = tuple(down)
        """Windows [start_s, end_s) in which the link carries nothing, s."""
        self._rng = rng
        self._lossy = can_lose(faults)
        self._delays = can_delay(faults)
        self._loss = make_loss(faults, rng)

    @property
    def impaired(self) -> bool:
        """True if anything could happen to a message (callers may skip the machinery if not)."""
        return self._lossy or self._delays or bool(self.down)

    @property
    def reorder(self) -> bool:
        """True if a message may overtake an earlier one (otherwise the link is FIFO)."""
        return self.faults.reorder

    def is_down(self, t_s: float) -> bool:
        """True if ``t_s`` (s) lies in one of the down windows [start_s, end_s)."""
        return any(start <= t_s < end for start, end in self.down)

    def decide(self, t_sent_s: float) -> Verdict:
        """The fate of the next message, sent at ``t_sent_s`` (s): down window, loss, delay."""
        if self.is_down(t_sent_s):
            return _LINK_DOWN
        if self._lossy and not self._loss.delivered():
            return _LOST
        if not self._delays:
            return _DELIVERED_NOW
        return Verdict(True, sample_delay(self.faults, self._rng), "ok")


T = TypeVar("T")


class DelayLine(Generic[T]):
    """Messages of one link waiting for their delivery time."""

    def __init__(self, *, reorder: bool) -> None:
        self.reorder = reorder
        self._heap: list[tuple[float, int, T]] = []
        self._pushed = 0
        self._last_due_s = -np.inf

    def push(self, item: T, due_s: float) -> float:
        """Queue ``item`` for delivery at ``due_s`` (s); returns the effective due time, s.

        Without reorder the link is FIFO: the effective due time is never before the last
        pushed item's.
        """
        if not self.reorder:
            due_s = max(due_s, self._last_due_s)
        self._last_due_s = due_s
        # The counter breaks ties in push order and keeps the items themselves out of the
        # comparison.
        heapq.heappush(self._heap, (due_s, self._pushed, item))
        self._pushed += 1
        return due_s

    def pop_due(self, now_s: float) -> list[T]:
        """Remove and return every item due by ``now_s`` (s), by due time, ties in push order."""
        out: list[T] = []
        while self._heap and self._heap[0][0] <= now_s + DUE_TOLERANCE_S:
            out.append(heapq.heappop(self._heap)[2])
        return out

    @property
    def next_due_s(self) -> float | None:
        """The earliest effective due time waiting, s (None if empty)."""
        return self._heap[0][0] if self._heap else None

    def __len__(self) -> int:
        return len(self._heap)


class LinkTable:
    """Every directed link of a run, built lazily from the scenario's FaultsConfig."""

    def __init__(self, faults: FaultsConfig, *, seed: int) -> None:
        self.faults = faults
        self.seed = seed
        self._links: dict[tuple[LinkKind, int, int], Link] = {}
        defaults = (getattr(faults, kind) for kind in LINK_KINDS)
        self._any_impaired = bool(faults.link_down) or any(
            can_lose(lf) or can_delay(lf) for lf in (*defaults, *faults.link)
        )

    def faults_of(self, kind: LinkKind, source: int, target: int) -> LinkFaults:
        """The impairments of one link: its last ``[[faults.link]]`` override, else its kind's."""
        for override in reversed(self.faults.link):
            if (override.kind, override.source, override.target) == (kind, source, target):
                return override
        kind_faults: LinkFaults = getattr(self.faults, kind)
        return kind_faults

    def down_windows(self, kind: LinkKind, source: int, target: int) -> list[tuple[float, float]]:
        """The ``[[faults.link_down]]`` windows [start_s, end_s) (s) that cover this link."""
        return [
            (d.start_s, d.end_s)
            for d in self.faults.link_down
            if d.kind in ("all", kind) and d.source in (None, source) and d.target in (None, target)
        ]

    def link(self, kind: LinkKind, source: int, target: int) -> Link:
        """The link ``kind`` from UAV ``source`` to UAV ``target``, made on first use."""
        key = (kind, source, target)
        found = self._links.get(key)
        if found is None:
            found = Link(
                self.faults_of(kind, source, target),
                rng=link_rng(self.seed, kind, source, target),
                down=self.down_windows(kind, source, target),
            )
            self._links[key] = found
        return found

    @property
    def any_impaired(self) -> bool:
        """True if some link of the run could impair a message (else skip the machinery); the
        faults are frozen, so it is decided once (asked per message: world, agents)."""
        return self._any_impaired
