"""Scenario variants (``extends`` and ``[set]``, swarm/core/config/load.py) and the built-in
variant paper-8-separated; the minimum separation's pair and time (swarm/core/metrics.py)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm.core import config as cfg
from swarm.core.config.validate import to_builtins
from swarm.core.metrics import closest_pair, compute_metrics, separation_text


def _flat(data: Any, prefix: str = "") -> dict[str, object]:
    """Every leaf of a nested dict/list by its dotted path."""
    if isinstance(data, dict):
        return {
            k: v for key, value in data.items() for k, v in _flat(value, f"{prefix}.{key}").items()
        }
    if isinstance(data, list | tuple):
        return {
            k: v for i, value in enumerate(data) for k, v in _flat(value, f"{prefix}[{i}]").items()
        }
    return {prefix: data}


def test_paper_8_separated_differs_from_paper_8_only_in_uav_8_start_y() -> None:
    base = _flat(to_builtins(cfg.load_scenario("paper-8")))
    variant = _flat(to_builtins(cfg.load_scenario("paper-8-separated")))
    assert base.keys() == variant.keys()
    changed = {k for k in base if base[k] != variant[k]}
    assert changed == {".name", ".description", ".initial.positions_m[7][1]"}
    assert (base[".initial.positions_m[7][1]"], variant[".initial.positions_m[7][1]"]) == (
        -4.0,
        -9.0,
    )


def test_paper_8_separated_starts_uavs_6_and_8_at_their_offset() -> None:
    s = cfg.load_scenario("paper-8-separated")
    p = np.asarray(s.initial.positions_m)
    d = np.asarray(s.formation.offsets_m)
    assert np.array_equal(p[7] - p[5], d[7] - d[5])
    found = closest_pair(p[None])
    assert found is not None and found.distance_m > 0.0


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def test_extends_merges_tables_and_applies_set_in_chain_order(tmp_path: Path) -> None:
    """A file over a builtin: its tables merge key by key, its [set] lands after the merge; a
    file over that file (by relative path) sees both, its own [set] last."""
    _write(
        tmp_path / "mid.toml",
        'extends = "paper-straight"\nname = "mid"\n[time]\nsteps = 40\n'
        '[set]\n"initial.positions_m[1][0]" = 7.5\n"controller.dmpc.horizon" = 7\n',
    )
    _write(
        tmp_path / "top.toml",
        'extends = "mid.toml"\nname = "top"\n[set]\n"controller.dmpc.horizon" = 9\n',
    )
    base = cfg.load_scenario("paper-straight")
    top = cfg.load_scenario(tmp_path / "top.toml")
    assert top.name == "top"
    assert top.time.steps == 40 and top.time.ts_s == base.time.ts_s  # merged, not replaced
    assert top.initial.positions_m[1][0] == 7.5
    assert top.initial.positions_m[1][1:] == base.initial.positions_m[1][1:]
    assert top.controller.dmpc.horizon == 9
    assert top.formation == base.formation


def test_a_change_in_the_base_file_reaches_the_variant(tmp_path: Path) -> None:
    """The base is read when the variant loads: change the base, the variant follows."""
    text = cfg.builtin_scenario_dir().joinpath("paper-straight.toml").read_text(encoding="utf-8")
    _write(
        tmp_path / "v.toml", 'extends = "base.toml"\n[set]\n"initial.positions_m[3][1]" = -9.0\n'
    )
    for seed in (0, 5):
        _write(tmp_path / "base.toml", re.sub(r"(?m)^seed = \d+", f"seed = {seed}", text))
        variant = cfg.load_scenario(tmp_path / "v.toml")
        assert variant.seed == seed
        assert variant.initial.positions_m[3][1] == -9.0


@pytest.mark.parametrize(
    ("files", "message"),
    [
        ({"a.toml": 'extends = "b.toml"', "b.toml": 'extends = "a.toml"'}, "extends: a cycle"),
        ({"a.toml": 'extends = "nowhere.toml"'}, "extends: no such file"),
        ({"a.toml": "extends = 3"}, "extends: a builtin scenario's name"),
        ({"a.toml": 'extends = "paper-8"\nset = 1'}, "set: a table"),
        ({"a.toml": 'extends = "paper-8"\n[set]\n"initial.nope" = 1'}, "initial.nope"),
        (
            {"a.toml": 'extends = "paper-8"\n[set]\n"initial.positions_m[9][0]" = 1.0'},
            "no such list item",
        ),
    ],
)
def test_bad_variants_are_refused_naming_the_file_and_field(
    tmp_path: Path, files: dict[str, str], message: str
) -> None:
    for name, text in files.items():
        _write(tmp_path / name, text)
    with pytest.raises(cfg.ScenarioError, match=message) as caught:
        cfg.load_scenario(tmp_path / "a.toml")
    assert "a.toml" in str(caught.value)


def test_set_outside_a_variant_is_refused() -> None:
    with pytest.raises(cfg.ScenarioError, match="set: only in a scenario with extends"):
        cfg.parse_scenario('name = "x"\n[set]\n"seed" = 1\n', source="x.toml")


def test_closest_pair_names_the_pair_and_first_frame() -> None:
    """UAVs 2 and 3 close to 0.5 m at frame 2 (and again at frame 3: the first counts)."""
    positions = np.array(
        [
            [[0.0, 0, 0], [10, 0, 0], [20, 0, 0]],
            [[0.0, 0, 0], [10, 0, 0], [12, 0, 0]],
            [[0.0, 0, 0], [10, 0, 0], [10.5, 0, 0]],
            [[0.0, 0, 0], [10, 0, 0], [10.5, 0, 0]],
        ]
    )
    found = closest_pair(positions)
    assert found is not None
    assert (found.distance_m, found.frame, found.pair) == (0.5, 2, (2, 3))
    assert closest_pair(positions[:, :1]) is None
    m = compute_metrics(
        positions_m=positions,
        reference_m=np.zeros((4, 3)),
        inputs_mps2=np.zeros((3, 3, 3)),
        offsets_m=np.zeros((3, 3)),
        ts_s=0.1,
        solve_ms=[],
    )
    assert (m.min_separation_m, m.min_separation_pair, m.min_separation_t_s) == (0.5, (2, 3), 0.2)
    assert separation_text(m) == "0.50 m (UAVs 2 and 3, t = 0.2 s)"


def test_coincident_uavs_are_a_pair_not_one_uav_with_itself() -> None:
    """paper-8 as printed: UAVs 6 and 8 at one point at t = 0."""
    s = cfg.load_scenario("paper-8")
    found = closest_pair(np.asarray(s.initial.positions_m)[None])
    assert found is not None and (found.distance_m, found.pair, found.frame) == (0.0, (6, 8), 0)
