"""Sensor faults: bundle transforms the world applies (docs/decisions.md, "Faults are transforms").

``noise`` adds zero-mean Gaussian noise of the given standard deviations, ``bias`` adds the
given values, ``stuck`` repeats the reading taken when the fault began (with fresh time stamps:
the sensor still answers, with an old value). Navigation faults act on the position (m, x y z);
vision faults on each measurement's (range m, azimuth rad, elevation rad), per observed UAV.
Each agent's noise comes from its own generator derived from the run seed.
"""

from __future__ import annotations

import msgspec
import numpy as np

from swarm.core.config.faults import SensorFault
from swarm.core.messages import Impairment, Sensors, VisionMeasurement

Vec3 = tuple[float, float, float]


def sensor_fault_rng(seed: int, agent: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(3, agent)))


def _active(fault: SensorFault, t_s: float) -> bool:
    return fault.start_s - 1e-9 <= t_s < fault.end_s - 1e-9


class SensorFaultLayer:
    """Every ``[[faults.sensor]]`` of a run."""

    def __init__(self, faults: list[SensorFault], *, seed: int) -> None:
        self._faults = list(faults)
        self._rngs = {f.agent: sensor_fault_rng(seed, f.agent) for f in self._faults}
        self._stuck: dict[tuple[int, int | None], Vec3] = {}
        """(fault index, target or None for nav) -> the value held."""

    @property
    def active(self) -> bool:
        return bool(self._faults)

    def _transform(self, index: int, fault: SensorFault, key: int | None, value: Vec3) -> Vec3:
        if fault.kind == "noise":
            draw = [float(d) for d in self._rngs[fault.agent].normal(0.0, 1.0, 3)]
            s = fault.value
            return (value[0] + s[0] * draw[0], value[1] + s[1] * draw[1], value[2] + s[2] * draw[2])
        if fault.kind == "bias":
            b = fault.value
            return (value[0] + b[0], value[1] + b[1], value[2] + b[2])
        return self._stuck.setdefault((index, key), value)

    def apply(self, bundle: Sensors) -> tuple[Sensors, list[Impairment]]:
        """The bundle as the faulty sensors deliver it, and what was done to it."""
        impairments: list[Impairment] = []
        nav, vision = bundle.nav, list(bundle.vision)
        for index, fault in enumerate(self._faults):
            if fault.agent != bundle.agent or not _active(fault, bundle.t_s):
                continue
            note = {"target": bundle.agent, "made_step": bundle.step, "action": fault.kind}
            if fault.sensor == "nav":
                pos = self._transform(index, fault, None, nav.pos_m)
                nav = msgspec.structs.replace(nav, pos_m=pos)
                impairments.append(Impairment(link="nav", source=bundle.agent, **note))  # type: ignore[arg-type]
                continue
            for j, m in enumerate(vision):
                reading = (m.range_m, m.azimuth_rad, m.elevation_rad)
                r, az, el = self._transform(index, fault, m.target, reading)
                vision[j] = VisionMeasurement(
                    target=m.target,
                    range_m=max(r, 0.0),
                    azimuth_rad=az,
                    elevation_rad=el,
                    t_s=m.t_s,
                )
                impairments.append(Impairment(link="vision", source=m.target, **note))  # type: ignore[arg-type]
        if not impairments:
            return bundle, impairments
        return msgspec.structs.replace(bundle, nav=nav, vision=vision), impairments
