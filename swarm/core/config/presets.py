"""Named presets: sets of field assignments a command applies with ``--preset NAME``.

A preset is what a user would otherwise type as several ``--set KEY=VALUE`` flags
(swarm/core/config/overrides.py, :func:`~swarm.core.config.overrides.set_fields`): the CLI applies
it after the scenario and the fault shorthands and before the user's own ``--set``, so a
``--set`` of the same field wins (swarm/cli/scenario_input.py). An unknown name is a
:class:`~swarm.core.config.errors.ScenarioError` naming the known ones.

- ``delay-aware``: the delay-aware DMPC that docs/faults.md recommends under vision loss and
  latency ("A delay-aware DMPC (beyond the paper)"): move suppression on the gains
  (``controller.dmpc.gain_change_weight = 1``), the polynomial neighbour track
  (``estimator.method = "polynomial"``) and a 1-s horizon (``controller.dmpc.horizon = 10``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

from swarm.core.config.errors import ScenarioError


@dataclass(frozen=True)
class Preset:
    """One named set of field assignments (dotted path -> TOML-typed value)."""

    name: str
    description: str
    fields: Mapping[str, object]


PRESETS: Final = MappingProxyType(
    {
        p.name: p
        for p in (
            Preset(
                name="delay-aware",
                description="the DMPC for late and lost measurements (docs/faults.md): "
                "move suppression on the gains, the polynomial neighbour track, a 1-s horizon",
                fields=MappingProxyType(
                    {
                        "controller.dmpc.gain_change_weight": 1.0,
                        "estimator.method": "polynomial",
                        "controller.dmpc.horizon": 10,
                    }
                ),
            ),
        )
    }
)
"""The presets by name."""


def preset_fields(names: list[str], *, source: str) -> dict[str, object]:
    """The assignments of the presets ``names``, in order (a later preset's value of a field
    wins); an unknown name raises :class:`ScenarioError` listing the known ones."""
    fields: dict[str, object] = {}
    for name in names:
        preset = PRESETS.get(name)
        if preset is None:
            known = ", ".join(sorted(PRESETS))
            raise ScenarioError(source, "<preset>", f"unknown preset {name!r}; known: {known}")
        fields.update(preset.fields)
    return fields


def describe(preset: Preset) -> str:
    """``a=1, b="x"``: the preset's assignments as the ``--set`` flags they stand for."""
    return ", ".join(
        f'{k}="{v}"' if isinstance(v, str) else f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
        for k, v in preset.fields.items()
    )
