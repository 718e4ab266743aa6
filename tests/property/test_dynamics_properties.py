"""Properties of the plant's input saturation (docs/model.md section 2): both the amplitude
and the rate limit hold, and a feasible command passes unchanged.

Moved from tests/unit/test_dynamics.py (tests/README.md: property tests)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from swarm.core.dynamics import (
    PlantLimits,
    saturate_input,
)

_inputs = arrays(np.float64, (4, 3), elements=st.floats(-20, 20))
_bounds = arrays(np.float64, (3,), elements=st.floats(0.0, 10.0))


@settings(max_examples=200, deadline=None)
@given(u_cmd=_inputs, u_prev=_inputs, a_max=_bounds, da_max=_bounds)
def test_saturate_input_respects_both_limits(
    u_cmd: np.ndarray, u_prev: np.ndarray, a_max: np.ndarray, da_max: np.ndarray
) -> None:
    lim = PlantLimits(1.0, 20.0, 0.6, a_max, da_max)
    u = saturate_input(u_cmd, u_prev, lim)
    tol = 1e-12
    assert np.all(np.abs(u) <= a_max + tol)
    prev_in_box = np.abs(u_prev) <= a_max
    rate_bound = np.broadcast_to(da_max, u.shape)
    assert np.all(np.abs(u - u_prev)[prev_in_box] <= rate_bound[prev_in_box] + tol)
    feasible = (np.abs(u_cmd) <= a_max) & (np.abs(u_cmd - u_prev) <= da_max)
    np.testing.assert_allclose(
        u[feasible], u_cmd[feasible], rtol=0, atol=tol
    )  # round-off at bounds
