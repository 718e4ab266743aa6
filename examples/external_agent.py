"""An agent written outside the project: it takes UAV i's place over the protocol alone.

It imports zenoh and the standard library, nothing of this repository: it is what a program in
any language has to do (docs/protocol.md). Start a run that leaves agent I to it, then start it
on the connection details that run prints::

    swarm run paper-straight --controller examples/formation_pd.py:PLUGIN --external-agent 2
    python examples/external_agent.py --details /tmp/swarm-run-.../external-agent-2.json

The law is examples/formation_pd.py's, with the same floating-point operations in the same
order (docs/controllers.md, "A complete example"); the neighbour estimate is the built-in
``difference`` estimator's (docs/model.md section 4: the neighbour's position reconstructed
from the vision reading, eq. 4, and its velocity as the backward difference of two of them), so
a lockstep run with this agent flies the plugin's trajectories
(tests/integration/test_external_agent.py). Supported: the 'inertial' formation frame.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import queue
import signal
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zenoh

PROTOCOL_VERSION = 1
"""The version of docs/protocol.md this agent speaks (the details' ``protocol_version``)."""
POSE_HISTORY = 100
"""Own poses kept, by bundle time, for measurements taken at an earlier bundle."""
WORLD_WAIT_S = 120.0
"""How long to wait for the world's liveliness token before giving up."""

_log = logging.getLogger("external_agent")
Vec = list[float]


# -- the arithmetic of the worked plugin, on plain lists --------------------------------------
def direction(chi: float, gamma: float) -> Vec:
    """Unit vector along [chi, gamma] (docs/model.md section 1), the plugin's ``along``."""
    return [math.cos(chi) * math.cos(gamma), math.sin(chi) * math.cos(gamma), math.sin(gamma)]


def add(a: Vec, b: Vec) -> Vec:
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]


def sub(a: Vec, b: Vec) -> Vec:
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]


def scale(k: float, a: Vec) -> Vec:
    return [k * a[0], k * a[1], k * a[2]]


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def mean(vectors: list[Vec]) -> Vec:
    """The component-wise mean: the sum in order, then one division (as numpy's mean)."""
    total = vectors[0]
    for v in vectors[1:]:
        total = add(total, v)
    return [total[0] / len(vectors), total[1] / len(vectors), total[2] / len(vectors)]


def clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


def reconstruct(pose: Pose, reading: dict[str, Any]) -> Vec:
    """A neighbour's position from a vision reading (docs/model.md section 3.3, eq. 4)."""
    rng, az, el = reading["range_m"], reading["azimuth_rad"], reading["elevation_rad"]
    fwd = rng * math.cos(el) * math.cos(az)
    left = rng * math.cos(el) * math.sin(az)
    up = rng * math.sin(el)
    cc, sc = math.cos(pose.chi_rad), math.sin(pose.chi_rad)
    cg, sg = math.cos(pose.gamma_rad), math.sin(pose.gamma_rad)
    horiz = cg * fwd - sg * up
    return add(pose.pos_m, [cc * horiz - sc * left, sc * horiz + cc * left, sg * fwd + cg * up])


@dataclass
class Pose:
    pos_m: Vec
    chi_rad: float
    gamma_rad: float


@dataclass
class Track:
    """The ``difference`` estimator's track of one neighbour."""

    t_s: float
    pos_m: Vec
    velocity_mps: Vec | None = None


class FormationPd:
    """UAV ``agent``'s estimator and PD law; :meth:`step` turns a bundle into a command."""

    def __init__(self, details: dict[str, Any], kp_per_s2: float, kd_per_s: float) -> None:
        setup = details["setup"]
        self.agent: int = details["agent"]
        self.targets: list[int] = list(setup["sensing_targets"])
        self.offsets: list[Vec] = setup["offsets_m"]
        self.a_max: Vec = setup["a_max_mps2"]
        self.da_max: Vec = setup["da_max_mps2"]
        self.lost_after_s: float = setup["lost_after_s"]
        self.kp, self.kd = kp_per_s2, kd_per_s
        self.tracks: dict[int, Track] = {}
        self.poses: dict[float, Pose] = {}
        self.u_prev: Vec = [0.0, 0.0, 0.0]

    def _observe(self, target: int, pos: Vec, t_s: float) -> None:
        track = self.tracks.get(target)
        if track is None:
            self.tracks[target] = Track(t_s=t_s, pos_m=pos)
            return
        dt = t_s - track.t_s
        if dt <= 0.0:
            return  # from the past, or a repeat
        track.velocity_mps = [(p - q) / dt for p, q in zip(pos, track.pos_m, strict=True)]
        track.t_s, track.pos_m = t_s, pos

    def step(self, bundle: dict[str, Any]) -> Vec:
        nav, t_s = bundle["nav"], bundle["t_s"]
        own_pos, own_vg = nav["pos_m"], nav["ground_velocity_mps"]
        chi, gamma = nav["chi_rad"], nav["gamma_rad"]
        self.poses[t_s] = Pose(own_pos, chi, gamma)
        while len(self.poses) > POSE_HISTORY:
            del self.poses[next(iter(self.poses))]
        for reading in bundle["vision"]:
            if reading["target"] in self.targets:
                taken = reading["t_s"]
                pose = (
                    self.poses.get(taken)
                    or self.poses[min(self.poses, key=lambda t: abs(t - taken))]
                )
                self._observe(reading["target"], reconstruct(pose, reading), taken)
        reference = bundle.get("reference")
        if self.agent == 1 and reference is not None:
            p_des = reference["pos_m"]
            v, ref_chi, ref_gamma = reference["state"]
            v_des = scale(v, direction(ref_chi, ref_gamma))
        else:
            references, velocities = [], []
            for target in self.targets:
                track = self.tracks.get(target)
                if track is None:
                    continue
                age = max(t_s - track.t_s, 0.0)
                if age > self.lost_after_s:
                    continue
                velocity = track.velocity_mps if track.velocity_mps is not None else own_vg
                pos = add(track.pos_m, scale(age, velocity))
                offset = sub(self.offsets[self.agent - 1], self.offsets[target - 1])
                references.append(add(pos, offset))
                velocities.append(velocity)
            if not references:
                return self._nobody_to_follow()
            p_des, v_des = mean(references), mean(velocities)
        error = sub(p_des, own_pos)
        a = add(scale(self.kp, error), scale(self.kd, sub(v_des, own_vg)))
        along = direction(chi, gamma)
        left = [-math.sin(chi), math.cos(chi), 0.0]
        up = cross(along, left)
        u = [
            clip(dot(a, axis), -m, m) for axis, m in zip((along, left, up), self.a_max, strict=True)
        ]
        self.u_prev = u
        return u

    def _nobody_to_follow(self) -> Vec:
        """The built-in agent's fallback (docs/decisions.md): hold the last input before the
        first sighting; once every neighbour is lost, the zero input within the rate bound."""
        if any(t in self.tracks for t in self.targets):
            self.u_prev = [
                clip(clip(0.0, p - d, p + d), -m, m)
                for p, d, m in zip(self.u_prev, self.da_max, self.a_max, strict=True)
            ]
        return list(self.u_prev)


# -- the protocol -----------------------------------------------------------------------------
def zenoh_config(
    endpoint: str,
    connect_timeout_s: float,
    tls: dict[str, str] | None = None,
    zid: str | None = None,
) -> zenoh.Config:
    """A client of the world's endpoint; multicast scouting off (loopback only). With ``tls``
    (a secure run's details: the run's CA, this agent's certificate and key), the link is TLS
    with mutual authentication: the agent trusts the run's CA only and shows its certificate,
    whose common name the world's access control knows. With ``zid`` (an open run's pinned
    session id for this agent), the session takes that id, the only one the world admits for
    this agent (docs/protocol.md, "Connection details")."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if zid is not None:
        conf.insert_json5("id", json.dumps(zid))
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("connect/timeout_ms", str(int(connect_timeout_s * 1000)))
    conf.insert_json5("connect/exit_on_failure", "true")
    # Retry often: the world may listen only after the launcher has compiled its kernels.
    conf.insert_json5(
        "connect/retry",
        '{"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 1.5}',
    )
    if tls is not None:
        settings = {
            "root_ca_certificate": tls["ca"],
            "enable_mtls": True,
            "connect_certificate": tls["cert"],
            "connect_private_key": tls["key"],
            "verify_name_on_connect": True,
        }
        conf.insert_json5("transport/link/tls", json.dumps(settings))
    return conf


class Agent:
    """One session: receive bundles, answer each with a command (docs/protocol.md)."""

    def __init__(self, details: dict[str, Any], law: FormationPd) -> None:
        self.details, self.law = details, law
        self.keys: dict[str, Any] = details["keys"]
        self.name = f"agent/{details['agent']}"
        self.seq = 0
        self.last_step = -1
        self.communication = bool(details["setup"]["communication"])
        self.inbox: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self.world_seen = threading.Event()
        self.world_gone = threading.Event()
        self.stop = threading.Event()

    def _on_world(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT:
            self.world_seen.set()
        elif self.world_seen.is_set():
            self.world_gone.set()

    def _send(self, publisher: zenoh.Publisher, message: dict[str, Any]) -> None:
        message = {"publisher": self.name, "seq": self.seq, **message}
        self.seq += 1
        publisher.put(json.dumps(message, allow_nan=False).encode())

    def run(self, connect_timeout_s: float) -> int:
        qos = {
            "congestion_control": zenoh.CongestionControl.BLOCK,
            "reliability": zenoh.Reliability.RELIABLE,
        }
        conf = zenoh_config(
            self.details["endpoint"],
            connect_timeout_s,
            self.details.get("tls"),
            self.details.get("zid"),
        )
        with zenoh.open(conf) as session:
            command = session.declare_publisher(self.keys["command"], **qos)
            plan = session.declare_publisher(self.keys["plan"], **qos)
            session.liveliness().declare_subscriber(
                self.keys["world_alive"], self._on_world, history=True
            )
            # The subscription first, the liveliness token last: the world steps once every
            # token is there, and the first bundle must find this subscription declared.
            session.declare_subscriber(
                self.keys["sensors"], lambda s: self.inbox.put(s.payload.to_bytes())
            )
            token = session.liveliness().declare_token(self.keys["alive"])
            _log.info("%s joined run %s", self.name, self.details["run_id"])
            code = self._loop(command, plan)
            token.undeclare()  # type: ignore[no-untyped-call]
        return code

    def _loop(self, command: zenoh.Publisher, plan: zenoh.Publisher) -> int:
        waited_s = 0.0
        while not (self.stop.is_set() or self.world_gone.is_set()):
            try:
                payload = self.inbox.get(timeout=0.1)
            except queue.Empty:
                waited_s = 0.0 if self.world_seen.is_set() else waited_s + 0.1
                if waited_s > WORLD_WAIT_S:
                    _log.error("no world after %g s", WORLD_WAIT_S)
                    return 1
                continue
            self._handle(payload, command, plan)
        return 130 if self.stop.is_set() and not self.world_gone.is_set() else 0

    def _handle(self, payload: bytes, command: zenoh.Publisher, plan: zenoh.Publisher) -> None:
        try:
            bundle = json.loads(payload)
            step, agent = bundle["step"], bundle["agent"]
        except (ValueError, KeyError, TypeError) as exc:
            _log.warning("ignored a malformed bundle: %s", exc)
            return
        if agent != self.details["agent"] or step <= self.last_step:
            _log.warning("ignored a bundle for agent %s, step %s", agent, step)
            return
        self.last_step = step
        u = self.law.step(bundle)
        agent_id = self.details["agent"]
        if self.communication:  # the plan first, as the built-in agent does
            self._send(plan, {"step": step, "agent": agent_id, "inputs_mps2": [u]})
        self._send(command, {"step": step, "agent": agent_id, "u_mps2": u})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--details",
        type=Path,
        required=True,
        help="the connection details `swarm run --external-agent` wrote",
    )
    parser.add_argument("--kp", type=float, default=None, help="position gain, 1/s^2")
    parser.add_argument("--kd", type=float, default=None, help="velocity gain, 1/s")
    parser.add_argument("--connect-timeout", type=float, default=WORLD_WAIT_S,
                        help="s to reach the endpoint")  # fmt: skip
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    try:
        details = json.loads(args.details.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        parser.error(f"--details: cannot read {args.details}: {exc}")
    if details.get("protocol_version") != PROTOCOL_VERSION:
        parser.error(f"protocol {details.get('protocol_version')!r}: this agent speaks "
                     f"{PROTOCOL_VERSION}")  # fmt: skip
    if details["setup"]["formation_frame"] != "inertial":
        parser.error("only the 'inertial' formation frame is supported")
    params = details["setup"].get("controller_params") or {}
    kp = args.kp if args.kp is not None else float(params.get("kp_per_s2", 1.0))
    kd = args.kd if args.kd is not None else float(params.get("kd_per_s", 2.0))
    agent = Agent(details, FormationPd(details, kp, kd))
    signal.signal(signal.SIGINT, lambda *_: agent.stop.set())
    signal.signal(signal.SIGTERM, lambda *_: agent.stop.set())
    return agent.run(args.connect_timeout)


if __name__ == "__main__":
    sys.exit(main())
