"""The world's truth, free of transport: UAV states, wind, sensors and the reference.

:class:`WorldModel` owns the true state of all N UAVs and simulated time. It builds each
agent's sensor bundle for step k and integrates the plant over one control period with the
inputs it is given (zero-order hold). The process loop (world/node.py) drives it from a Bus.
"""

from __future__ import annotations

from collections.abc import Sequence

import msgspec
import numpy as np

from swarm.core.admission import WORLD_PUBLISHER
from swarm.core.config import GustWind, Scenario
from swarm.core.dynamics import PlantLimits, saturate_input, step_rk4
from swarm.core.dynamics import warm_up as warm_up_dynamics
from swarm.core.frames import FloatArray
from swarm.core.messages import Navigation, ReferenceSample, Sensors, VisionMeasurement
from swarm.core.wind_field import WindField
from world.reference import ReferenceTrajectory
from world.sensors import navigation, vision
from world.wind import build_wind

WORLD = WORLD_PUBLISHER


def world_rng(seed: int, stream: int) -> np.random.Generator:
    """World generators derived from the run seed: stream 0 wind, 1 sensors."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0, stream)))


def initial_states(scenario: Scenario) -> FloatArray:
    """x(0) of every UAV, (N, 6): the scenario's positions, speed (v_min if unset), heading."""
    init = scenario.initial
    n = scenario.n_agents
    x = np.zeros((n, 6))
    x[:, :3] = np.asarray(init.positions_m, dtype=np.float64)
    x[:, 3] = init.speed_mps if init.speed_mps is not None else scenario.vehicle.v_min_mps
    x[:, 4] = init.heading_rad if init.heading_rad is not None else scenario.reference.heading_rad
    x[:, 5] = init.gamma_rad
    return x


class WorldModel:
    """Truth of one run; ``step`` counts control periods from 0."""

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        ts = scenario.time.ts_s
        self.duration_s = ts * scenario.time.steps
        self.limits = PlantLimits.from_config(scenario.vehicle)
        self.reference = ReferenceTrajectory.from_config(
            scenario.reference, duration_s=self.duration_s
        )
        # Gust events of [faults] are gust components added to the scenario's wind.
        gusts = [
            GustWind(start_s=g.start_s, duration_s=g.duration_s, amplitude_mps=g.amplitude_mps)
            for g in scenario.faults.gust
        ]
        wind_config = msgspec.structs.replace(
            scenario.wind, components=[*scenario.wind.components, *gusts]
        )
        self.wind: WindField = build_wind(
            wind_config,
            duration_s=self.duration_s + ts,
            dt_s=ts / scenario.time.substeps / 2.0,
            airspeed_mps=scenario.reference.speed_mps,
            rng=world_rng(scenario.seed, 0),
        )
        self._sensor_rng = world_rng(scenario.seed, 1)
        self.set_sensing(scenario.formation.sensing)
        self.step = 0
        self.x = initial_states(scenario)
        self.u_applied = np.zeros((scenario.n_agents, 3))
        warm_up_dynamics()  # the compiled integrator, before step 0 rather than in it

    def set_sensing(self, edges: Sequence[tuple[int, int]]) -> None:
        """Which UAV observes which (1-based (observer, observed) pairs), from now on."""
        pairs = sorted((o - 1, t - 1) for o, t in edges)
        self._observers = np.array([o for o, _ in pairs], dtype=np.int64)
        self._targets = np.array([t for _, t in pairs], dtype=np.int64)

    @property
    def t_s(self) -> float:
        return self.step * self.scenario.time.ts_s

    def wind_now(self) -> FloatArray:
        return self.wind.velocity(self.t_s, self.x[:, :3])

    def sensor_bundles(self) -> list[Sensors]:
        """Each agent's sensors at the current step (publisher/seq to be stamped by the caller)."""
        t = self.t_s
        w = self.wind_now()
        nav = navigation(self.x, w, self.scenario.sensors, self._sensor_rng)
        seen = vision(
            self.x, self._observers, self._targets, self.scenario.sensors, self._sensor_rng
        )
        per_agent: list[list[VisionMeasurement]] = [[] for _ in range(self.scenario.n_agents)]
        # Python floats via tolist() (the same values as float() of each element, converted in
        # one call per array).
        visible = np.flatnonzero(seen.visible)
        observers: list[int] = seen.observer[visible].tolist()
        targets: list[int] = seen.target[visible].tolist()
        ranges: list[float] = seen.range_m[visible].tolist()
        azimuths: list[float] = seen.azimuth_rad[visible].tolist()
        elevations: list[float] = seen.elevation_rad[visible].tolist()
        for observer, target, range_m, azimuth, elevation in zip(
            observers, targets, ranges, azimuths, elevations, strict=True
        ):
            per_agent[observer].append(
                VisionMeasurement(
                    target=target + 1,
                    range_m=range_m,
                    azimuth_rad=azimuth,
                    elevation_rad=elevation,
                    t_s=t,
                )
            )
        ref = self.reference.sample(t)
        reference = ReferenceSample(
            pos_m=_vec3(ref.pos_m),
            state=_vec3(ref.state),
            state_rate=_vec3(ref.state_rate),
            input_mps2=_vec3(ref.input_mps2),
        )
        positions: list[list[float]] = nav.pos_m.tolist()
        velocities: list[list[float]] = nav.ground_velocity_mps.tolist()
        airspeeds: list[float] = nav.airspeed_mps.tolist()
        chis: list[float] = nav.chi_rad.tolist()
        gammas: list[float] = nav.gamma_rad.tolist()
        bundles = []
        for i in range(self.scenario.n_agents):
            bundles.append(
                Sensors(
                    publisher=WORLD,
                    step=self.step,
                    seq=0,
                    agent=i + 1,
                    t_s=t,
                    nav=Navigation(
                        pos_m=tuple(positions[i]),  # type: ignore[arg-type]
                        ground_velocity_mps=tuple(velocities[i]),  # type: ignore[arg-type]
                        airspeed_mps=airspeeds[i],
                        chi_rad=chis[i],
                        gamma_rad=gammas[i],
                    ),
                    vision=per_agent[i],
                    reference=reference if i == 0 else None,
                )
            )
        return bundles

    def advance(self, commands_mps2: FloatArray) -> None:
        """Apply the commanded inputs (N, 3) over one period: saturate, hold, integrate."""
        u = saturate_input(np.asarray(commands_mps2, dtype=np.float64), self.u_applied, self.limits)
        ts = self.scenario.time.ts_s
        self.x = step_rk4(
            self.x,
            u,
            t_s=self.t_s,
            dt_s=ts,
            substeps=self.scenario.time.substeps,
            wind=self.wind,
            limits=self.limits,
        )
        self.u_applied = u
        self.step += 1


def _vec3(a: FloatArray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))
