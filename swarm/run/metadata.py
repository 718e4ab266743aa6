"""The ``run`` metadata record of a recording (docs/architecture.md, "Roles and the bus"), in a
module of its own so that the recorder process need not import the in-process runner (and with
it the world's and the agents' code) to write it."""

from __future__ import annotations

import datetime as _dt
from importlib.metadata import PackageNotFoundError, version

from swarm.core import config as cfg


def _package_version() -> str:
    try:
        return version("uav-swarm-sil")
    except PackageNotFoundError:
        return "unknown"


def run_metadata(scenario: cfg.Scenario, *, mode: str) -> dict[str, str]:
    """The ``run`` metadata record of a recording."""
    return {
        "scenario": scenario.name,
        "controller": scenario.controller.kind,
        "agents": str(scenario.n_agents),
        "steps": str(scenario.time.steps),
        "seed": str(scenario.seed),
        "ts_s": repr(scenario.time.ts_s),
        "mode": mode,
        "version": _package_version(),
        "created_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
    }
