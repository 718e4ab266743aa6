"""The inverse of the vision measurement model: a neighbour's position from a reading.

The forward model (what the camera measures) is the world's, world/sensors.py; this inverse is
what every agent computes from its readings, so it sits below both (docs/architecture.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def reconstruct_position(
    observer_pos_m: ArrayLike,
    chi_rad: ArrayLike,
    gamma_rad: ArrayLike,
    range_m: ArrayLike,
    azimuth_rad: ArrayLike,
    elevation_rad: ArrayLike,
) -> FloatArray:
    """Neighbour position from a vision reading, inertial, m, shape (..., 3).

    p_j_hat = p_i + C_VI(chi_i, gamma_i) l [cos e cos b, cos e sin b, sin e] (docs/model.md §3.3;
    the paper's eq. 4, and its eq. 8 in the case chi_i = gamma_i = 0). The inverse of
    world.sensors.vision. observer_pos_m (..., 3); the angles and range broadcast over ``...``.
    """
    p = np.asarray(observer_pos_m, dtype=np.float64)
    chi = np.asarray(chi_rad, dtype=np.float64)
    gamma = np.asarray(gamma_rad, dtype=np.float64)
    rng_m = np.asarray(range_m, dtype=np.float64)
    az = np.asarray(azimuth_rad, dtype=np.float64)
    el = np.asarray(elevation_rad, dtype=np.float64)
    fwd = rng_m * np.cos(el) * np.cos(az)
    left = rng_m * np.cos(el) * np.sin(az)
    up = rng_m * np.sin(el)
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    horiz = cg * fwd - sg * up  # component along the horizontal heading
    offset = np.stack([cc * horiz - sc * left, sc * horiz + cc * left, sg * fwd + cg * up], axis=-1)
    return np.asarray(p + offset, dtype=np.float64)
