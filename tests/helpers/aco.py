"""The ACO settings and test cost shared by tests/unit/test_aco.py and
tests/property/test_aco_properties.py (docs/model.md section 7)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from agents.aco import AcoSettings

SMALL = AcoSettings(ants=16, archive=8, iterations=2, q=0.3, xi=0.85, initial=24)


def quadratic(centre: np.ndarray, scale: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    def cost(x: np.ndarray) -> np.ndarray:
        result: np.ndarray = ((x - centre) ** 2 * scale).sum(axis=1)
        return result

    return cost
