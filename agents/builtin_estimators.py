"""The built-in neighbour estimators as plugins of the public API (agents/api.py,
docs/controllers.md "The neighbour estimator"): ``difference`` (the paper's eqs. 4-8),
``kalman`` and ``polynomial`` (agents/estimation.py, docs/model.md section 4); their parameter
structure is the scenario's ``[estimator]`` table itself."""

from __future__ import annotations

from types import MappingProxyType
from typing import Final

from agents.api import EstimatorPlugin, EstimatorSetup
from agents.estimation import NeighbourEstimator
from swarm.core.config import EstimatorConfig


def _build(config: EstimatorConfig, _setup: EstimatorSetup) -> NeighbourEstimator:
    return NeighbourEstimator(
        method=config.method,
        accel_std_mps2=config.kalman_accel_std_mps2,
        position_std_m=config.kalman_position_std_m,
    )


_DESCRIPTIONS: Final = {
    "difference": "the paper's eqs. 4-8 with backward differences",
    "kalman": "a constant-velocity Kalman filter per axis (noisy sensors)",
    "polynomial": "the cubic through the last four measurements (late or lost ones)",
}

ESTIMATOR_BUILTINS: Final = MappingProxyType(
    {
        name: EstimatorPlugin(
            name=name, params=EstimatorConfig, build=_build, description=description
        )
        for name, description in _DESCRIPTIONS.items()
    }
)
"""The built-in estimator plugins by name; their ``params`` is the ``[estimator]`` table."""
