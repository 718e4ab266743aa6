"""numba's compiled kernels: are they in the on-disk cache, and compiling them once.

On a fresh clone every agent process would compile the same kernels at once (eight processes on
two cores: past the startup timeout). The launcher asks :func:`cold_kernels` first and, if any is
missing, runs ``python -m swarm.run.kernels`` - one process that compiles and caches them all -
before it starts the run's processes (docs/architecture.md, "The distributed runtime").
"""

from __future__ import annotations

import logging
import sys
from types import ModuleType

import numpy as np
from numba.core.registry import CPUDispatcher

import agents.aco
import agents.backstepping
import agents.gain_search
import agents.input_search
import agents.prediction
import swarm.core.dynamics

_log = logging.getLogger(__name__)

KERNEL_MODULES: tuple[ModuleType, ...] = (
    swarm.core.dynamics,
    agents.aco,
    agents.backstepping,
    agents.prediction,
    agents.gain_search,
    agents.input_search,
)
"""The modules holding ``numba.njit(cache=True)`` functions."""


def _kernels() -> list[tuple[str, CPUDispatcher]]:
    found = []
    for module in KERNEL_MODULES:
        for name, value in vars(module).items():
            if isinstance(value, CPUDispatcher) and value.__module__ == module.__name__:
                found.append((f"{module.__name__}.{name}", value))
    return found


def cold_kernels() -> list[str]:
    """The kernels with no up-to-date entry in numba's cache (honours ``NUMBA_CACHE_DIR``).

    Reads numba's own cache index (it checks the source file's stamp); that is numba's internal
    API, so if it is not there, every kernel counts as cold (compiling once more costs seconds,
    not correctness).
    """
    cold = []
    for name, kernel in _kernels():
        try:
            index = kernel._cache._cache_file._load_index()  # type: ignore[attr-defined]
        except Exception:
            _log.debug("cannot read numba's cache index of %s", name, exc_info=True)
            index = {}
        if not index:
            cold.append(name)
    return cold


def compile_kernels() -> None:
    """Compile every kernel with the argument types of a run and write numba's cache."""
    agents.aco.warm_up()
    agents.prediction.warm_up()
    agents.gain_search.warm_up()
    agents.input_search.warm_up()
    swarm.core.dynamics.warm_up()
    # The backstepping controller's own entry (Algorithm I, and the DMPC's fallback), with the
    # argument types an agent passes: one UAV's rows.
    one = np.zeros((1, 3))
    agents.backstepping.backstepping_input(
        np.zeros((1, 6)),
        np.array([[6.0, 0.0, 0.0]]),
        k1=0.5,
        k2=8.0,
        ref_state_rate=one,
        wind_difference_mps=one,
        wind_difference_rate_mps2=one,
        v_min_mps=3.0,
    )


if __name__ == "__main__":
    compile_kernels()
    still = cold_kernels()
    if still:
        print(f"not cached after compiling: {still}", file=sys.stderr)
        sys.exit(1)
