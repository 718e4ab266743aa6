"""The zenoh implementation of :class:`~swarm.transport.bus.Bus` (the only module that imports
zenoh).

Sessions are context managers. Multicast scouting is always off: peers find each other only
through the endpoints they are given (``--connect``/``--listen``) and zenoh's gossip over those
links. With :attr:`ZenohOptions.tls` every link is TLS with mutual authentication (zenoh's
``transport/link/tls``) and a session that listens enforces :attr:`ZenohOptions.access_control`
(docs/security.md). Publishers are declared once per key and reused. Quality of service
(docs/decisions.md): every message is reliable with congestion control BLOCK, so a slow recorder
slows the run rather than losing data - the recording must hold everything that was published.
Liveliness tokens give presence; a crashed process shows as the deletion of its token.
"""

from __future__ import annotations

import json
import logging
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal

import zenoh

from swarm.security.acl import names_certificates
from swarm.security.certs import RoleFiles
from swarm.transport.bus import AliveCallback, AliveToken, Callback, Subscription, check_key

_log = logging.getLogger(__name__)

Mode = Literal["peer", "client", "router"]


@dataclass(frozen=True)
class ZenohOptions:
    """How a process joins the zenoh network."""

    mode: Mode = "peer"
    listen: Sequence[str] = field(default_factory=tuple)
    """Endpoints to listen on, e.g. ``tcp/127.0.0.1:7447``; peers that others must reach."""
    connect: Sequence[str] = field(default_factory=tuple)
    """Endpoints to connect to (the world's, or a router's)."""
    connect_timeout_s: float | None = None
    """How long opening may wait for the first connection; None: keep retrying (the processes
    of a run start in any order, and the launcher bounds the whole startup)."""
    tls: RoleFiles | None = None
    """This role's certificate, key and the CA to trust: every link TLS, mutually
    authenticated (endpoints ``tls/...``); None: plain TCP."""
    access_control: Mapping[str, Any] | None = None
    """zenoh's ``access_control`` settings (swarm/security/acl.py), enforced by this session on
    what it receives and sends; rules that name certificates only with ``tls``, rules that
    name session ids (an open run's pins, swarm/security/pins.py) with or without."""
    zid: str | None = None
    """This session's zenoh id (an open run's pin); None: a random one, zenoh's own."""
    ingress_caps_hz: Mapping[str, float] | None = None
    """Per key, the most messages per second this session takes from each link
    (swarm/core/ingress.py): zenoh drops the rest before routing them."""

    def __post_init__(self) -> None:
        scheme = "tls/" if self.tls is not None else "tcp/"
        for endpoint in (*self.listen, *self.connect):
            if not endpoint.startswith(scheme):
                raise ValueError(
                    f"endpoint {endpoint!r}: "
                    + ("a secure session uses tls/HOST:PORT" if self.tls else "use tcp/HOST:PORT")
                    + (" (or give the certificates: --tls DIR)" if self.tls is None else "")
                )
        if (
            self.access_control is not None
            and self.tls is None
            and names_certificates(self.access_control)
        ):
            raise ValueError("access control names certificates: it needs tls")

    def to_config(self) -> zenoh.Config:
        conf = zenoh.Config()
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", "false")
        if self.zid is not None:
            conf.insert_json5("id", json.dumps(self.zid))
        listen = list(self.listen)
        if not listen and self.mode == "peer":
            # A peer must be reachable by the peers gossip tells about it: loopback, any port.
            listen = ["tls/127.0.0.1:0" if self.tls is not None else "tcp/127.0.0.1:0"]
        if self.tls is not None:
            conf.insert_json5("transport/link/tls", json.dumps(_tls_settings(self.tls)))
        if self.access_control is not None:
            conf.insert_json5("access_control", json.dumps(dict(self.access_control)))
        if self.ingress_caps_hz:
            conf.insert_json5("downsampling", json.dumps([_downsampling(self.ingress_caps_hz)]))
        conf.insert_json5("listen/endpoints", json.dumps(listen))
        conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.connect:
            timeout_ms = (
                -1 if self.connect_timeout_s is None else int(self.connect_timeout_s * 1000)
            )
            conf.insert_json5("connect/timeout_ms", str(timeout_ms))
            conf.insert_json5("connect/exit_on_failure", "true")
            # Retry often: the world may come up a moment after the others (zenoh's default
            # back-off grows to seconds, longer than a whole short run).
            conf.insert_json5(
                "connect/retry",
                '{"period_init_ms": 50, "period_max_ms": 500, "period_increase_factor": 1.5}',
            )
        return conf


def _downsampling(caps_hz: Mapping[str, float]) -> dict[str, object]:
    """zenoh's ingress ``downsampling`` of puts: one rule per key, applied per link."""
    rules = [{"key_expr": key, "freq": float(hz)} for key, hz in sorted(caps_hz.items())]
    return {"messages": ["put"], "flows": ["ingress"], "rules": rules}


def _tls_settings(files: RoleFiles) -> dict[str, object]:
    """zenoh's ``transport/link/tls``: trust the run's CA only, present this role's certificate
    on both sides of a link, demand one from whoever connects (mTLS), and check that the
    listener's certificate names the host connected to (its SAN)."""
    cert, key = str(files.cert), str(files.key)
    return {
        "root_ca_certificate": str(files.ca),
        "enable_mtls": True,
        "listen_certificate": cert,
        "listen_private_key": key,
        "connect_certificate": cert,
        "connect_private_key": key,
        "verify_name_on_connect": True,
        "close_link_on_expiration": True,
    }


class _ZenohSubscription:
    def __init__(self, handle: zenoh.Subscriber[None]) -> None:
        self._handle = handle
        self._closed = False

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            try:
                self._handle.undeclare()  # type: ignore[no-untyped-call]  # unannotated in stubs
            except Exception:  # the session may already be closed
                _log.debug("undeclare after close", exc_info=True)


class _ZenohToken:
    def __init__(self, handle: zenoh.LivelinessToken) -> None:
        self._handle = handle
        self._undeclared = False
        self._lock = threading.Lock()

    def undeclare(self) -> None:
        with self._lock:
            if self._undeclared:
                return
            self._undeclared = True
        try:
            self._handle.undeclare()  # type: ignore[no-untyped-call]  # unannotated in stubs
        except Exception:  # the session may already be closed
            _log.debug("token undeclare failed", exc_info=True)


class ZenohBus:
    """A :class:`~swarm.transport.bus.Bus` over one zenoh session."""

    def __init__(self, options: ZenohOptions) -> None:
        self.options = options
        self._session = zenoh.open(options.to_config())
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._lock = threading.Lock()
        self._subscriptions: list[_ZenohSubscription] = []
        self._tokens: list[_ZenohToken] = []
        self._closed = False
        self.published = 0

    # -- Bus ------------------------------------------------------------------------------
    def publish(self, key: str, payload: bytes) -> None:
        with self._lock:
            if self._closed:
                raise RuntimeError("publish on a closed bus")
            pub = self._publishers.get(key)
            if pub is None:
                check_key(key)  # once per key: the key of a declared publisher is known good
                pub = self._session.declare_publisher(
                    key,
                    congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE,
                )
                self._publishers[key] = pub
            self.published += 1
        pub.put(payload)

    def subscribe(self, key_expr: str, callback: Callback) -> Subscription:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:
                _log.exception("subscriber of %r raised", key_expr)

        # zenoh-python's default: the callback runs on a Python thread of its own, fed by zenoh's
        # network thread. Running it on the network thread itself (indirect=False) was ~5 %
        # faster but lost the tail of large messages in a busy recorder (docs/decisions.md).
        handle = self._session.declare_subscriber(key_expr, on_sample)
        sub = _ZenohSubscription(handle)
        with self._lock:
            self._subscriptions.append(sub)
        return sub

    # -- presence -------------------------------------------------------------------------
    def declare_alive(self, key: str) -> AliveToken:
        """Declare a liveliness token on ``key`` until it is undeclared or the session closes."""
        check_key(key)
        token = _ZenohToken(self._session.liveliness().declare_token(key))
        with self._lock:
            self._tokens.append(token)
        return token

    def watch_alive(self, key_expr: str, on_change: AliveCallback) -> Subscription:
        """Call ``on_change(key, alive)`` for every token matching ``key_expr`` (with history)."""

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                on_change(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
            except Exception:
                _log.exception("liveliness watcher of %r raised", key_expr)

        handle = self._session.liveliness().declare_subscriber(key_expr, on_sample, history=True)
        sub = _ZenohSubscription(handle)
        with self._lock:
            self._subscriptions.append(sub)
        return sub

    # -- lifetime -------------------------------------------------------------------------
    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            subs, self._subscriptions = self._subscriptions, []
        for sub in subs:
            sub.close()
        for token in self._tokens:
            token.undeclare()
        for pub in self._publishers.values():
            try:
                pub.undeclare()  # type: ignore[no-untyped-call]  # unannotated in stubs
            except Exception:
                _log.debug("publisher undeclare failed", exc_info=True)
        self._session.close()  # type: ignore[no-untyped-call]

    def __enter__(self) -> ZenohBus:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
