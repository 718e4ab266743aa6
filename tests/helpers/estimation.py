"""State comparison with a wrapped heading, shared by tests/unit/test_estimation.py and
tests/property/test_estimation_properties.py (docs/model.md section 4)."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.core.frames import wrap_angle


def assert_state_close(got: np.ndarray, expected: np.ndarray, atol: float) -> None:
    assert got[0] == pytest.approx(expected[0], abs=atol)
    assert float(wrap_angle(got[1] - expected[1])) == pytest.approx(0.0, abs=atol)
    assert got[2] == pytest.approx(expected[2], abs=atol)
