"""The ``[faults]`` table of a scenario: what to break, where and when (docs/faults.md).

Three kinds of directed link carry the simulated data plane, each with its own impairments:

- ``vision``: the measurement of UAV j by UAV i's camera (j -> i), inside i's sensor bundle;
- ``plan``: neighbour j's published plan, received by i (communication mode);
- ``command``: agent i's command to its UAV (i -> world).

``[faults.vision]``, ``[faults.plan]`` and ``[faults.command]`` set every link of their kind;
``[[faults.link]]`` overrides one directed link. Times are simulated seconds from the start of
the run (in realtime, latencies are real seconds). The control plane (clock, step barrier) is
never faulted. Every field has a default that injects nothing.
"""

from __future__ import annotations

from typing import Literal

import msgspec

Vec3 = tuple[float, float, float]

LinkKind = Literal["vision", "plan", "command"]
LINK_KINDS: tuple[LinkKind, ...] = ("vision", "plan", "command")


class _Fault(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Base of the fault structs: immutable, unknown fields refused."""


class LinkFaults(_Fault, frozen=True, kw_only=True):
    """Impairments of one link (or of every link of a kind).

    Loss: ``bernoulli`` drops each message with probability ``loss_p``; ``gilbert_elliott`` is a
    two-state Markov chain per link, stepped once per message: good -> bad with probability
    ``loss_p`` (p), bad -> good with ``ge_r`` (r); a message is delivered with probability
    ``ge_k`` in the good state and ``ge_h`` in the bad one. With k = 1, h = 0 the loss rate is
    p / (p + r) and the mean burst length 1 / r.

    Delay: ``latency_s`` plus a jitter draw, never below 0: ``uniform`` on
    [-jitter_s, +jitter_s], ``normal`` with standard deviation ``jitter_s``, ``exponential``
    with mean ``jitter_s``. Without ``reorder`` a link is FIFO: a message is never delivered
    before one sent earlier on the same link (it waits for it).
    """

    loss: Literal["bernoulli", "gilbert_elliott"] = "bernoulli"
    loss_p: float = 0.0
    """Bernoulli: drop probability; Gilbert-Elliott: p, P(good -> bad) per message."""
    ge_r: float = 1.0
    """Gilbert-Elliott: r, P(bad -> good) per message (mean burst length 1 / r)."""
    ge_h: float = 0.0
    """Gilbert-Elliott: h, P(delivered | bad)."""
    ge_k: float = 1.0
    """Gilbert-Elliott: k, P(delivered | good)."""
    latency_s: float = 0.0
    """Constant delay, s."""
    jitter_s: float = 0.0
    """Scale of the random delay added to ``latency_s``, s."""
    jitter: Literal["uniform", "normal", "exponential"] = "uniform"
    reorder: bool = False
    """Let a message overtake an earlier one with a longer delay."""


class LinkOverride(LinkFaults, frozen=True, kw_only=True):
    """``[[faults.link]]``: the impairments of one directed link, replacing its kind's."""

    kind: LinkKind
    source: int
    """Sending UAV j (for ``command``: the agent, which is also the receiver's UAV)."""
    target: int
    """Receiving UAV i (for ``command``: the same agent)."""


class LinkDown(_Fault, frozen=True, kw_only=True):
    """``[[faults.link_down]]``: links that carry nothing during [start_s, end_s)."""

    kind: LinkKind | Literal["all"] = "all"
    source: int | None = None
    """Only links from this UAV (None: every sender)."""
    target: int | None = None
    """Only links to this UAV (None: every receiver)."""
    start_s: float
    end_s: float


class TopologyChange(_Fault, frozen=True, kw_only=True):
    """``[[faults.topology]]``: from ``at_s`` on, the sensing graph is ``sensing``."""

    at_s: float
    sensing: list[tuple[int, int]]
    """(observer, observed) pairs, 1-based, the same rules as ``formation.sensing``."""


class Crash(_Fault, frozen=True, kw_only=True):
    """``[[faults.crash]]``: agent process ``agent`` is killed (SIGKILL) at ``at_s`` and, if
    ``restart_s`` is set, started again then; the new process rejoins the running swarm."""

    agent: int
    at_s: float
    restart_s: float | None = None


class Freeze(_Fault, frozen=True, kw_only=True):
    """``[[faults.freeze]]``: agent process ``agent`` is stopped (SIGSTOP) at ``at_s`` for
    ``duration_s``, then continued (SIGCONT); it then works through the bundles it missed."""

    agent: int
    at_s: float
    duration_s: float


class SensorFault(_Fault, frozen=True, kw_only=True):
    """``[[faults.sensor]]``: agent ``agent``'s ``sensor`` misbehaves during [start_s, end_s).

    ``noise``: extra zero-mean Gaussian noise of standard deviation ``value`` per component;
    ``bias``: ``value`` added; ``stuck``: the reading taken at ``start_s`` repeats (with fresh
    time stamps). Components: navigation position (m) for ``nav``; range (m), azimuth (rad),
    elevation (rad) for ``vision``.
    """

    agent: int
    sensor: Literal["nav", "vision"]
    kind: Literal["noise", "bias", "stuck"]
    value: Vec3 = (0.0, 0.0, 0.0)
    start_s: float
    end_s: float


class GustEvent(_Fault, frozen=True, kw_only=True):
    """``[[faults.gust]]``: a 1 - cos gust of peak ``amplitude_mps`` (inertial) over
    [start_s, start_s + duration_s), added to the scenario's wind."""

    start_s: float
    duration_s: float
    amplitude_mps: Vec3


class FaultsConfig(_Fault, frozen=True, kw_only=True):
    """Everything injected into one run; the default injects nothing."""

    vision: LinkFaults = msgspec.field(default_factory=LinkFaults)
    plan: LinkFaults = msgspec.field(default_factory=LinkFaults)
    command: LinkFaults = msgspec.field(default_factory=LinkFaults)
    link: list[LinkOverride] = msgspec.field(default_factory=list)
    link_down: list[LinkDown] = msgspec.field(default_factory=list)
    topology: list[TopologyChange] = msgspec.field(default_factory=list)
    crash: list[Crash] = msgspec.field(default_factory=list)
    freeze: list[Freeze] = msgspec.field(default_factory=list)
    sensor: list[SensorFault] = msgspec.field(default_factory=list)
    gust: list[GustEvent] = msgspec.field(default_factory=list)
