"""The ideal sensor configuration and a UAV state at a position, shared by the unit and
property tests of the sensors (docs/model.md section 3)."""

from __future__ import annotations

from swarm.core.config import SensorConfig

IDEAL = SensorConfig()


def uav_state(pos: tuple[float, float, float], chi: float = 0.0, gamma: float = 0.0) -> list[float]:
    return [*pos, 10.0, chi, gamma]
