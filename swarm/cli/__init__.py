"""The typer commands of ``swarm``, grouped by concept; cli.py composes them into the app
(docs/architecture.md, "Layers": the top layer, above swarm/present). They parse, compose and
print; the logic lives in the layers below."""
