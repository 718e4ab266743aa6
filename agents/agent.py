"""One agent's pipeline, free of transport: sensors -> estimate -> problem -> solve -> command.

:class:`AgentLogic` turns a :class:`~swarm.core.messages.Sensors` bundle into an input and the
telemetry that explains it. The process loop (agents/node.py) feeds it messages from a Bus.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from agents.api import Decision, Neighbour, Observation, OwnState, Reference
from agents.controllers import input_limits
from agents.decision_check import checked_decision, reraise_interrupt
from agents.estimation import NeighbourEstimate, state_rate_from_input
from agents.input_record import InputRecord, propagate
from agents.loading import agent_rng as agent_rng  # re-exported: its home before the API
from agents.loading import build_controller, build_estimator, formation_offsets
from agents.problem import reference_points
from swarm.core.config import Scenario
from swarm.core.dynamics import PlantLimits, saturate_input
from swarm.core.frames import FloatArray, axis_mean, circular_mean, direction, wrap_angle
from swarm.core.messages import Plan, Sensors
from swarm.core.vision import reconstruct_position
from swarm.faults.topology import targets_of

POSE_HISTORY = 100
"""Own poses kept for late measurements: 10 s at Ts = 0.1 s."""


@dataclass(frozen=True)
class _Pose:
    """What the agent knew of itself at one bundle: where a measurement was taken from."""

    pos_m: FloatArray
    chi_rad: float
    gamma_rad: float
    wind_mps: FloatArray
    step: int


@dataclass(frozen=True)
class AgentOutput:
    u_mps2: FloatArray  # (3,) the input to apply over the coming period
    result: Decision | None  # None when the agent had no reference, or its controller failed
    error: FloatArray  # (6,) e = x_ref - x against the mean reference (zeros if none)
    neighbours_seen: int
    solve_ms: float
    failure: str | None = None
    """The controller's exception with its traceback, or why its decision was refused
    (docs/controllers.md "Failures"); the agent then holds its last command."""


def _rotation_z(angle_rad: float) -> FloatArray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class AgentLogic:
    """Estimator, controller and the little state between steps of UAV ``agent`` (1-based)."""

    def __init__(self, scenario: Scenario, agent: int) -> None:
        self.agent = agent
        self._index = agent - 1
        self._scenario = scenario
        self.targets: tuple[int, ...] = targets_of(scenario.formation.sensing, agent)
        """1-based ids of the UAVs this agent observes (one pass over the edges: O(N), not the
        whole graph's table per agent)."""
        self._offsets = formation_offsets(scenario)
        self._limits = input_limits(scenario.vehicle)
        self._plant = PlantLimits.from_config(scenario.vehicle)
        """The plant's U_i and state clamps (the fallback's command, the record's model)."""
        self._estimator = build_estimator(scenario, agent)
        """The neighbour estimator: a built-in or a plugin (docs/controllers.md)."""
        self._lost_after_s = scenario.estimator.lost_after_s
        self.controller, self.controller_name = build_controller(scenario, agent)
        """Built once and reset (docs/controllers.md "Lifecycle"), stepped each period."""
        self._u_prev = np.zeros(3)
        self._wind_prev: tuple[float, FloatArray] | None = None
        self._poses: dict[float, _Pose] = {}
        """Own pose and wind by bundle time, oldest first (for late measurements)."""
        plan_use = scenario.controller.plan_use if scenario.controller.communication else None
        self._plans_over_horizon = plan_use in ("horizon", "both")
        self._records: dict[int, InputRecord] | None = (
            {} if plan_use in ("record", "both") else None
        )
        """The inputs each neighbour applied, from its plans ('record' use only)."""

    def _nearest_pose(self, t_s: float) -> _Pose:
        """The recorded pose closest in time to ``t_s`` (a measurement between bundles)."""
        return self._poses[min(self._poses, key=lambda t: abs(t - t_s))]

    @property
    def is_leader(self) -> bool:
        return self.agent == 1

    def record_plan(self, plan: Plan) -> None:
        """Note a neighbour's plan ('record' use: its first input is the one applied; the node
        calls this for every plan that gets through its link, in any order)."""
        if self._records is not None:
            self._records.setdefault(plan.agent, InputRecord()).add(plan.step, plan.inputs_mps2)

    def _formation_offset(self, target: int, neighbour_chi: float) -> FloatArray:
        """d_i - d_j, inertial, or rotated with the neighbour's heading ('heading' frame)."""
        d: FloatArray = self._offsets[self._index] - self._offsets[target - 1]
        if self._scenario.formation.frame == "heading":
            turn = neighbour_chi - self._scenario.reference.heading_rad
            rotated: FloatArray = _rotation_z(float(turn)) @ d
            return rotated
        return d

    def _plan_inputs(self, plan: Plan | None, step: int, held: FloatArray) -> FloatArray:
        """u_j over the horizon from neighbour j's plan made at an earlier step.

        A plan made at step s < k is shifted by k - s and its last input held; without a
        usable plan the estimated input is held over the whole horizon.
        """
        horizon = self._scenario.controller.dmpc.horizon
        if plan is None or plan.step >= step or not plan.inputs_mps2:
            return np.tile(held, (horizon, 1))
        inputs = np.asarray(plan.inputs_mps2, dtype=np.float64)[step - plan.step :]
        if inputs.shape[0] == 0:
            inputs = np.asarray(plan.inputs_mps2[-1:], dtype=np.float64)
        pad = np.repeat(inputs[-1:], max(horizon - inputs.shape[0], 0), axis=0)
        result: FloatArray = np.concatenate([inputs, pad])[:horizon]
        return result

    def step(self, sensors: Sensors, plans: Mapping[int, Plan] | None = None) -> AgentOutput:
        """Process one sensor bundle (:meth:`_step`); an exception on the way (a plugin
        estimator's) holds the last command and is reported like a controller's
        (docs/controllers.md "Failures")."""
        started = time.perf_counter()
        try:
            return self._step(sensors, plans)
        except Exception as exc:
            reraise_interrupt(exc)
            failure = "in the agent's pipeline (estimator): " + traceback.format_exc()
            solve_ms = (time.perf_counter() - started) * 1e3
            return AgentOutput(self._u_prev.copy(), None, np.zeros(6), 0, solve_ms, failure)

    def _step(self, sensors: Sensors, plans: Mapping[int, Plan] | None) -> AgentOutput:
        """Process one sensor bundle (paper Steps 2-3) and return the input to apply.

        ``plans``: the latest plan of each sensing neighbour (communication mode, 'horizon'
        use); only plans made before this step are used, so the result does not depend on
        message timing. The 'record' use is fed by :meth:`record_plan` instead.
        """
        started = time.perf_counter()
        nav = sensors.nav
        own_pos = np.asarray(nav.pos_m, dtype=np.float64)
        own_state = np.array([nav.airspeed_mps, nav.chi_rad, nav.gamma_rad])
        ground_velocity = np.asarray(nav.ground_velocity_mps, dtype=np.float64)
        own_wind = ground_velocity - nav.airspeed_mps * direction(nav.chi_rad, nav.gamma_rad)
        wind_rate = np.zeros(3)
        if self._wind_prev is not None and sensors.t_s > self._wind_prev[0]:
            wind_rate = (own_wind - self._wind_prev[1]) / (sensors.t_s - self._wind_prev[0])
        self._wind_prev = (sensors.t_s, own_wind)

        # A measurement is relative to the observer's pose when it was taken: a late one
        # (link latency) is reconstructed from the navigation of that time.
        # The same for the wind that turns the neighbour's ground velocity into its air state.
        self._poses[sensors.t_s] = _Pose(
            own_pos, nav.chi_rad, nav.gamma_rad, own_wind, sensors.step
        )
        while len(self._poses) > POSE_HISTORY:
            del self._poses[next(iter(self._poses))]
        for m in sensors.vision:
            if m.target in self.targets:
                pose = self._poses.get(m.t_s) or self._nearest_pose(m.t_s)
                pos = reconstruct_position(
                    pose.pos_m, pose.chi_rad, pose.gamma_rad, m.range_m, m.azimuth_rad,
                    m.elevation_rad,
                )  # fmt: skip
                self._estimator.update(m.target, np.asarray(pos), m.t_s, pose.wind_mps)

        reference: Reference | None = None
        neighbours: list[Neighbour] = []
        if self.is_leader and sensors.reference is not None:
            ref = sensors.reference
            reference = Reference(
                pos_m=np.asarray(ref.pos_m),
                state=np.asarray(ref.state),
                state_rate=np.asarray(ref.state_rate),
                input_mps2=np.asarray(ref.input_mps2),
            )
        else:
            ts = self._scenario.time.ts_s
            for target in self.targets:
                est = self._estimator.estimate(
                    target,
                    sensors.t_s,
                    fallback_velocity_mps=ground_velocity,
                    own_wind_mps=own_wind,
                    own_wind_rate_mps2=wind_rate,
                )
                if est is None or est.age_s > self._lost_after_s:
                    continue
                record = self._records.get(target) if self._records is not None else None
                if record is not None:
                    est = self._through_record(target, record, est, sensors, ground_velocity) or est
                plan = None
                if plans and self._plans_over_horizon:
                    plan = self._plan_inputs(plans.get(target), sensors.step, est.input_mps2)
                neighbours.append(
                    Neighbour(
                        agent=target,
                        pos_m=est.pos_m,
                        ground_velocity_mps=est.ground_velocity_mps,
                        state=est.state,
                        state_rate=est.state_rate,
                        input_mps2=est.input_mps2,
                        age_s=est.age_s,
                        fresh=est.age_s < ts,
                        offset_m=self._formation_offset(target, float(est.state[1])),
                        plan_mps2=plan,
                    )
                )

        if reference is None and not neighbours:
            # Nobody to follow (documented fallback, docs/decisions.md): before the first sighting
            # hold the last input; once every neighbour is lost, fly on straight (zero input:
            # constant speed, heading and flight-path angle) rather than keep turning blind.
            lost_all = any(self._estimator.seen(t) for t in self.targets)
            # The zero input as the plant will apply it (rate-limited from the last): the
            # command is then the input applied, as a neighbour's record of it assumes.
            if lost_all:
                u = saturate_input(np.zeros(3), self._u_prev, self._plant)
            else:
                u = self._u_prev.copy()
            self._u_prev = u.copy()
            solve_ms = (time.perf_counter() - started) * 1e3
            return AgentOutput(u, None, np.zeros(6), 0, solve_ms)

        observation = Observation(
            step=sensors.step,
            t_s=sensors.t_s,
            own=OwnState(
                pos_m=own_pos,
                state=own_state,
                ground_velocity_mps=ground_velocity,
                wind_mps=own_wind,
                wind_rate_mps2=wind_rate,
            ),
            u_prev_mps2=self._u_prev.copy(),
            neighbours=tuple(neighbours),
            reference=reference,
        )
        decision, failure = checked_decision(self.controller, observation)
        seen = len(neighbours) if reference is None else 1
        if decision is not None:
            self._u_prev = decision.u_mps2.copy()
        solve_ms = (time.perf_counter() - started) * 1e3  # estimation + control, not telemetry
        error = self._mean_error(observation)
        if decision is None:  # hold the last command (docs/controllers.md "Failures")
            return AgentOutput(self._u_prev.copy(), None, error, seen, solve_ms, failure)
        return AgentOutput(decision.u_mps2, decision, error, seen, solve_ms)

    def _winds_over(self, first_step: int, last_step: int) -> FloatArray | None:
        """Own wind estimates of steps first_step .. last_step, (K + 1, 3), from the pose
        history; None if a bundle of them is missing (the agent was frozen or restarted)."""
        winds = {p.step: p.wind_mps for p in self._poses.values() if p.step >= first_step}
        steps = range(first_step, last_step + 1)
        if any(q not in winds for q in steps):
            return None
        return np.array([winds[q] for q in steps])

    def _through_record(
        self,
        target: int,
        record: InputRecord,
        est: NeighbourEstimate,
        sensors: Sensors,
        fallback_velocity: FloatArray,
    ) -> NeighbourEstimate | None:
        """``est`` redone through the inputs ``target`` applied since its newest measurement
        (agents/input_record.py); None when one of them is unknown (a plan lost or late).

        The estimator gives the state at the measurement's time t_m; the record carries it to
        the present, and the input applied over the last period is the input estimate (so a
        fresh measurement, age 0, still needs the record of step k - 1).
        """
        ts = self._scenario.time.ts_s
        taken = round((sensors.t_s - est.age_s) / ts)  # the step of the newest measurement
        inputs = record.over(min(taken, sensors.step - 1), sensors.step)
        if inputs is None:
            return None
        state, pos = est.state, est.pos_m
        if taken < sensors.step:
            winds = self._winds_over(taken, sensors.step)
            if winds is None:
                return None
            then = self._estimator.estimate(
                target, taken * ts, fallback_velocity_mps=fallback_velocity, own_wind_mps=winds[0]
            )
            assert then is not None  # est came from the same track

            def wind_at(tau_s: float) -> FloatArray:  # linear between the bundles' winds
                q = min(int(tau_s / ts), winds.shape[0] - 2)
                frac = tau_s / ts - q
                w: FloatArray = (1.0 - frac) * winds[q] + frac * winds[q + 1]
                return w

            pos, state = propagate(
                then.pos_m, then.state, inputs, wind_at, ts,
                limits=self._plant, substeps=self._scenario.time.substeps,
            )  # fmt: skip
        u = inputs[-1]
        v, gamma = float(state[0]), float(state[2])
        return NeighbourEstimate(
            pos_m=pos,
            ground_velocity_mps=v * direction(float(state[1]), gamma)
            + self._poses[sensors.t_s].wind_mps,
            state=state,
            state_rate=state_rate_from_input(state, u),
            input_mps2=u.copy(),
            age_s=est.age_s,
        )

    @staticmethod
    def _mean_error(observation: Observation) -> FloatArray:
        ref_pos, ref_s = reference_points(observation)
        own = observation.own
        error = np.empty(6)  # [position error, speed, heading and flight-path angle errors]
        error[:3] = axis_mean(ref_pos) - own.pos_m
        error[3] = axis_mean(ref_s[:, 0]) - own.state[0]
        error[4:] = circular_mean(ref_s[:, 1:], axis=0) - own.state[1:]
        error[4] = float(wrap_angle(error[4]))
        return error
