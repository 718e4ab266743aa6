"""Properties of the vision model (docs/model.md section 3; paper eq. 8): a measurement and
its inverse reconstruct the target's position.

Moved from tests/unit/test_sensors.py (tests/README.md: property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers.sensors import IDEAL, uav_state
from hypothesis import given, settings
from hypothesis import strategies as st
from strategies import heading, pitch

from swarm.core.vision import reconstruct_position
from world.sensors import vision

coord = st.floats(-100, 100)


@settings(max_examples=300, deadline=None)
@given(
    p_i=st.tuples(coord, coord, coord),
    p_j=st.tuples(coord, coord, coord),
    chi=heading,
    gamma=pitch,
)
def test_vision_then_reconstruct_round_trip(
    p_i: tuple[float, float, float],
    p_j: tuple[float, float, float],
    chi: float,
    gamma: float,
) -> None:
    x = np.array([uav_state(p_i, chi, gamma), uav_state(p_j, 1.0, -0.2)])
    r = vision(x, np.array([0]), np.array([1]), IDEAL, np.random.default_rng(0))
    assert r.range_m[0] == pytest.approx(math.dist(p_i, p_j), rel=1e-12, abs=1e-12)
    p_hat = reconstruct_position(
        x[0, :3], chi, gamma, r.range_m[0], r.azimuth_rad[0], r.elevation_rad[0]
    )
    np.testing.assert_allclose(p_hat, p_j, rtol=0, atol=1e-9 * (1.0 + r.range_m[0]))
