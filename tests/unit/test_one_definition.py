"""Each piece of the agents' math exists once (docs/decisions.md, "The backstepping law once").

The DMPC's compiled rollout applies agents.backstepping.backstepping_law, the function the
readable vectorised API maps, so its first input is that API's result bit for bit (not within a
tolerance, as test_prediction.py checks the documented scheme); and no module imports another
module's private (underscored) name.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.backstepping import backstepping_input
from agents.prediction import (
    CostWeights,
    InputLimits,
    TrackingProblem,
    predict,
    rollout,
    wrap_heading,
)

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("agents", "world", "swarm", "benchmarks")
WEIGHTS = CostWeights(np.ones(6), np.ones(6), np.ones(3), np.ones(3))


def _problem(rng: np.random.Generator, n_refs: int) -> TrackingProblem:
    limits = InputLimits(
        a_max_mps2=rng.uniform(0.5, 6.0, 3),
        da_max_mps2=rng.uniform(0.2, 6.0, 3),
        v_min_mps=1.0,
        v_max_mps=20.0,
        gamma_max_rad=0.6,
    )
    own_pos = rng.normal(0.0, 5.0, 3)
    return TrackingProblem(
        own_pos_m=own_pos,
        # v within [v_min, v_max]: the rollout starts from the state itself, unclamped.
        own_state=np.array(
            [rng.uniform(1.0, 20.0), rng.uniform(-math.pi, math.pi), rng.uniform(-0.5, 0.5)]
        ),
        u_prev_mps2=rng.uniform(-limits.a_max_mps2, limits.a_max_mps2),
        ref_pos_m=own_pos + rng.normal(0.0, 5.0, (n_refs, 3)),
        ref_state=np.column_stack(
            [
                rng.uniform(1.0, 15.0, n_refs),
                rng.uniform(-math.pi, math.pi, n_refs),
                rng.uniform(-0.4, 0.4, n_refs),
            ]
        ),
        ref_state_rate=rng.normal(0.0, 1.0, (n_refs, 3)) * [0.5, 0.3, 0.05],
        ref_wind_mps=rng.normal(0.0, 1.0, (n_refs, 3)),
        ref_input_mps2=rng.normal(0.0, 1.0, (n_refs, 3)),
        own_wind_mps=rng.normal(0.0, 1.0, 3),
        wind_difference_rate_mps2=rng.normal(0.0, 0.3, 3),
        ts_s=0.1,
        limits=limits,
    )


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n_refs=st.integers(1, 3))
def test_rollout_first_input_is_backstepping_input_bit_for_bit(seed: int, n_refs: int) -> None:
    rng = np.random.default_rng(seed)
    problem = _problem(rng, n_refs)
    horizon = 4
    prediction = predict(problem, horizon)
    k1 = rng.uniform(0.01, 20.0, (6, horizon))
    k2 = rng.uniform(0.01, 20.0, (6, horizon))
    first = rollout(problem, prediction, WEIGHTS, k1, k2).inputs_mps2[:, 0]
    x = np.concatenate([problem.own_pos_m, problem.own_state])
    e = prediction.ref_mean[0] - x
    e[4] = wrap_heading(e[4])
    u = backstepping_input(
        np.tile(e, (6, 1)),
        problem.own_state,
        k1=k1[:, 0],
        k2=k2[:, 0],
        ref_state_rate=prediction.rate_mean,
        wind_difference_mps=prediction.wind_difference,
        wind_difference_rate_mps2=prediction.wind_difference_rate,
        v_min_mps=problem.limits.v_min_mps,
    )
    lim = problem.limits
    up = problem.u_prev_mps2
    u = np.clip(
        np.clip(u, up - lim.da_max_mps2, up + lim.da_max_mps2), -lim.a_max_mps2, lim.a_max_mps2
    )
    np.testing.assert_array_equal(first, u)


def _private_imports(path: Path) -> list[str]:
    """``from module import _name`` statements of one file, as 'module._name'."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.ImportFrom) and node.module is not None:
            found.extend(
                f"{node.module}.{alias.name}" for alias in node.names if alias.name.startswith("_")
            )
    return found


def test_no_module_imports_a_private_name_of_another() -> None:
    offenders = {
        str(path.relative_to(ROOT)): names
        for package in PACKAGES
        for path in sorted((ROOT / package).rglob("*.py"))
        if (names := _private_imports(path))
    }
    assert offenders == {}


def test_the_private_import_check_sees_one(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("from agents.prediction import _predict_kernel, predict\n")
    assert _private_imports(module) == ["agents.prediction._predict_kernel"]
