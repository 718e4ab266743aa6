"""Properties of the per-link impairments (docs/faults.md, "Link models"): delays are never
negative, a link is down exactly inside its windows, and the delay line's ordering.

Moved from tests/unit/test_links.py (tests/README.md: property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import seeds

from swarm.core.config.faults import (
    LinkFaults,
)
from swarm.faults.links import (
    DelayLine,
    Link,
    Verdict,
    sample_delay,
)


@settings(max_examples=100, deadline=None)
@given(
    latency_s=st.floats(0.0, 1.0),
    jitter_s=st.floats(0.0, 5.0),
    jitter=st.sampled_from(["uniform", "normal", "exponential"]),
    seed=seeds,
)
def test_sample_delay_never_negative(
    latency_s: float, jitter_s: float, jitter: str, seed: int
) -> None:
    faults = LinkFaults(latency_s=latency_s, jitter_s=jitter_s, jitter=jitter)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    assert all(sample_delay(faults, rng) >= 0.0 for _ in range(50))


@settings(max_examples=200, deadline=None)
@given(
    windows=st.lists(st.tuples(st.floats(0.0, 10.0), st.floats(0.0, 3.0)), max_size=4),
    times=st.lists(st.floats(-1.0, 15.0), min_size=1, max_size=20),
)
def test_link_down_iff_inside_a_window(
    windows: list[tuple[float, float]], times: list[float]
) -> None:
    down = [(start, start + length) for start, length in windows]
    link = Link(LinkFaults(latency_s=0.1), rng=np.random.default_rng(4), down=down)
    for t in times:
        inside = any(start <= t < end for start, end in down)
        verdict = link.decide(t)
        if inside:
            assert verdict == Verdict(False, 0.0, "link_down")
        else:
            assert verdict == Verdict(True, 0.1, "ok")


_OPS = st.lists(
    st.one_of(
        st.tuples(st.just("push"), st.integers(0, 8)),
        st.tuples(st.just("advance"), st.integers(0, 4)),
    ),
    max_size=60,
)


@settings(max_examples=300, deadline=None)
@given(ops=_OPS, reorder=st.booleans())
def test_delay_line_properties(ops: list[tuple[str, int]], reorder: bool) -> None:
    """Pushes (due = now + a few quarter seconds, ties common) interleaved with pops at a clock
    that only moves forward."""
    line: DelayLine[int] = DelayLine(reorder=reorder)
    now_s = 0.0
    due: list[float] = []  # as asked, per item (item = push index)
    effective: list[float] = []
    popped: list[int] = []
    for op, amount in [*ops, ("advance", 1000)]:
        if op == "push":
            due.append(now_s + 0.25 * amount)
            effective.append(line.push(len(due) - 1, due[-1]))
            if reorder or len(effective) == 1:
                assert effective[-1] == due[-1]
            else:
                assert effective[-1] == max(due[-1], effective[-2])
            continue
        now_s += 0.25 * amount
        out = line.pop_due(now_s)
        # Only due items, none before its own due time ...
        assert all(effective[m] <= now_s + 1e-9 and due[m] <= now_s + 1e-9 for m in out)
        # ... by due time, ties in push order ...
        assert out == sorted(out, key=lambda m: (effective[m], m))
        popped += out
        # ... and every due item: nothing due is left waiting.
        waiting = set(range(len(due))) - set(popped)
        assert all(effective[m] > now_s + 1e-9 for m in waiting)
        assert len(line) == len(waiting)
    assert len(line) == 0
    assert sorted(popped) == list(range(len(due)))
    if not reorder:
        assert popped == list(range(len(due)))
