"""Neighbour state estimation from vision (docs/model.md, section 4; paper eqs. 4-8).

Each vision measurement is first turned into a position (swarm/core/vision.reconstruct_position,
the generalisation of eq. 4/8 to a rotated observer). A track per neighbour then gives its
ground velocity, its state s_j = [v, chi, gamma] from the air velocity va = vg - w_hat (eqs. 6-7
in a form that is correct in every quadrant), the rate of that state and the neighbour's input
estimate u_j = [v_dot, chi_dot v cos(gamma), gamma_dot v].

Three track kinds: ``difference`` (backward differences over the true time between the two
measurements used; eq. 5 is a forward, non-causal difference), ``kalman`` (a constant-velocity
Kalman filter per axis) and ``polynomial`` (the cubic through the last four measurements, at
their true, irregular times: velocity and acceleration at the newest one - the backward
difference lags half a gap - and a late neighbour predicted to the present with them;
docs/faults.md). Each predicts a
stale neighbour forward by its age.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from swarm.core.frames import FloatArray, wrap_angle


@dataclass(frozen=True)
class NeighbourEstimate:
    """What an agent believes about one neighbour at time t (predicted forward by ``age_s``)."""

    pos_m: FloatArray  # (3,) inertial ENU
    ground_velocity_mps: FloatArray  # (3,)
    state: FloatArray  # (3,) [v m/s, chi rad, gamma rad]
    state_rate: FloatArray  # (3,)
    input_mps2: FloatArray  # (3,) estimate of u_j in the neighbour's velocity frame
    age_s: float  # time since the last measurement used


def air_state(air_velocity_mps: FloatArray) -> FloatArray:
    """[v, chi, gamma] of an air-velocity vector (eqs. 6-7, quadrant-correct)."""
    va = np.asarray(air_velocity_mps, dtype=np.float64)
    horizontal = float(np.hypot(va[0], va[1]))
    return np.array(
        [
            math.sqrt(float(va.dot(va))),  # np.linalg.norm of a vector, without its overhead
            float(np.arctan2(va[1], va[0])),
            float(np.arctan2(va[2], horizontal)),
        ]
    )


POLYNOMIAL_POINTS = 4
"""Measurements a 'polynomial' track interpolates: a cubic through the last four."""


def end_derivatives(times_s: FloatArray, positions_m: FloatArray) -> FloatArray:
    """Velocity and acceleration, (2, 3) rows, at the newest of n <= 4 samples (times (n,),
    positions (n, 3)) of the polynomial of degree n - 1 through them (zero acceleration for
    n = 2)."""
    n = times_s.shape[0]
    tau = times_s - times_s[-1]  # the newest sample at 0: a small, well-scaled system
    coefficients = np.linalg.solve(np.vander(tau, n, increasing=True), positions_m)
    result = np.zeros((2, 3))
    result[0] = coefficients[1]
    if n > 2:
        result[1] = 2.0 * coefficients[2]
    return result


MIN_SPEED_MPS = 1e-3
"""Below this horizontal air speed the rates of :func:`state_rate` are those at this speed."""


def state_rate(air_velocity_mps: FloatArray, acceleration_mps2: FloatArray) -> FloatArray:
    """d/dt [v, chi, gamma] of an air velocity va with derivative a (eqs. 6-7 differentiated)."""
    vx, vy, vz = air_velocity_mps
    ax, ay, az = acceleration_mps2
    # Floored: a fixed-wing never hovers or climbs vertically, but an estimate (a noisy
    # measurement, a first fit) may come close; finite rates beat a NaN in the controller.
    h2 = max(vx * vx + vy * vy, MIN_SPEED_MPS**2)
    v2 = h2 + vz * vz
    h = np.sqrt(h2)
    return np.array(
        [
            (vx * ax + vy * ay + vz * az) / np.sqrt(v2),
            (vx * ay - vy * ax) / h2,
            (az * h - vz * (vx * ax + vy * ay) / h) / v2,
        ]
    )


def input_from_state_rate(state: FloatArray, state_rate: FloatArray) -> FloatArray:
    """u = [v_dot, chi_dot v cos(gamma), gamma_dot v]: the inverse of the plant's kinematics."""
    v, gamma = state[0], state[2]
    return np.array([state_rate[0], state_rate[1] * v * np.cos(gamma), state_rate[2] * v])


def state_rate_from_input(state: FloatArray, input_mps2: FloatArray) -> FloatArray:
    """d/dt [v, chi, gamma] = [a_x, a_y / (v cos(gamma)), a_z / v]: the plant's kinematics
    (docs/model.md, section 2), the inverse of :func:`input_from_state_rate`."""
    v, gamma = state[0], state[2]
    u = input_mps2
    return np.array([u[0], u[1] / (v * np.cos(gamma)), u[2] / v])


@dataclass
class _Track:
    t_s: float
    pos: FloatArray
    velocity: FloatArray | None = None
    state: FloatArray | None = None
    state_rate: FloatArray = field(default_factory=lambda: np.zeros(3))
    covariance: FloatArray | None = None  # Kalman: (2, 2) shared by the three axes
    history: list[tuple[float, FloatArray]] = field(default_factory=list)  # polynomial
    derivatives: FloatArray | None = None  # polynomial: (2, 3) velocity, acceleration


class NeighbourEstimator:
    """Tracks of every sensing neighbour of one agent."""

    def __init__(
        self,
        *,
        method: str = "difference",
        accel_std_mps2: float = 2.0,
        position_std_m: float = 0.1,
    ) -> None:
        if method not in ("difference", "kalman", "polynomial"):
            raise ValueError(f"unknown estimator method {method!r}")
        self._method = method
        self._accel_var = accel_std_mps2**2
        self._meas_var = position_std_m**2
        self._tracks: dict[int, _Track] = {}

    def update(self, target: int, pos_m: FloatArray, t_s: float, own_wind_mps: FloatArray) -> None:
        """Fold in one reconstructed position of neighbour ``target`` taken at ``t_s``."""
        pos = np.asarray(pos_m, dtype=np.float64)
        track = self._tracks.get(target)
        if track is None:
            self._tracks[target] = _Track(
                t_s=t_s,
                pos=pos.copy(),
                covariance=np.diag([self._meas_var, 1e2]),
                history=[(t_s, pos.copy())],
            )
            return
        dt = t_s - track.t_s
        if dt <= 0.0:
            return  # a measurement from the past or a repeat: nothing new
        if self._method == "polynomial":
            track.history = [*track.history[-(POLYNOMIAL_POINTS - 1) :], (t_s, pos.copy())]
            track.derivatives = end_derivatives(
                np.array([t for t, _ in track.history]), np.array([p for _, p in track.history])
            )
            track.t_s, track.pos = t_s, pos  # estimate() uses the derivatives from now on
            return
        if self._method == "difference":
            velocity = (pos - track.pos) / dt
            new_pos = pos
        else:
            new_pos, velocity = self._kalman(track, pos, dt)
        state = air_state(velocity - own_wind_mps)
        if track.state is not None:
            delta = state - track.state
            delta[1] = wrap_angle(delta[1])
            track.state_rate = delta / dt
        track.t_s, track.pos, track.velocity, track.state = t_s, new_pos, velocity, state

    def _kalman(self, track: _Track, pos: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = self._accel_var * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        velocity = track.velocity if track.velocity is not None else (pos - track.pos) / dt
        x = np.stack([track.pos, velocity])  # (2, 3): rows position, velocity
        P = track.covariance if track.covariance is not None else np.eye(2)
        x = F @ x
        P = F @ P @ F.T + Q
        gain = P[:, 0] / (P[0, 0] + self._meas_var)
        x = x + np.outer(gain, pos - x[0])
        track.covariance = P - np.outer(gain, P[0, :])
        return x[0], x[1]

    def reset(self) -> None:
        """Forget every track."""
        self._tracks.clear()

    def seen(self, target: int) -> bool:
        """True once neighbour ``target`` has been measured."""
        return target in self._tracks

    def estimate(
        self,
        target: int,
        t_s: float,
        *,
        fallback_velocity_mps: FloatArray,
        own_wind_mps: FloatArray,
        own_wind_rate_mps2: FloatArray | None = None,
    ) -> NeighbourEstimate | None:
        """Best estimate of neighbour ``target`` at ``t_s``; None if it was never seen.

        Before two measurements exist the neighbour's velocity is unknown and
        ``fallback_velocity_mps`` (the agent's own ground velocity) stands in for it.
        """
        track = self._tracks.get(target)
        if track is None:
            return None
        age = max(t_s - track.t_s, 0.0)
        if track.derivatives is not None:
            # Constant acceleration from the newest sample on: the cubic's third derivative
            # (a third difference of four samples) is too noisy to extrapolate with
            # (docs/faults.md: with it, 0.038 m instead of 0.020 m on paper-8 under faults).
            vel, acc = track.derivatives
            ground = vel + acc * age
            air = ground - np.asarray(own_wind_mps)
            wind_rate = np.zeros(3) if own_wind_rate_mps2 is None else own_wind_rate_mps2
            state = air_state(air)
            rate = state_rate(air, acc - wind_rate)
            return NeighbourEstimate(
                pos_m=track.pos + vel * age + 0.5 * acc * age**2,
                ground_velocity_mps=ground,
                state=state,
                state_rate=rate,
                input_mps2=input_from_state_rate(state, rate),
                age_s=age,
            )
        velocity = (
            track.velocity if track.velocity is not None else np.asarray(fallback_velocity_mps)
        )
        state = track.state if track.state is not None else air_state(velocity - own_wind_mps)
        rate = track.state_rate
        predicted = state + rate * age
        predicted[1] = wrap_angle(predicted[1])
        return NeighbourEstimate(
            pos_m=track.pos + velocity * age,
            ground_velocity_mps=np.asarray(velocity, dtype=np.float64),
            state=predicted,
            state_rate=rate.copy(),
            input_mps2=input_from_state_rate(predicted, rate),
            age_s=age,
        )
