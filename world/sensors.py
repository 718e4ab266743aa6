"""Synthetic sensors: own navigation and vision of neighbours (docs/model.md, sections 3.2 and 3.3).

All functions are vectorised: over UAVs (N) for navigation, over sensing edges (E) for vision.
Noise is drawn from the passed ``numpy.random.Generator`` only when its std is > 0, so a
noise-free run leaves the generator untouched.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.core.config import SensorConfig
from swarm.core.dynamics import air_velocity
from swarm.core.frames import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class NavigationReading:
    """Own navigation of every UAV, as measured."""

    pos_m: FloatArray
    """(N, 3) m, inertial ENU."""
    ground_velocity_mps: FloatArray
    """(N, 3) m/s, inertial ENU."""
    airspeed_mps: FloatArray
    """(N,) m/s."""
    chi_rad: FloatArray
    """(N,) rad, wrapped to (-pi, pi]."""
    gamma_rad: FloatArray
    """(N,) rad."""


@dataclass(frozen=True)
class VisionReading:
    """One measurement per sensing edge, in the observer's velocity frame."""

    observer: IntArray
    """(E,) 0-based index of the observing UAV."""
    target: IntArray
    """(E,) 0-based index of the observed UAV."""
    range_m: FloatArray
    """(E,) m, >= 0."""
    azimuth_rad: FloatArray
    """(E,) rad, atan2(r_V.y, r_V.x): positive to the left of the air velocity."""
    elevation_rad: FloatArray
    """(E,) rad, positive above the observer's velocity-frame x-y plane."""
    visible: NDArray[np.bool_]
    """(E,) True when the target is within range and field of view. The readings of invisible
    edges are still filled in; the consumer must drop them."""


def navigation(
    x: FloatArray, wind_mps: FloatArray, cfg: SensorConfig, rng: np.random.Generator
) -> NavigationReading:
    """Own navigation from the true state x (N, 6) and the wind at each UAV (N, 3) m/s.

    Optional independent Gaussian noise: ``nav_position_noise_std_m`` on each position axis,
    ``nav_velocity_noise_std_mps`` on each ground-velocity axis and on the airspeed (clipped
    to >= 0), ``nav_angle_noise_std_rad`` on chi (then wrapped) and gamma. Draw order:
    position, velocity, airspeed, angles.
    """
    n = x.shape[0]
    pos = np.array(x[:, 0:3])
    vel = air_velocity(x) + wind_mps
    airspeed = np.array(x[:, 3])
    chi = np.array(x[:, 4])
    gamma = np.array(x[:, 5])
    if cfg.nav_position_noise_std_m > 0.0:
        pos += cfg.nav_position_noise_std_m * rng.standard_normal((n, 3))
    if cfg.nav_velocity_noise_std_mps > 0.0:
        vel += cfg.nav_velocity_noise_std_mps * rng.standard_normal((n, 3))
        airspeed = np.maximum(
            airspeed + cfg.nav_velocity_noise_std_mps * rng.standard_normal(n), 0.0
        )
    if cfg.nav_angle_noise_std_rad > 0.0:
        noise = cfg.nav_angle_noise_std_rad * rng.standard_normal((2, n))
        chi = wrap_angle(chi + noise[0])
        gamma += noise[1]
    return NavigationReading(
        pos_m=pos, ground_velocity_mps=vel, airspeed_mps=airspeed, chi_rad=chi, gamma_rad=gamma
    )


def vision(
    x: FloatArray,
    observers: NDArray[np.integer],
    targets: NDArray[np.integer],
    cfg: SensorConfig,
    rng: np.random.Generator,
) -> VisionReading:
    """Range, azimuth and elevation of each target seen from its observer (docs/model.md §3.3).

    x (N, 6) true states; observers, targets (E,) 0-based indices. r = p_j - p_i (inertial);
    r_V = C_VI(chi_i, gamma_i)^T r; range |r|, azimuth atan2(r_V.y, r_V.x), elevation
    asin(r_V.z / range) (computed as atan2(r_V.z, hypot(r_V.x, r_V.y)), better conditioned
    near +-pi/2); a target at range 0 reads azimuth = elevation = 0.

    ``visible``: range <= ``max_range_m`` and angle between r and the observer's velocity-frame
    x axis <= ``fov_half_angle_rad`` (None: unlimited), evaluated on the true geometry.
    Gaussian noise with ``vision_noise_std`` on (range, azimuth, elevation) when any std is
    > 0 (one (E, 3) draw); the noisy range is clipped to >= 0, the azimuth wrapped, the
    elevation clipped to [-pi/2, pi/2].
    """
    obs = np.asarray(observers, dtype=np.intp)
    tgt = np.asarray(targets, dtype=np.intp)
    r = x[tgt, 0:3] - x[obs, 0:3]
    chi, gamma = x[obs, 4], x[obs, 5]
    cc, sc, cg, sg = np.cos(chi), np.sin(chi), np.cos(gamma), np.sin(gamma)
    horiz = cc * r[:, 0] + sc * r[:, 1]  # r along the horizontal heading
    fwd = cg * horiz + sg * r[:, 2]
    left = cc * r[:, 1] - sc * r[:, 0]
    up = cg * r[:, 2] - sg * horiz
    rng_m = np.sqrt(fwd * fwd + left * left + up * up)
    azimuth = np.arctan2(left, fwd)
    # = asin(up / range), but well conditioned near +-pi/2 and 0 at range 0
    elevation = np.arctan2(up, np.hypot(fwd, left))

    visible = np.ones(obs.shape[0], dtype=np.bool_)
    if cfg.max_range_m is not None:
        visible &= rng_m <= cfg.max_range_m
    if cfg.fov_half_angle_rad is not None:
        visible &= fwd >= rng_m * np.cos(min(cfg.fov_half_angle_rad, np.pi))

    std = np.asarray(cfg.vision_noise_std, dtype=np.float64)
    if np.any(std > 0.0):
        noise = rng.standard_normal((obs.shape[0], 3)) * std
        rng_m = np.maximum(rng_m + noise[:, 0], 0.0)
        azimuth = wrap_angle(azimuth + noise[:, 1])
        elevation = np.clip(elevation + noise[:, 2], -np.pi / 2, np.pi / 2)
    return VisionReading(
        observer=obs,
        target=tgt,
        range_m=rng_m,
        azimuth_rad=azimuth,
        elevation_rad=elevation,
        visible=visible,
    )
