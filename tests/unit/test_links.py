"""Per-link impairments (swarm/faults/links.py): loss models against their theory, delays,
down windows, the FIFO / reordering delay line, and the table of a run's links."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import pytest

from agents.agent import agent_rng
from swarm.core.config.faults import (
    LINK_KINDS,
    FaultsConfig,
    LinkDown,
    LinkFaults,
    LinkOverride,
)
from swarm.faults.links import (
    Bernoulli,
    DelayLine,
    GilbertElliott,
    Link,
    LinkTable,
    Verdict,
    link_rng,
    make_loss,
    sample_delay,
)

SEED = 20240611


def _state(rng: np.random.Generator) -> object:
    return rng.bit_generator.state


def _losses(model: Bernoulli | GilbertElliott, n: int) -> np.ndarray:
    return np.array([not model.delivered() for _ in range(n)])


def _burst_lengths(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True in ``lost``."""
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    result: np.ndarray = ends - starts
    return result


def test_burst_lengths_helper() -> None:
    lost = np.array([1, 1, 0, 1, 0, 0, 1, 1, 1], dtype=bool)
    assert _burst_lengths(lost).tolist() == [2, 1, 3]
    assert _burst_lengths(np.zeros(4, dtype=bool)).tolist() == []


# Sample sizes: at least 100,000 messages, more where the 5 % tolerance would otherwise be less
# than about 4 standard errors (rare losses, long bursts: the losses are correlated).


@pytest.mark.parametrize("p, n", [(0.05, 200_000), (0.3, 100_000), (0.5, 100_000)])
def test_bernoulli_loss_rate(p: float, n: int) -> None:
    lost = _losses(Bernoulli(p, link_rng(SEED, "plan", 1, 2)), n)
    assert lost.mean() == pytest.approx(p, rel=0.05)


@pytest.mark.parametrize("p", [0.0, 1.0])
def test_bernoulli_extremes(p: float) -> None:
    lost = _losses(Bernoulli(p, link_rng(SEED, "plan", 1, 2)), 1000)
    assert np.all(lost == (p == 1.0))


@pytest.mark.parametrize(
    "p, r, n", [(0.05, 0.25, 200_000), (0.1, 0.5, 100_000), (0.02, 0.1, 500_000)]
)
def test_gilbert_elliott_simple_loss_rate_and_burst_length(p: float, r: float, n: int) -> None:
    """k = 1, h = 0: loss rate p / (p + r), mean burst length 1 / r."""
    lost = _losses(GilbertElliott(p, r, 0.0, 1.0, link_rng(SEED, "vision", 2, 3)), n)
    assert lost.mean() == pytest.approx(p / (p + r), rel=0.05)
    assert _burst_lengths(lost).mean() == pytest.approx(1.0 / r, rel=0.05)


@pytest.mark.parametrize("p, r, h, k", [(0.1, 0.3, 0.2, 0.9), (0.05, 0.2, 0.5, 0.95)])
def test_gilbert_elliott_general_loss_rate(p: float, r: float, h: float, k: float) -> None:
    """Loss rate (1 - k) r / (p + r) + (1 - h) p / (p + r); bad a fraction p / (p + r)."""
    model = GilbertElliott(p, r, h, k, link_rng(SEED, "plan", 3, 1))
    n = 200_000
    lost = np.empty(n, dtype=bool)
    bad = np.empty(n, dtype=bool)
    for m in range(n):
        lost[m] = not model.delivered()
        bad[m] = model.bad
    expected = (1.0 - k) * r / (p + r) + (1.0 - h) * p / (p + r)
    assert lost.mean() == pytest.approx(expected, rel=0.05)
    assert bad.mean() == pytest.approx(p / (p + r), rel=0.05)
    # The state really decides: losses are likelier in the bad state, at the set rates.
    assert (1.0 - lost[bad].mean()) == pytest.approx(h, abs=0.02)
    assert (1.0 - lost[~bad].mean()) == pytest.approx(k, abs=0.02)


def test_gilbert_elliott_starts_good_and_transitions_before_delivery() -> None:
    """p = r = 1 flips the state every message; since the transition comes first, the very
    first message already sees the bad state (h = 0: lost)."""
    model = GilbertElliott(1.0, 1.0, 0.0, 1.0, link_rng(SEED, "plan", 1, 2))
    assert not model.bad
    fates = []
    for _ in range(6):
        fates.append(model.delivered())
        assert model.bad == (not fates[-1])
    assert fates == [False, True, False, True, False, True]


def test_gilbert_elliott_without_transitions_stays_good() -> None:
    model = GilbertElliott(0.0, 1.0, 0.0, 1.0, link_rng(SEED, "plan", 1, 2))
    assert all(model.delivered() for _ in range(1000))
    assert not model.bad


@pytest.mark.parametrize(
    "make",
    [
        lambda rng: Bernoulli(1.5, rng),
        lambda rng: Bernoulli(-0.1, rng),
        lambda rng: GilbertElliott(0.1, -0.1, 0.0, 1.0, rng),
        lambda rng: GilbertElliott(0.1, 0.5, 0.0, 1.01, rng),
    ],
)
def test_loss_models_refuse_non_probabilities(
    make: Callable[[np.random.Generator], object],
) -> None:
    with pytest.raises(ValueError, match="probability"):
        make(np.random.default_rng(0))


def test_make_loss_by_name() -> None:
    rng = np.random.default_rng(0)
    b = make_loss(LinkFaults(loss_p=0.2), rng)
    assert isinstance(b, Bernoulli)
    assert b.p == 0.2
    ge = make_loss(
        LinkFaults(loss="gilbert_elliott", loss_p=0.1, ge_r=0.4, ge_h=0.3, ge_k=0.8), rng
    )
    assert isinstance(ge, GilbertElliott)
    assert (ge.p, ge.r, ge.h, ge.k) == (0.1, 0.4, 0.3, 0.8)


# --- link generators ------------------------------------------------------------------------


def test_link_rng_same_arguments_same_sequence() -> None:
    a = link_rng(SEED, "vision", 2, 5).random(16)
    b = link_rng(SEED, "vision", 2, 5).random(16)
    np.testing.assert_array_equal(a, b)


def test_link_rng_derivation() -> None:
    """The documented derivation, so any other component can rebuild a link's stream."""
    expected = np.random.default_rng(np.random.SeedSequence(SEED, spawn_key=(2, 1, 3, 4)))
    np.testing.assert_array_equal(link_rng(SEED, "plan", 3, 4).random(8), expected.random(8))


def test_link_rng_differs_per_link_seed_and_from_agents() -> None:
    streams = {
        (seed, kind, s, t): tuple(link_rng(seed, kind, s, t).random(4))
        for seed, kind, s, t in itertools.product(
            (SEED, SEED + 1), LINK_KINDS, range(1, 4), range(1, 4)
        )
    }
    assert len(set(streams.values())) == len(streams)
    # Swapping source and target gives another link (links are directed).
    assert streams[(SEED, "plan", 1, 2)] != streams[(SEED, "plan", 2, 1)]
    assert tuple(agent_rng(SEED, 1).random(4)) != streams[(SEED, "vision", 1, 1)]


# --- delays --------------------------------------------------------------------------------


@pytest.mark.parametrize("jitter", ["uniform", "normal", "exponential"])
@pytest.mark.parametrize("latency_s", [0.0, 0.05, 1.25])
def test_sample_delay_without_jitter_is_the_latency_and_draws_nothing(
    jitter: str, latency_s: float
) -> None:
    faults = LinkFaults(latency_s=latency_s, jitter=jitter)  # type: ignore[arg-type]
    rng = np.random.default_rng(1)
    before = _state(rng)
    assert all(sample_delay(faults, rng) == latency_s for _ in range(100))
    assert _state(rng) == before


@pytest.mark.parametrize(
    "jitter, latency_s, jitter_s, mean_s, std_s",
    [
        ("uniform", 1.0, 0.2, 1.0, 0.2 / math.sqrt(3.0)),
        ("normal", 1.0, 0.1, 1.0, 0.1),
        ("exponential", 0.5, 0.2, 0.7, 0.2),
    ],
)
def test_sample_delay_moments(
    jitter: str, latency_s: float, jitter_s: float, mean_s: float, std_s: float
) -> None:
    """Latency large against the jitter, so the clipping at 0 never acts here."""
    faults = LinkFaults(latency_s=latency_s, jitter_s=jitter_s, jitter=jitter)  # type: ignore[arg-type]
    rng = link_rng(SEED, "command", 1, 1)
    d = np.array([sample_delay(faults, rng) for _ in range(100_000)])
    assert d.mean() == pytest.approx(mean_s, abs=0.02 * jitter_s)
    assert d.std() == pytest.approx(std_s, rel=0.02)
    if jitter == "uniform":
        assert d.min() >= latency_s - jitter_s
        assert d.max() <= latency_s + jitter_s
    if jitter == "exponential":
        assert d.min() >= latency_s


def test_sample_delay_clipped_at_zero() -> None:
    """N(0, 1) jitter on no latency: half the draws would be negative; they become 0."""
    faults = LinkFaults(latency_s=0.0, jitter_s=1.0, jitter="normal")
    rng = link_rng(SEED, "plan", 2, 1)
    d = np.array([sample_delay(faults, rng) for _ in range(20_000)])
    assert d.min() == 0.0
    assert (d == 0.0).mean() == pytest.approx(0.5, abs=0.02)
    assert d[d > 0.0].mean() == pytest.approx(math.sqrt(2.0 / math.pi), rel=0.05)


# --- Link ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "faults, down, impaired",
    [
        (LinkFaults(), (), False),
        (LinkFaults(reorder=True), (), False),
        (LinkFaults(loss_p=0.1), (), True),
        (LinkFaults(latency_s=0.01), (), True),
        (LinkFaults(jitter_s=0.01), (), True),
        (LinkFaults(), ((1.0, 2.0),), True),
        # Gilbert-Elliott that can never lose: never leaves good, or delivers everything.
        (LinkFaults(loss="gilbert_elliott", loss_p=0.0, ge_h=0.0), (), False),
        (LinkFaults(loss="gilbert_elliott", loss_p=0.3, ge_h=1.0, ge_k=1.0), (), False),
        (LinkFaults(loss="gilbert_elliott", loss_p=0.3, ge_h=0.0), (), True),
        (LinkFaults(loss="gilbert_elliott", loss_p=0.0, ge_k=0.9), (), True),
    ],
)
def test_link_impaired(
    faults: LinkFaults, down: tuple[tuple[float, float], ...], impaired: bool
) -> None:
    rng = np.random.default_rng(2)
    link = Link(faults, rng=rng, down=down)
    assert link.impaired == impaired
    if not impaired:
        before = _state(rng)
        verdicts = {link.decide(0.01 * m) for m in range(1000)}
        assert verdicts == {Verdict(True, 0.0, "ok")}
        assert _state(rng) == before


def test_link_reorder_property() -> None:
    rng = np.random.default_rng(0)
    assert Link(LinkFaults(reorder=True), rng=rng).reorder
    assert not Link(LinkFaults(), rng=rng).reorder


def test_link_down_window_edges_and_no_draw() -> None:
    """Dropped exactly inside [start, end), without touching the generator."""
    rng = np.random.default_rng(3)
    link = Link(LinkFaults(loss_p=0.5), rng=rng, down=[(1.0, 2.0), (5.0, 5.5)])
    for t in (1.0, 1.5, np.nextafter(2.0, 0.0), 5.0, 5.25):
        before = _state(rng)
        assert link.decide(t) == Verdict(False, 0.0, "link_down")
        assert _state(rng) == before
    for t in (0.0, np.nextafter(1.0, 0.0), 2.0, 4.999, 5.5, 10.0):
        before = _state(rng)
        assert link.decide(t).reason in ("ok", "lost")
        assert _state(rng) != before


@pytest.mark.parametrize(
    "faults",
    [
        LinkFaults(loss_p=0.3, latency_s=0.1, jitter_s=0.05, jitter="normal"),
        LinkFaults(loss="gilbert_elliott", loss_p=0.1, ge_r=0.3, ge_h=0.2, ge_k=0.9, jitter_s=0.02),
    ],
    ids=["bernoulli", "gilbert_elliott"],
)
def test_link_decide_is_loss_then_delay(faults: LinkFaults) -> None:
    """The same stream consumed by hand, loss draw first, then delay draw if delivered."""
    link = Link(faults, rng=link_rng(SEED, "plan", 1, 2))
    rng = link_rng(SEED, "plan", 1, 2)
    loss = make_loss(faults, rng)
    verdicts = [link.decide(0.1 * m) for m in range(2000)]
    expected = [
        Verdict(True, sample_delay(faults, rng), "ok")
        if loss.delivered()
        else Verdict(False, 0.0, "lost")
        for _ in range(2000)
    ]
    assert verdicts == expected
    reasons = {v.reason for v in verdicts}
    assert reasons == {"ok", "lost"}
    assert all(v.delay_s == 0.0 for v in verdicts if not v.delivered)


def test_link_always_lost() -> None:
    link = Link(LinkFaults(loss_p=1.0, latency_s=0.2), rng=np.random.default_rng(5))
    assert {link.decide(float(m)) for m in range(100)} == {Verdict(False, 0.0, "lost")}


# --- DelayLine -------------------------------------------------------------------------------


def test_delay_line_fifo_example() -> None:
    line: DelayLine[str] = DelayLine(reorder=False)
    assert [line.push("a", 3.0), line.push("b", 1.0), line.push("c", 4.0)] == [3.0, 3.0, 4.0]
    assert line.next_due_s == 3.0
    assert line.pop_due(2.0) == []
    assert len(line) == 3
    assert line.pop_due(3.0) == ["a", "b"]
    assert len(line) == 1
    assert line.pop_due(10.0) == ["c"]
    assert len(line) == 0
    assert line.next_due_s is None
    # FIFO holds against the last pushed item even once it has left.
    assert line.push("d", 2.0) == 4.0


def test_delay_line_reorder_example() -> None:
    line: DelayLine[str] = DelayLine(reorder=True)
    assert [line.push("a", 3.0), line.push("b", 1.0), line.push("c", 1.0)] == [3.0, 1.0, 1.0]
    assert line.pop_due(1.0) == ["b", "c"]
    assert line.pop_due(2.9) == []
    assert line.pop_due(3.0) == ["a"]


def test_delay_line_due_tolerance() -> None:
    line: DelayLine[int] = DelayLine(reorder=True)
    line.push(1, 0.1 + 0.2)  # 0.30000000000000004
    assert line.pop_due(0.3 - 2e-9) == []
    assert line.pop_due(0.3) == [1]


# --- LinkTable -------------------------------------------------------------------------------


def test_link_table_override_precedence() -> None:
    faults = FaultsConfig(
        plan=LinkFaults(loss_p=0.1),
        link=[
            LinkOverride(kind="plan", source=1, target=2, loss_p=0.2),
            LinkOverride(kind="vision", source=1, target=2, loss_p=0.4),
            LinkOverride(kind="plan", source=1, target=2, loss_p=0.3),
        ],
    )
    table = LinkTable(faults, seed=SEED)
    assert table.faults_of("plan", 1, 2).loss_p == 0.3  # the last of the two
    assert table.faults_of("vision", 1, 2).loss_p == 0.4
    assert table.faults_of("plan", 2, 1) is faults.plan  # directed: not the reverse link
    assert table.faults_of("plan", 1, 3) is faults.plan
    assert table.faults_of("vision", 2, 1) is faults.vision
    assert table.faults_of("command", 1, 1) is faults.command
    assert table.link("plan", 1, 2).faults is faults.link[2]


def test_link_table_down_windows() -> None:
    faults = FaultsConfig(
        link_down=[
            LinkDown(start_s=0.0, end_s=1.0),
            LinkDown(kind="plan", source=2, start_s=2.0, end_s=3.0),
            LinkDown(kind="vision", target=3, start_s=4.0, end_s=5.0),
            LinkDown(kind="command", source=1, target=1, start_s=6.0, end_s=7.0),
            LinkDown(kind="all", source=3, target=1, start_s=8.0, end_s=9.0),
        ]
    )
    table = LinkTable(faults, seed=SEED)
    w = table.down_windows
    assert w("plan", 2, 1) == [(0.0, 1.0), (2.0, 3.0)]
    assert w("plan", 2, 3) == [(0.0, 1.0), (2.0, 3.0)]
    assert w("plan", 1, 2) == [(0.0, 1.0)]
    assert w("vision", 2, 1) == [(0.0, 1.0)]
    assert w("vision", 1, 3) == [(0.0, 1.0), (4.0, 5.0)]
    assert w("plan", 1, 3) == [(0.0, 1.0)]
    assert w("command", 1, 1) == [(0.0, 1.0), (6.0, 7.0)]
    assert w("command", 2, 2) == [(0.0, 1.0)]
    assert w("vision", 3, 1) == [(0.0, 1.0), (8.0, 9.0)]
    assert w("plan", 3, 1) == [(0.0, 1.0), (8.0, 9.0)]
    link = table.link("plan", 2, 1)
    assert [link.decide(t).reason for t in (0.5, 1.5, 2.5, 3.5)] == [
        "link_down",
        "ok",
        "link_down",
        "ok",
    ]


def test_link_table_caches_links_and_uses_link_rng() -> None:
    faults = FaultsConfig(plan=LinkFaults(loss_p=0.5), vision=LinkFaults(loss_p=0.5))
    table = LinkTable(faults, seed=SEED)
    link = table.link("plan", 1, 2)
    assert table.link("plan", 1, 2) is link
    assert table.link("plan", 2, 1) is not link
    assert table.link("vision", 1, 2) is not link
    # The cached link keeps its stream: the second call continues it, not restarts it.
    first = [table.link("plan", 1, 2).decide(0.0) for _ in range(50)]
    fresh = Link(faults.plan, rng=link_rng(SEED, "plan", 1, 2))
    assert first + [link.decide(0.0) for _ in range(50)] == [fresh.decide(0.0) for _ in range(100)]
    other = LinkTable(faults, seed=SEED + 1).link("plan", 1, 2)
    fresh = Link(faults.plan, rng=link_rng(SEED, "plan", 1, 2))
    assert [other.decide(0.0) for _ in range(50)] != [fresh.decide(0.0) for _ in range(50)]


_CLEAN_OVERRIDE = LinkOverride(kind="plan", source=1, target=2, reorder=True)


@pytest.mark.parametrize(
    "faults, impaired",
    [
        (FaultsConfig(), False),
        (FaultsConfig(link=[_CLEAN_OVERRIDE]), False),
        (FaultsConfig(vision=LinkFaults(loss_p=0.1)), True),
        (FaultsConfig(plan=LinkFaults(latency_s=0.1)), True),
        (FaultsConfig(command=LinkFaults(jitter_s=0.1)), True),
        (FaultsConfig(link=[LinkOverride(kind="plan", source=1, target=2, loss_p=0.1)]), True),
        (FaultsConfig(link_down=[LinkDown(kind="command", start_s=1.0, end_s=2.0)]), True),
        (FaultsConfig(vision=LinkFaults(loss="gilbert_elliott", loss_p=0.2, ge_h=1.0)), False),
    ],
)
def test_link_table_any_impaired(faults: FaultsConfig, impaired: bool) -> None:
    table = LinkTable(faults, seed=SEED)
    assert table.any_impaired == impaired
    # Consistent with the links themselves.
    links = [
        table.link(kind, s, t)
        for kind in LINK_KINDS
        for s, t in itertools.product(range(1, 4), repeat=2)
    ]
    assert any(link.impaired for link in links) == impaired
