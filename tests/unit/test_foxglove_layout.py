"""The Foxglove layout of docs/foxglove/swarm-layout.json (docs/foxglove.md, "The layout") names
only channels and fields the recorder writes, and its panel tree only panels it configures."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import msgspec

from swarm.recording import foxglove

LAYOUT = Path(__file__).resolve().parents[2] / "docs" / "foxglove" / "swarm-layout.json"


def _leaves(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def test_the_layout_shows_the_scene_each_uavs_error_and_the_events() -> None:
    layout = json.loads(LAYOUT.read_text())
    panels = layout["configById"]
    assert sorted(_leaves(layout["layout"])) == sorted(panels)
    kinds = {panel_id.split("!")[0] for panel_id in panels}
    assert kinds == {"3D", "Plot", "RosOut"}  # RosOut: Foxglove's Log panel
    three_d = panels["3D!swarm"]
    assert three_d["topics"][foxglove.SCENE_TOPIC]["visible"] is True
    assert set(three_d["topics"]) <= set(foxglove.SCHEMAS)
    fields = {f.name for f in msgspec.structs.fields(foxglove.FormationErrors)}
    errors = []
    for panel_id, config in panels.items():
        if not panel_id.startswith("Plot!"):
            continue
        for path in config["paths"]:
            found = re.fullmatch(r"(/foxglove/\w+)\.(\w+)(\[(\d+)\])?", path["value"])
            assert found, path
            assert found.group(1) == foxglove.FORMATION_ERRORS_TOPIC
            assert found.group(2) in fields
            if found.group(4) is not None:
                errors.append(int(found.group(4)))
    assert errors == list(range(8))  # the leader and every follower of up to 8 UAVs
    assert panels["RosOut!events"]["topicToRender"] == foxglove.LOG_TOPIC
