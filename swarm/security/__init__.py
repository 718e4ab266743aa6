"""Secure runs (docs/security.md): the certificates of a run's roles (certs), who may publish
and subscribe to what (acl, from the key layout of swarm/core/keys.py), and the TLS files of one
role (tls). Below the transport, which turns them into zenoh's configuration
(docs/architecture.md, "Layers")."""

SECURE_BY_DEFAULT = True
"""Whether ``swarm run`` is secure unless told ``--no-secure``: decided by its measured cost
(docs/decisions.md, "Secure runs are the default (issue 13)")."""
