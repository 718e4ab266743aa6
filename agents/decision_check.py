"""One period of a controller, guarded: its exception or a malformed decision is a failure.

docs/controllers.md "Failures": an exception raised by ``Controller.step`` or a decision that
is not one (a non-finite input, a plan of the wrong shape, telemetry that is not finite
numbers) never reaches the world; the agent reports it and holds its last command.
"""

from __future__ import annotations

import math
import numbers
import traceback

import numpy as np

from agents.api import Controller, Decision, Observation


def _all_finite(values: np.ndarray) -> bool:
    """Every element finite. A sum with a NaN or an infinity in it is NaN or infinite, so a
    finite sum is the common, cheap answer; only a non-finite one needs the element check
    (it may be the overflow of finite values). Summed in Python over ``tolist()``: for the few
    dozen numbers of a plan that is about half the cost of numpy's reduction."""
    return math.isfinite(sum(values.ravel().tolist())) or bool(np.isfinite(values).all())


def _refusal(decision: object) -> str | None:
    """Why ``decision`` cannot be applied, or None (cheap on the built-ins' arrays: the
    check runs every period, docs/controllers.md "Failures")."""
    if not isinstance(decision, Decision):
        return f"step returned a {type(decision).__name__}, not an agents.api.Decision"
    u = decision.u_mps2
    if not isinstance(u, np.ndarray) or u.dtype.kind not in "fiu":
        u = np.asarray(u)
        if u.dtype.kind not in "fiu":
            return f"u_mps2 must be 3 numbers, got {u.dtype}"
    if u.shape != (3,):
        return f"u_mps2 must be 3 numbers, got shape {u.shape}"
    if not all(map(math.isfinite, u.tolist())):
        return f"non-finite input u_mps2 = {u.tolist()}"
    if decision.plan_mps2 is not None:
        plan = np.asarray(decision.plan_mps2)
        if plan.ndim != 2 or plan.shape[1] != 3 or plan.shape[0] < 1 or plan.dtype.kind != "f":
            return f"plan_mps2 must be (H, 3) floats, got shape {plan.shape} of {plan.dtype}"
        if not _all_finite(plan):
            return "non-finite plan_mps2"
    if decision.gains is not None:
        gains = np.asarray(decision.gains)
        if gains.dtype.kind not in "fiu" or not _all_finite(gains):
            return "gains must be finite numbers"
    if not (isinstance(decision.cost, float | int) and math.isfinite(decision.cost)):
        return f"cost must be a finite number, got {decision.cost!r}"
    for name, value in decision.telemetry.items():
        if not isinstance(name, str) or not name:
            return f"telemetry name {name!r} is not a non-empty string"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"telemetry {name!r} is a {type(value).__name__}, not a number"
        if not math.isfinite(value):
            return f"telemetry {name!r} is not finite: {value!r}"
    return None


def reraise_interrupt(exc: Exception) -> None:
    """Raise KeyboardInterrupt if ``exc`` came from one: Ctrl-C inside compiled code (numba's
    kernels) reaches Python as a SystemError whose cause is the KeyboardInterrupt, and a
    controller failure must not swallow the user's interrupt."""
    seen: set[int] = set()
    cause: BaseException | None = exc
    while cause is not None and id(cause) not in seen:
        seen.add(id(cause))
        if isinstance(cause, KeyboardInterrupt):
            raise KeyboardInterrupt from exc
        cause = cause.__cause__ or cause.__context__


def checked_decision(
    controller: Controller, observation: Observation
) -> tuple[Decision | None, str | None]:
    """(the decision, None), or (None, the traceback or the reason it was refused)."""
    try:
        decision = controller.step(observation)
    except Exception as exc:
        reraise_interrupt(exc)
        return None, traceback.format_exc()
    reason = _refusal(decision)
    if reason is not None:
        return None, reason
    return decision, None
