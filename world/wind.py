"""Wind fields w(p, t), inertial ENU, m/s (docs/model.md, section 3.1).

Every model here is uniform in space (paper Assumption 2): ``velocity`` returns the same vector
for every position, as a read-only broadcast view of shape (N, 3). Callers that want to write
into the result must copy it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from swarm.core.config import ConstantWind, DrydenWind, GustWind, PaperWind, WindConfig
from swarm.core.wind_field import WindField, is_uniform, uniform_velocity

FloatArray = NDArray[np.float64]


def _uniform(w: FloatArray, pos_m: FloatArray) -> FloatArray:
    return np.broadcast_to(w, (pos_m.shape[0], 3))


@dataclass(frozen=True)
class ConstantWindField:
    """w = velocity_mps, constant, inertial, m/s."""

    uniform_in_space: ClassVar[bool] = True

    velocity_mps: FloatArray
    """(3,) m/s, where the air moves to."""

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        return _uniform(self.velocity_mps, pos_m)

    def uniform_velocity(self, t_s: float) -> FloatArray:
        """The wind at time t_s, (3,) m/s (the same everywhere)."""
        return self.velocity_mps


@dataclass(frozen=True)
class PaperWindField:
    """w = A * sin(omega t) per axis; the paper's section IV uses A = (0.7, 0.6, 0.9) m/s and
    omega = (0.5, 0.7, 0.6) rad/s."""

    uniform_in_space: ClassVar[bool] = True

    amplitude_mps: FloatArray
    """(3,) m/s."""
    omega_radps: FloatArray
    """(3,) rad/s."""

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        return _uniform(self.uniform_velocity(t_s), pos_m)

    def uniform_velocity(self, t_s: float) -> FloatArray:
        """The wind at time t_s, (3,) m/s (the same everywhere)."""
        w: FloatArray = self.amplitude_mps * np.sin(self.omega_radps * t_s)
        return w


@dataclass(frozen=True)
class GustWindField:
    """Discrete 1-cosine gust: w = A/2 (1 - cos(2 pi (t - t0) / T)) for t0 <= t <= t0 + T,
    else 0; peak A at t0 + T/2 (MIL-F-8785C discrete gust shape, in time)."""

    uniform_in_space: ClassVar[bool] = True

    start_s: float
    duration_s: float
    amplitude_mps: FloatArray
    """(3,) m/s, inertial."""

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        return _uniform(self.uniform_velocity(t_s), pos_m)

    def uniform_velocity(self, t_s: float) -> FloatArray:
        """The wind at time t_s, (3,) m/s (the same everywhere)."""
        tau = t_s - self.start_s
        if 0.0 <= tau <= self.duration_s and self.duration_s > 0.0:
            shape = 0.5 * (1.0 - math.cos(2.0 * math.pi * tau / self.duration_s))
            w: FloatArray = self.amplitude_mps * shape
            return w
        return np.zeros(3)


@dataclass(frozen=True)
class DrydenWindField:
    """Dryden turbulence sampled on a uniform time grid and linearly interpolated in time.

    ``samples_mps`` (K, 3) holds w at t = k * dt_s, k = 0..K-1, inertial; beyond the last
    sample the last value is held, before t = 0 the first. Build it with :meth:`generate`.
    """

    uniform_in_space: ClassVar[bool] = True

    dt_s: float
    samples_mps: FloatArray

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        return _uniform(self.uniform_velocity(t_s), pos_m)

    def uniform_velocity(self, t_s: float) -> FloatArray:
        """The wind at time t_s, (3,) m/s (the same everywhere)."""
        last = self.samples_mps.shape[0] - 1
        if last == 0:
            first: FloatArray = self.samples_mps[0]
            return first
        pos = min(max(t_s / self.dt_s, 0.0), float(last))
        k = min(int(pos), last - 1)
        frac = pos - k
        w: FloatArray = (1.0 - frac) * self.samples_mps[k] + frac * self.samples_mps[k + 1]
        return w

    @classmethod
    def generate(
        cls,
        *,
        sigma_mps: tuple[float, float, float],
        length_m: tuple[float, float, float],
        airspeed_mps: float,
        duration_s: float,
        dt_s: float,
        rng: np.random.Generator,
        heading_rad: float = 0.0,
    ) -> DrydenWindField:
        """Draw one realisation of Dryden turbulence over [0, duration_s].

        Form filters (MIL-F-8785C, temporal form with tau = L / V):
            H_u(s) ~ 1 / (1 + tau_u s),
            H_v(s), H_w(s) ~ (1 + sqrt(3) tau s) / (1 + tau s)^2,
        each scaled so that its stationary output std is exactly sigma. The filters are
        discretised exactly (state transition expm(A dt), process-noise covariance
        P - Ad P Ad^T), started from their stationary distribution, and driven by white noise
        from ``rng``. The gust components u, v, w are put on the axes of a frame rotated by
        ``heading_rad`` about z (u along the heading, v to its left, w up); heading 0 puts them
        on the inertial x, y, z axes. The field does not vary in space.
        """
        if airspeed_mps <= 0.0 or dt_s <= 0.0:
            raise ValueError("airspeed_mps and dt_s must be > 0")
        n = math.ceil(max(duration_s, 0.0) / dt_s) + 2
        gusts = np.zeros((n, 3))
        for axis in range(3):
            if sigma_mps[axis] > 0.0:
                tau = length_m[axis] / airspeed_mps
                a, c = _form_filter(tau, second_order=axis > 0)
                gusts[:, axis] = _stationary_series(a, c, sigma_mps[axis], dt_s, n, rng)
        ch, sh = math.cos(heading_rad), math.sin(heading_rad)
        rot = np.array([[ch, -sh, 0.0], [sh, ch, 0.0], [0.0, 0.0, 1.0]])
        return cls(dt_s=dt_s, samples_mps=gusts @ rot.T)


def _form_filter(tau_s: float, *, second_order: bool) -> tuple[FloatArray, FloatArray]:
    """(A, C) of the Dryden form filter in controllable canonical form, input on the last state."""
    if not second_order:
        return np.array([[-1.0 / tau_s]]), np.array([[1.0 / tau_s]])
    a = np.array([[0.0, 1.0], [-1.0 / tau_s**2, -2.0 / tau_s]])
    c = np.array([[1.0 / tau_s**2, math.sqrt(3.0) / tau_s]])
    return a, c


def _psd_sqrt(m: FloatArray) -> FloatArray:
    """S with S S^T = m for a symmetric positive semi-definite m (tiny negative eigenvalues
    from round-off are set to 0)."""
    vals, vecs = np.linalg.eigh(0.5 * (m + m.T))
    return np.asarray(vecs * np.sqrt(np.clip(vals, 0.0, None)), dtype=np.float64)


def _stationary_series(
    a: FloatArray, c: FloatArray, sigma: float, dt_s: float, n: int, rng: np.random.Generator
) -> FloatArray:
    """n samples, spaced dt_s, of the stationary output of dx = A x dt + B dW, y = C x, scaled
    to std sigma. Exact discretisation; the recursion runs in scipy.signal.lfilter."""
    from scipy import linalg, signal  # here: importing scipy.signal costs ~0.5 s per process

    m = a.shape[0]
    b = np.zeros((m, 1))
    b[-1, 0] = 1.0
    p = linalg.solve_continuous_lyapunov(a, -b @ b.T)
    scale = sigma / math.sqrt(float((c @ p @ c.T)[0, 0]))
    ad = linalg.expm(a * dt_s)
    noise_sqrt = _psd_sqrt(p - ad @ p @ ad.T)
    # z_0 = 0, z_{k+1} = Ad z_k + inject_k with inject_0 = x_0 ~ N(0, P): then z_{k+1} = x_k.
    inject = np.empty((n + 1, m))
    inject[0] = _psd_sqrt(p) @ rng.standard_normal(m)
    inject[1:] = rng.standard_normal((n, m)) @ noise_sqrt.T
    y = np.zeros(n + 1)
    for i in range(m):
        num, den = signal.ss2tf(ad, np.eye(m), c, np.zeros((1, m)), input=i)
        y += signal.lfilter(num[0], den, inject[:, i])
    return np.asarray(scale * y[1:], dtype=np.float64)


@dataclass(frozen=True)
class SumWindField:
    """The sum of several wind fields."""

    components: tuple[WindField, ...] = field(default_factory=tuple)

    @property
    def uniform_in_space(self) -> bool:
        """Uniform when every component is (paper Assumption 2)."""
        return all(is_uniform(c) for c in self.components)

    def velocity(self, t_s: float, pos_m: FloatArray) -> FloatArray:
        total = np.zeros((pos_m.shape[0], 3))
        for component in self.components:
            total += component.velocity(t_s, pos_m)
        return total

    def uniform_velocity(self, t_s: float) -> FloatArray:
        """The wind at time t_s, (3,) m/s: each row of :meth:`velocity`, summed in the same
        order (0 + w_1 + w_2 + ..., so the values are equal to the last bit)."""
        total = np.zeros(3)
        for component in self.components:
            total += uniform_velocity(component, t_s)
        return total


def build_wind(
    config: WindConfig,
    *,
    duration_s: float,
    dt_s: float,
    airspeed_mps: float,
    rng: np.random.Generator,
    heading_rad: float = 0.0,
) -> WindField:
    """The wind of a scenario: the sum of its components (docs/model.md, section 3.1).

    ``dt_s`` is the time grid of the Dryden realisations (use the RK4 stage spacing or finer),
    ``airspeed_mps`` the speed used for Dryden components that leave theirs unset (the
    reference speed), ``heading_rad`` the direction of the Dryden longitudinal gust. Dryden
    components draw from ``rng`` in the order they are listed; other components draw nothing.
    """
    fields: list[WindField] = []
    for comp in config.components:
        if isinstance(comp, PaperWind):
            fields.append(
                PaperWindField(
                    amplitude_mps=np.array(comp.amplitude_mps, dtype=np.float64),
                    omega_radps=np.array(comp.omega_radps, dtype=np.float64),
                )
            )
        elif isinstance(comp, ConstantWind):
            fields.append(ConstantWindField(np.array(comp.velocity_mps, dtype=np.float64)))
        elif isinstance(comp, GustWind):
            fields.append(
                GustWindField(
                    start_s=comp.start_s,
                    duration_s=comp.duration_s,
                    amplitude_mps=np.array(comp.amplitude_mps, dtype=np.float64),
                )
            )
        elif isinstance(comp, DrydenWind):
            speed = comp.airspeed_mps if comp.airspeed_mps is not None else airspeed_mps
            fields.append(
                DrydenWindField.generate(
                    sigma_mps=comp.sigma_mps,
                    length_m=comp.length_m,
                    airspeed_mps=speed,
                    duration_s=duration_s,
                    dt_s=dt_s,
                    rng=rng,
                    heading_rad=heading_rad,
                )
            )
    if not fields:
        return ConstantWindField(np.zeros(3))
    if len(fields) == 1:
        return fields[0]
    return SumWindField(tuple(fields))
