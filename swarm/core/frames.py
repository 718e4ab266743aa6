"""Frames and angles shared by the world and the agents (docs/model.md, section 1).

Inertial frame I is ENU (z up). The velocity frame V is forward-left-up with x along the air
velocity; ``C_VI(chi, gamma) = Rz(chi) Ry(-gamma)`` maps V coordinates to I coordinates.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angles to (-pi, pi], rad."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def velocity_to_inertial(chi_rad: ArrayLike, gamma_rad: ArrayLike) -> FloatArray:
    """C_VI(chi, gamma) = Rz(chi) Ry(-gamma), shape (..., 3, 3).

    Its first column is the unit air-velocity direction [cg cc, cg sc, sg] in I.
    """
    chi = np.asarray(chi_rad, dtype=np.float64)
    gamma = np.asarray(gamma_rad, dtype=np.float64)
    cc, sc = np.cos(chi), np.sin(chi)
    cg, sg = np.cos(gamma), np.sin(gamma)
    zero = np.zeros_like(cc * cg)
    return np.stack(
        [
            np.stack([cg * cc, -sc + zero, -sg * cc], axis=-1),
            np.stack([cg * sc, cc + zero, -sg * sc], axis=-1),
            np.stack([sg + zero, zero, cg + zero], axis=-1),
        ],
        axis=-2,
    )


def direction(chi_rad: ArrayLike, gamma_rad: ArrayLike) -> FloatArray:
    """Unit vector along the air velocity in I, [cg cc, cg sc, sg], shape (..., 3)."""
    chi = np.asarray(chi_rad, dtype=np.float64)
    gamma = np.asarray(gamma_rad, dtype=np.float64)
    cg = np.cos(gamma)
    parts = [cg * np.cos(chi), cg * np.sin(chi), np.sin(gamma) + 0.0 * chi]
    if chi.ndim == 0 and gamma.ndim == 0:  # one direction (every agent, every step): no stack
        return np.array(parts)
    return np.stack(parts, axis=-1)


def circular_mean(angles_rad: ArrayLike, axis: int = 0) -> FloatArray:
    """Mean direction of angles along ``axis``, rad (atan2 of the mean sine and cosine)."""
    a = np.asarray(angles_rad, dtype=np.float64)
    result: FloatArray = np.arctan2(axis_mean(np.sin(a), axis), axis_mean(np.cos(a), axis))
    return result


def axis_mean(a: FloatArray, axis: int = 0) -> FloatArray:
    """``a.mean(axis)`` bit for bit (numpy's mean is this sum, then this division) without the
    generic method's overhead: it is called several times per agent and step."""
    result: FloatArray = np.add.reduce(a, axis=axis) / a.shape[axis]
    return result
