"""The wind-field interface the vehicle model integrates through (docs/model.md, section 3).

The models themselves live in world/wind.py (the world owns the wind); the interface is here,
below both world/ and agents/, because an agent propagating a neighbour's state with the
vehicle model (agents/input_record.py) passes it a wind field of its own.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class WindField(Protocol):
    """A wind velocity field."""

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        """Wind at time t_s (s) and positions pos_m (N, 3) m inertial: (N, 3) m/s inertial."""
        ...


_NOWHERE = np.zeros((1, 3))


def uniform_velocity(field: WindField, t_s: float) -> FloatArray:
    """The wind of a field that is uniform in space at time t_s, (3,) m/s: the row every
    position gets from ``field.velocity`` (the models of world/wind.py have a cheaper method
    for it; any other field is asked for one position)."""
    method = getattr(field, "uniform_velocity", None)
    if method is not None:
        w: FloatArray = method(t_s)
        return w
    return np.asarray(field.velocity(t_s, _NOWHERE)[0], dtype=np.float64)


def is_uniform(field: WindField) -> bool:
    """Whether ``field`` says it is uniform in space (paper Assumption 2: its attribute
    ``uniform_in_space`` is True), so that its wind depends on time only."""
    return getattr(field, "uniform_in_space", False) is True
