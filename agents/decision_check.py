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


def _refusal(decision: object) -> str | None:
    """Why ``decision`` cannot be applied, or None."""
    if not isinstance(decision, Decision):
        return f"step returned a {type(decision).__name__}, not an agents.api.Decision"
    u = np.asarray(decision.u_mps2)
    if u.shape != (3,) or not np.issubdtype(u.dtype, np.number):
        return f"u_mps2 must be 3 numbers, got shape {u.shape} of {u.dtype}"
    if not np.all(np.isfinite(u)):
        return f"non-finite input u_mps2 = {u.tolist()}"
    if decision.plan_mps2 is not None:
        plan = np.asarray(decision.plan_mps2)
        if plan.ndim != 2 or plan.shape[1] != 3 or plan.shape[0] < 1:
            return f"plan_mps2 must be (H, 3), got shape {plan.shape}"
        if not np.all(np.isfinite(plan)):
            return "non-finite plan_mps2"
    if decision.gains is not None and not np.all(np.isfinite(np.asarray(decision.gains))):
        return "non-finite gains"
    if not (isinstance(decision.cost, numbers.Real) and math.isfinite(decision.cost)):
        return f"cost must be a finite number, got {decision.cost!r}"
    for name, value in decision.telemetry.items():
        if not isinstance(name, str) or not name:
            return f"telemetry name {name!r} is not a non-empty string"
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"telemetry {name!r} is a {type(value).__name__}, not a number"
        if not math.isfinite(value):
            return f"telemetry {name!r} is not finite: {value!r}"
    return None


def checked_decision(
    controller: Controller, observation: Observation
) -> tuple[Decision | None, str | None]:
    """(the decision, None), or (None, the traceback or the reason it was refused)."""
    try:
        decision = controller.step(observation)
    except Exception:
        return None, traceback.format_exc()
    reason = _refusal(decision)
    if reason is not None:
        return None, reason
    return decision, None
