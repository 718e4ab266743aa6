"""The paper's claims of section IV, each stated in the paper's words, measured over seeds and
marked holds / does not hold (docs/model.md section 10, docs/reproduce/report.md).

Statistics (docs/decisions.md, "Claims over seeds"):

- every number is a mean +- sample standard deviation over the seeds;
- "Algorithm II is better than Algorithm I" on a metric: the paired one-sided Wilcoxon
  signed-rank test over seeds (scipy.stats.wilcoxon, exact); the claim holds when II's mean is
  the lower and p < :data:`ALPHA`. With n seeds the smallest p is 2^-n (0.031 for 5), so 5 seeds
  can only pass when II is better in every seed;
- "II converges faster": the sign test (scipy.stats.binomtest) on the seeds where II's
  followers settle earlier than I's (a run that never settles is slower than any that does);
- the solution time: the largest measured estimation + solve wall time of any UAV-step of any
  seed against Ts (a real per-step time from the telemetry, so a slow machine fails it).

The headline metric is the followers' formation error (UAVs 2..N), the followers' IAE the
second (swarm/present/reproduce_measure.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from swarm.core.frames import FloatArray
from swarm.present.reproduce_measure import RunMeasures, RunOutcome
from swarm.present.reproduce_plan import (
    ALGORITHM_I,
    ALGORITHM_I_EQ25,
    ALGORITHM_II,
    FLIGHTS,
)

ALPHA = 0.05
"""Significance level of the one-sided tests."""


@dataclass(frozen=True)
class Claim:
    experiment: str
    wording: str
    """The paper's words (section IV), quoted."""
    test: str
    """What is measured and compared."""
    holds: bool
    evidence: str
    """The numbers."""


def _values(
    outcomes: Sequence[RunOutcome], experiment: str, label: str, get: Callable[[RunMeasures], float]
) -> FloatArray:
    """One value per seed (seed order) of the runs ``experiment``/``label``."""
    runs = sorted((o for o in outcomes if o.experiment == experiment and o.label == label),
                  key=lambda o: o.seed)  # fmt: skip
    return np.array([get(o.measures) for o in runs], dtype=np.float64)


def mean_sd(values: FloatArray, digits: int = 3) -> str:
    """``mean ± sd`` (sample standard deviation; 0 for one value)."""
    sd = float(values.std(ddof=1)) if values.size > 1 else 0.0
    return f"{values.mean():.{digits}f} ± {sd:.{digits}f}"


def paired_less_p(a: FloatArray, b: FloatArray) -> float:
    """One-sided p that ``a`` < ``b`` paired by seed (exact Wilcoxon signed-rank); 1.0 when
    every pair is equal (no evidence either way)."""
    d = a - b
    if not np.any(d != 0.0):
        return 1.0
    return float(stats.wilcoxon(a, b, alternative="less").pvalue)


def compare_lower(
    experiment: str,
    wording: str,
    metric: str,
    get: Callable[[RunMeasures], float],
    outcomes: Sequence[RunOutcome],
    *,
    unit: str,
    baseline: str = ALGORITHM_I.label,
    digits: int = 3,
) -> Claim | None:
    """Algorithm II has the lower ``metric`` than ``baseline`` over the seeds (paired test)."""
    two = _values(outcomes, experiment, ALGORITHM_II.label, get)
    one = _values(outcomes, experiment, baseline, get)
    if two.size == 0 or two.size != one.size:
        return None
    p = paired_less_p(two, one)
    better = int(np.sum(two < one))
    holds = bool(two.mean() < one.mean() and p < ALPHA)
    return Claim(
        experiment,
        wording,
        f"{metric}: Algorithm II lower than {baseline} (paired one-sided Wilcoxon, p < {ALPHA})",
        holds,
        f"{mean_sd(two, digits)} (II) vs {mean_sd(one, digits)} {unit} ({baseline}); II lower "
        f"in {better}/{two.size} seeds, p = {p:.3f}",
    )


def _settle(value: float | None) -> float:
    return math.inf if value is None else value


def _fmt_settle(values: FloatArray) -> str:
    done = values[np.isfinite(values)]
    if done.size == 0:
        return f"never (0/{values.size} seeds)"
    return f"{mean_sd(done, 1)} s ({done.size}/{values.size} seeds settle)"


def compare_settling(experiment: str, wording: str, outcomes: Sequence[RunOutcome]) -> Claim | None:
    """Algorithm II's followers settle earlier than Algorithm I's (sign test over seeds)."""
    get: Callable[[RunMeasures], float] = lambda m: _settle(m.follower_settling_s)  # noqa: E731
    two = _values(outcomes, experiment, ALGORITHM_II.label, get)
    one = _values(outcomes, experiment, ALGORITHM_I.label, get)
    if two.size == 0 or two.size != one.size:
        return None
    earlier = int(np.sum(two < one))
    p = float(stats.binomtest(earlier, two.size, 0.5, alternative="greater").pvalue)
    return Claim(
        experiment,
        wording,
        f"followers' settling (all < 0.5 m from then on): II earlier than I (sign test, p < "
        f"{ALPHA})",
        p < ALPHA,
        f"{_fmt_settle(two)} (II) vs {_fmt_settle(one)} (I); II earlier in {earlier}/{two.size} "
        f"seeds, p = {p:.3f}",
    )


def solve_time_claim(
    experiment: str, wording: str, outcomes: Sequence[RunOutcome], ts_s: float
) -> Claim | None:
    """Every measured solve of Algorithm II, any UAV-step of any seed, below Ts."""
    times = _values(outcomes, experiment, ALGORITHM_II.label, lambda m: m.solve_max_ms)
    if times.size == 0:
        return None
    ts_ms = ts_s * 1e3
    return Claim(
        experiment,
        wording,
        f"largest measured estimation + solve wall time of any UAV-step below Ts = {ts_ms:g} ms",
        bool(times.max() < ts_ms),
        f"largest {times.max():.2f} ms over {times.size} seeds (per seed {mean_sd(times, 2)} ms), "
        "on the machine that ran it",
    )


_WORDING_A = (
    '"the cost function of the system has a great difference when k_1 and k_2 are taken at '
    'different values" (Fig. 4)',
    '"k_1 and k_2 in Case4 are able to ensure that the position errors converge as soon as '
    "possible, but the errors in velocity, yaw angle and pitch angle converge more slowly. On "
    'the contrary, k_1 and k_2 in Case1 can ensure faster convergence in velocity ..." (Figs. 5-6)',
    '"using the appropriate k_1 and k_2 can make the system converge quickly with a small cost '
    'function"',
)
_WORDING_FLIGHT = (
    '"can effectively shorten the convergence time"',
    '"and reduce the tracking error"',
    '"the input sequence produces less fluctuation" (Figs. 9, 15)',
    '"The solution time of each UAV ... is less than the sampling time of 0.1s" (Figs. 12, 18)',
)


def _case_claims(outcomes: Sequence[RunOutcome]) -> list[Claim]:
    cases = sorted({o.label for o in outcomes if o.experiment == "A"})
    if not cases:
        return []

    def mean(label: str, get: Callable[[RunMeasures], float]) -> float:
        return float(_values(outcomes, "A", label, get).mean())

    cost = {c: mean(c, lambda m: m.mean_cost) for c in cases}
    # Fastest position convergence: the followers' settling time, ties (never) broken by the
    # last-5-s error; velocity/angle: the state convergence time.
    position = {
        c: (
            mean(c, lambda m: _settle(m.follower_settling_s)),
            mean(c, lambda m: m.follower_last5_m),
        )
        for c in cases
    }
    state = {c: mean(c, lambda m: _settle(m.state_convergence_s)) for c in cases}
    short = {c: c.split(" (")[0] for c in cases}
    ratio = max(cost.values()) / min(cost.values()) if min(cost.values()) > 0 else math.inf
    fastest_p = min(cases, key=lambda c: position[c])
    fastest_s = min(cases, key=lambda c: state[c])
    cheapest = min(cases, key=lambda c: cost[c])

    def settle_text(value: float) -> str:
        return "never" if math.isinf(value) else f"{value:.1f} s"

    return [
        Claim(
            "A",
            _WORDING_A[0],
            "mean predicted eq. 12 cost: largest / smallest case >= 2",
            ratio >= 2.0,
            ", ".join(f"{short[c]} {cost[c]:.1f}" for c in cases) + f": ratio {ratio:.2f}",
        ),
        Claim(
            "A",
            _WORDING_A[1],
            "a trade-off: the case whose followers settle first is not the case whose "
            "velocity/angle errors converge first",
            fastest_p != fastest_s,
            "followers settle "
            + ", ".join(f"{short[c]} {settle_text(position[c][0])}" for c in cases)
            + "; velocity/angle "
            + ", ".join(f"{short[c]} {settle_text(state[c])}" for c in cases),
        ),
        Claim(
            "A",
            _WORDING_A[2],
            "the cheapest case is the one whose followers settle first",
            cheapest == fastest_p,
            f"cheapest {short[cheapest]}, first to settle {short[fastest_p]}",
        ),
    ]


def check_claims(outcomes: Sequence[RunOutcome], *, ts_s: float = 0.1) -> list[Claim]:
    """Every claim of section IV the outcomes can check, experiment by experiment."""
    claims = _case_claims(outcomes)
    for experiment, _name, _title in FLIGHTS:
        found = [
            compare_settling(experiment, _WORDING_FLIGHT[0], outcomes),
            compare_lower(
                experiment,
                _WORDING_FLIGHT[1],
                "followers' formation error RMS",
                lambda m: m.follower_rms_m,
                outcomes,
                unit="m",
            ),
            compare_lower(
                experiment,
                _WORDING_FLIGHT[1] + " (second metric)",
                "followers' IAE",
                lambda m: m.follower_iae_m_s,
                outcomes,
                unit="m s",
                digits=1,
            ),
            compare_lower(
                experiment,
                _WORDING_FLIGHT[2],
                "control total variation",
                lambda m: m.control_tv,
                outcomes,
                unit="m/s^2",
                digits=0,
            ),
            solve_time_claim(experiment, _WORDING_FLIGHT[3], outcomes, ts_s),
            compare_lower(
                experiment,
                "beyond the paper: II against the stronger eq. 25 baseline",
                "followers' formation error RMS",
                lambda m: m.follower_rms_m,
                outcomes,
                unit="m",
                baseline=ALGORITHM_I_EQ25.label,
            ),
        ]
        claims += [c for c in found if c is not None]
    return claims
