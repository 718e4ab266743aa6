"""The series of one recording as numpy arrays, for the figures (:mod:`swarm.present.plots`).

One streaming pass of the one reader (:class:`swarm.recording.reader.RecordingReader`); truth
through the conversion every reader of truth shares
(:func:`swarm.core.truth_series.truth_series`), telemetry per step and UAV, the faults as
:class:`~swarm.present.fault_marks.FaultMarks`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm.core import config as cfg
from swarm.core.frames import FloatArray
from swarm.core.messages import Event, Faults, Telemetry, Truth
from swarm.core.truth_series import TruthSeries, truth_series
from swarm.present.fault_marks import FaultMarks, fault_marks
from swarm.recording.damage import damage_warnings
from swarm.recording.layout import CONFIG_ATTACHMENT, RUN_END_METADATA
from swarm.recording.reader import RecordingReader

__all__ = ["RunSeries", "load_series"]


@dataclass(frozen=True)
class RunSeries:
    """The time series of one recording, as numpy arrays (index i-1 for UAV i).

    Truth arrays have one row per recorded truth message (K rows, in step order); telemetry
    arrays one row per step 0..M-1 with NaN where an agent published nothing (down, frozen,
    lost message).
    """

    path: Path
    scenario: str
    controller: str
    seed: int
    n_agents: int
    ts_s: float
    """Sampling time Ts, s."""
    steps: int
    """Steps the scenario asked for (a complete run records steps + 1 truth messages)."""
    status: str
    """The recorder's ``run_end`` status (``ok``, ``interrupted``, ...), ``unfinished`` if none."""
    truth: TruthSeries
    """The recorded trajectory (:func:`swarm.core.truth_series.truth_series`, the conversion
    every reader of truth shares)."""
    a_max_mps2: FloatArray
    """(3,) input amplitude bounds |a_x|, |a_y|, |a_z|, m/s^2."""
    telemetry_t_s: FloatArray
    """(M,) time of telemetry step k (k Ts), s."""
    error: FloatArray
    """(M, N, 6) e = x_ref - x (e1 m; e_v m/s, e_chi rad, e_gamma rad), NaN where missing."""
    cost: FloatArray
    """(M, N) predicted cost of the applied plan (dimensionless), NaN where missing."""
    solve_ms: FloatArray
    """(M, N) estimation + control wall time, ms, NaN where missing."""
    marks: FaultMarks
    warnings: tuple[str, ...] = ()
    """What the reader could not read (:func:`swarm.recording.damage.damage_warnings`)."""

    @property
    def t_s(self) -> FloatArray:
        """(K,) time of each truth message, s."""
        return self.truth.t_s

    @property
    def states(self) -> FloatArray:
        """(K, N, 6) true [x m, y m, z m, v m/s, chi rad, gamma rad]."""
        return self.truth.states

    @property
    def reference_m(self) -> FloatArray:
        """(K, 3) reference position (virtual navigator), m."""
        return self.truth.reference_m

    @property
    def formation_error_m(self) -> FloatArray:
        """(K, N) |p_1 - p_ref| for the leader, |p_i - p_1 - d_i| for follower i, m."""
        return self.truth.errors_m

    @property
    def inputs_mps2(self) -> FloatArray:
        """(K-1, N, 3) input applied over each period, velocity frame, m/s^2."""
        return self.truth.applied_inputs_mps2

    @property
    def input_t_s(self) -> FloatArray:
        """(K-1,) start of each control period whose applied input is in ``inputs_mps2``, s."""
        t_s = self.truth.t_s
        return t_s[1:] - self.ts_s if t_s.size > 1 else np.zeros(0)

    @property
    def positions_m(self) -> FloatArray:
        """(K, N, 3) true positions, m."""
        return self.truth.positions_m

    @property
    def has_telemetry(self) -> bool:
        return bool(np.isfinite(self.solve_ms).any())

    @property
    def truncated(self) -> bool:
        """Fewer truth messages than the scenario's steps + 1 (a run cut short)."""
        return self.t_s.size < self.steps + 1

    def title(self, what: str) -> str:
        """A figure title: what, then scenario, controller, seed, UAVs (and a cut-short note)."""
        run = f"{self.scenario} | {self.controller} | seed {self.seed} | {self.n_agents} UAVs"
        if self.truncated:
            run += f" | cut short: {max(self.t_s.size - 1, 0)} of {self.steps} steps"
        if self.status not in ("ok", "done"):
            run += f" | status {self.status}"
        return f"{what}\n{run}"


def load_series(path: Path) -> RunSeries:
    """Read a recording and extract its series.

    One streaming pass of the one reader (:class:`swarm.recording.reader.RecordingReader`): a
    damaged recording (cut short: its recorder was killed; or with a corrupted chunk) is plotted
    from what the reader returns, by its policy (docs/architecture.md, section "Offline
    analysis"); the titles then say the run was cut short, and ``warnings`` says what was lost.
    Raises ValueError for a recording without a ``config.json`` attachment (the formation
    offsets and limits come from it), :class:`~swarm.core.config.ScenarioError` for an invalid
    one, and :class:`swarm.recording.damage.NotMcapError` (a ValueError) for a file that is not
    MCAP at all.
    """
    path = Path(path)
    rec = RecordingReader(path)
    truth: dict[int, list[Truth]] = {}
    telemetry: list[Telemetry] = []
    events: list[Event] = []
    faults: list[Faults] = []
    for _key, _log_time, msg, _size in rec.entries():
        if isinstance(msg, Truth):
            truth.setdefault(msg.step, []).append(msg)
        elif isinstance(msg, Telemetry):
            telemetry.append(msg)
        elif isinstance(msg, Event):
            events.append(msg)
        elif isinstance(msg, Faults):
            faults.append(msg)
    if rec.config_json is None:
        raise ValueError(f"{path}: no {CONFIG_ATTACHMENT} attachment: not a swarm recording")
    scenario = cfg.from_json(rec.config_json, source=f"{path} (config.json)")
    n = scenario.n_agents
    ts = scenario.time.ts_s
    # The last one of the scenario's size wins, should a step be duplicated.
    valid = {k: [m for m in ms if len(m.states) == n] for k, ms in truth.items()}
    frames = [valid[k][-1] for k in sorted(valid) if valid[k]]
    series = truth_series(frames, n_agents=n, offsets_m=scenario.formation.offsets_m)
    t_s = series.t_s

    steps_seen = [m.step for m in telemetry if 1 <= m.agent <= n]
    m_rows = max(steps_seen) + 1 if steps_seen else 0
    error = np.full((m_rows, n, 6), np.nan)
    cost = np.full((m_rows, n), np.nan)
    solve = np.full((m_rows, n), np.nan)
    for m in telemetry:
        if 1 <= m.agent <= n:
            error[m.step, m.agent - 1] = m.error
            cost[m.step, m.agent - 1] = m.cost
            solve[m.step, m.agent - 1] = m.solve_ms
    tel_t = np.arange(m_rows, dtype=np.float64) * ts

    end = max(float(t_s[-1]) if t_s.size else 0.0, float(tel_t[-1]) if tel_t.size else 0.0)
    return RunSeries(
        path=path,
        scenario=scenario.name,
        controller=scenario.controller.kind,
        seed=scenario.seed,
        n_agents=n,
        ts_s=ts,
        steps=scenario.time.steps,
        status=rec.metadata.get(RUN_END_METADATA, {}).get("status", "unfinished"),
        truth=series,
        a_max_mps2=np.asarray(scenario.vehicle.a_max_mps2, dtype=np.float64),
        telemetry_t_s=tel_t,
        error=error,
        cost=cost,
        solve_ms=solve,
        marks=fault_marks(events, faults, end_t_s=end),
        warnings=tuple(damage_warnings(rec.damage)),
    )
