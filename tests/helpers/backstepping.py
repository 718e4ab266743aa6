"""The backstepping law with the tests' v_min and its matrix form with explicit inverses
(docs/model.md section 6; paper eq. 31), shared by tests/unit/test_backstepping.py and
tests/property/test_backstepping_properties.py."""

from __future__ import annotations

import math

import numpy as np

from agents.backstepping import backstepping_input
from agents.error_model import jacobian

V_MIN = 1.0


def matrix_law(
    e: np.ndarray,
    s: np.ndarray,
    k1: float,
    k2: float,
    rate: np.ndarray,
    dw: np.ndarray,
    dw_dot: np.ndarray,
    v_min: float,
) -> np.ndarray:
    """u = B21^-1 [s_ref_dot + (k1+k2) e2 + J^T e1 + k1 k2 J^-1 e1 + J^-1 ((k1+k2) dw + dw_dot)]."""
    s = np.array([max(s[0], v_min), s[1], s[2]])
    J = jacobian(s)
    J_inv = np.linalg.inv(J)
    B21 = np.diag([1.0, 1.0 / (s[0] * math.cos(s[2])), 1.0 / s[0]])
    e1, e2 = e[:3], e[3:]
    bracket = (
        rate + (k1 + k2) * e2 + J.T @ e1 + k1 * k2 * J_inv @ e1 + J_inv @ ((k1 + k2) * dw + dw_dot)
    )
    result: np.ndarray = np.linalg.inv(B21) @ bracket
    return result


def law(
    e: np.ndarray,
    s: np.ndarray,
    k1: float | np.ndarray,
    k2: float | np.ndarray,
    rate: np.ndarray,
    dw: np.ndarray,
    dw_dot: np.ndarray,
) -> np.ndarray:
    return backstepping_input(
        e,
        s,
        k1=k1,
        k2=k2,
        ref_state_rate=rate,
        wind_difference_mps=dw,
        wind_difference_rate_mps2=dw_dot,
        v_min_mps=V_MIN,
    )
