"""What ``swarm reproduce paper`` runs: the paper's section IV as a list of runs, and the
fingerprint of that list (docs/model.md section 10, docs/reproduce/report.md).

- A. parameter comparison: Algorithm I (the printed eq. 31) on paper-straight with four (k1, k2)
  cases (the paper's Table 3 is not in its text; Case 3 is the project's pair, docs/model.md
  section 9).
- B, C, D: paper-straight, paper-turn, paper-8, each flown by Algorithm I (eq. 31, the paper's
  literal Algorithm I), Algorithm I with the full law of eq. 25 (the stronger baseline),
  Algorithm II (the DMPC) and the QP baseline.

Every run is flown for each of ``seeds`` seeds (0..K-1). In these scenarios the seed changes only
the ACO's draws (no sensor noise, the paper's deterministic wind): Algorithm I and the QP fly the
same trajectory for every seed, which the report checks rather than assumes.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from swarm.core import config as cfg

GAIN_CASES: tuple[tuple[float, float], ...] = ((0.5, 2.0), (1.0, 4.0), (0.5, 8.0), (2.0, 10.0))
"""(k1, k2) of cases 1-4 of experiment A (Case 3 is the project's Algorithm I pair)."""

DEFAULT_SEEDS = 5
"""Seeds per run: the smallest one-sided p of a paired test over 5 seeds is 1/32 = 0.031."""


@dataclass(frozen=True)
class Algorithm:
    """One controller of experiments B-D: its report label, controller kind and fields."""

    label: str
    kind: str
    fields: tuple[tuple[str, object], ...] = ()


ALGORITHM_I = Algorithm("Algorithm I", "backstepping", (("controller.backstepping.law", "eq31"),))
ALGORITHM_I_EQ25 = Algorithm(
    "Algorithm I, eq. 25", "backstepping", (("controller.backstepping.law", "eq25"),)
)
ALGORITHM_II = Algorithm("Algorithm II", "dmpc")
QP_BASELINE = Algorithm("QP baseline", "qp")
ALGORITHMS: tuple[Algorithm, ...] = (ALGORITHM_I, ALGORITHM_I_EQ25, ALGORITHM_II, QP_BASELINE)

FLIGHTS: tuple[tuple[str, str, str], ...] = (
    ("B", "paper-straight", "straight flight, 4 UAVs"),
    ("C", "paper-turn", "variable turning radius, 4 UAVs"),
    ("D", "paper-8", "8 UAVs (Table 4)"),
)
"""(experiment, scenario, title) of the flights compared."""


@dataclass(frozen=True)
class PlannedRun:
    """One run of the reproduction: experiment, label, seed and the resolved scenario."""

    experiment: str
    label: str
    seed: int
    scenario: cfg.Scenario

    @property
    def stem(self) -> str:
        """File stem of its recording and figures, e.g. ``B-algorithm-ii-seed3``."""
        keep = "".join(c if c.isalnum() else "-" for c in self.label.lower())
        return f"{self.experiment}-" + "-".join(p for p in keep.split("-") if p) + f"-s{self.seed}"


def case_label(index: int, k1: float, k2: float) -> str:
    return f"Case {index} (k1 = {k1:g}, k2 = {k2:g})"


def plan(steps: int | None = None, seeds: int = DEFAULT_SEEDS) -> list[PlannedRun]:
    """Every run of the reproduction, experiment by experiment, seed fastest."""
    if seeds < 1:
        raise ValueError(f"--seeds: must be >= 1, got {seeds}")
    runs: list[PlannedRun] = []
    base = cfg.load_scenario("paper-straight")
    for i, (k1, k2) in enumerate(GAIN_CASES, start=1):
        for seed in range(seeds):
            s = cfg.apply_overrides(
                base,
                source="reproduce",
                steps=steps,
                seed=seed,
                controller="backstepping",
                fields={
                    "controller.backstepping.law": "eq31",
                    "controller.backstepping.k1": k1,
                    "controller.backstepping.k2": k2,
                },
            )
            runs.append(PlannedRun("A", case_label(i, k1, k2), seed, s))
    for experiment, name, _title in FLIGHTS:
        scenario = cfg.load_scenario(name)
        for algorithm in ALGORITHMS:
            for seed in range(seeds):
                s = cfg.apply_overrides(
                    scenario,
                    source=name,
                    steps=steps,
                    seed=seed,
                    controller=algorithm.kind,
                    fields=dict(algorithm.fields),
                )
                runs.append(PlannedRun(experiment, algorithm.label, seed, s))
    return runs


def fingerprint(runs: list[PlannedRun], claim_source: Path) -> str:
    """SHA-256 (hex, first 16 digits) of what determines the report's numbers: every run's
    experiment, label, seed and resolved configuration (the scenario files with every
    default), and the source of the claim definitions (``claim_source``). The code that flies
    the runs is checked by re-running some of them (tests/cli/test_reproduce_report.py)."""
    h = hashlib.sha256()
    for run in runs:
        h.update(json.dumps([run.experiment, run.label, run.seed]).encode())
        h.update(cfg.to_json(run.scenario))
    h.update(claim_source.read_bytes())
    return h.hexdigest()[:16]
