"""Hypothesis strategies shared by the property tests of several subjects (tests/README.md).

Angles follow docs/model.md: heading chi in [-pi, pi], pitch gamma inside the +-pi/2 the
error model's Jacobian needs (cos gamma > 0); seeds are numpy Generator seeds.
"""

from __future__ import annotations

import math

from hypothesis import strategies as st

seeds = st.integers(0, 2**32 - 1)
heading = st.floats(-math.pi, math.pi)
pitch = st.floats(-1.4, 1.4)
