"""Command-line shorthands for faults (``--dropout``, ``--burst``, ``--latency``, ``--jitter``,
``--kill``, ``--restart``, ``--fault``) turned into scenario fields by dotted path.

The shorthands act on the inter-UAV links, vision and plan (the paper's "communication
constraints"); the command link and everything else is reached with ``--fault KEY=VALUE``,
KEY a path inside ``[faults]`` (``command.loss_p``, ``link_down``, ``freeze``) and VALUE a TOML
value (``0.2``, ``"normal"``, ``[{ agent = 2, at_s = 3.0, duration_s = 1.0 }]``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from swarm.core.config import Scenario, ScenarioError, parse_value

SHORTHAND_LINKS = ("vision", "plan")
"""The links the shorthands impair."""


@dataclass(frozen=True)
class FaultOptions:
    """The fault shorthands of one command line (None: not given)."""

    dropout: float | None = None
    """Loss rate of every vision and plan link (Bernoulli, or the Gilbert-Elliott rate)."""
    burst: float | None = None
    """Mean burst length, messages: Gilbert-Elliott, r = 1 / burst, p = rate r / (1 - rate)."""
    latency_s: float | None = None
    jitter_s: float | None = None
    kill: Sequence[str] = ()
    """``AGENT@T``: crash agent AGENT at T s."""
    restart: Sequence[str] = ()
    """``AGENT@T``: restart crashed agent AGENT at T s."""
    fault: Sequence[str] = ()
    """``KEY=VALUE``: any field of ``[faults]``."""


def parse_agent_at(text: str, *, option: str, source: str) -> tuple[int, float]:
    """``"3@5.0"`` -> (3, 5.0); a clear error naming the option otherwise."""
    agent, sep, at = text.partition("@")
    try:
        if not sep:
            raise ValueError
        return int(agent), float(at)
    except ValueError:
        raise ScenarioError(
            source, option, f"expected AGENT@SECONDS (e.g. 3@5.0), got {text!r}"
        ) from None


def parse_assignment(text: str, *, option: str, source: str) -> tuple[str, object]:
    """``"KEY=VALUE"`` -> (KEY, parsed VALUE)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ScenarioError(source, option, f"expected KEY=VALUE, got {text!r}")
    return key.strip(), parse_value(value.strip())


def burst_parameters(rate: float, mean_burst: float, *, source: str) -> dict[str, object]:
    """Gilbert-Elliott (k = 1, h = 0) with loss rate ``rate`` and mean burst ``mean_burst``."""
    if not mean_burst >= 1.0:
        raise ScenarioError(source, "--burst", f"mean burst length must be >= 1, got {mean_burst}")
    if not 0.0 <= rate < 1.0:
        raise ScenarioError(source, "--dropout", f"with --burst must be in [0, 1), got {rate}")
    r = 1.0 / mean_burst
    p = rate * r / (1.0 - rate)
    if p > 1.0:
        raise ScenarioError(
            source, "--burst", f"loss rate {rate} with bursts of {mean_burst} needs p = {p:.3g} > 1"
        )
    return {"loss": "gilbert_elliott", "loss_p": p, "ge_r": r, "ge_h": 0.0, "ge_k": 1.0}


def fault_fields(options: FaultOptions, scenario: Scenario, *, source: str) -> dict[str, object]:
    """The scenario fields (dotted paths) the options set; apply with ``config.set_fields``."""
    fields: dict[str, object] = {}
    for link in SHORTHAND_LINKS:
        if options.burst is not None:
            rate = options.dropout if options.dropout is not None else 0.0
            for name, value in burst_parameters(rate, options.burst, source=source).items():
                fields[f"faults.{link}.{name}"] = value
        elif options.dropout is not None:
            fields[f"faults.{link}.loss_p"] = options.dropout
        if options.latency_s is not None:
            fields[f"faults.{link}.latency_s"] = options.latency_s
        if options.jitter_s is not None:
            fields[f"faults.{link}.jitter_s"] = options.jitter_s
    crashes: list[dict[str, object]] = [
        {"agent": c.agent, "at_s": c.at_s, "restart_s": c.restart_s} for c in scenario.faults.crash
    ]
    for text in options.kill:
        agent, at = parse_agent_at(text, option="--kill", source=source)
        crashes.append({"agent": agent, "at_s": at, "restart_s": None})
    for text in options.restart:
        agent, at = parse_agent_at(text, option="--restart", source=source)
        for crash in crashes:
            if crash["agent"] == agent:
                crash["restart_s"] = at
                break
        else:
            raise ScenarioError(
                source, "--restart", f"agent {agent} is not killed (give --kill {agent}@T too)"
            )
    if options.kill or options.restart:
        fields["faults.crash"] = crashes
    for text in options.fault:
        key, value = parse_assignment(text, option="--fault", source=source)
        fields[key if key.startswith("faults.") else f"faults.{key}"] = value
    return fields
