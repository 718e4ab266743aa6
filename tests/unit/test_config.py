"""Scenario loading and validation (swarm/core/config/) and the builtin scenario files."""

from __future__ import annotations

import math
import pickle
import re
from pathlib import Path
from typing import Any

import msgspec
import pytest

from swarm.core import config
from swarm.core.config import (
    DrydenWind,
    GustWind,
    Scenario,
    ScenarioError,
    apply_overrides,
    builtin_scenarios,
    from_json,
    generated_scenario,
    load_scenario,
    parse_scenario,
    sensing_targets,
    to_json,
    validate,
)

BUILTINS = ["paper-8", "paper-8-separated", "paper-straight", "paper-turn"]
SCENARIO_DIR = Path(str(config.builtin_scenario_dir()))


def straight() -> Scenario:
    return load_scenario("paper-straight")


def straight_text() -> str:
    return (SCENARIO_DIR / "paper-straight.toml").read_text(encoding="utf-8")


_SEGMENT = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def with_field(obj: Any, path: str, value: Any) -> Any:
    """A copy of ``obj`` with the field at a dotted path (``a.b[2]``) replaced."""
    segments: list[str | int] = [name or int(index) for name, index in _SEGMENT.findall(path)]
    return _replace(obj, segments, value)


def _replace(obj: Any, segments: list[str | int], value: Any) -> Any:
    head, rest = segments[0], segments[1:]
    child = getattr(obj, head) if isinstance(head, str) else obj[head]
    new = _replace(child, rest, value) if rest else value
    if isinstance(head, str):
        return msgspec.structs.replace(obj, **{head: new})
    items = list(obj)
    items[head] = new
    return type(obj)(items)


def test_with_field_helper() -> None:
    s = with_field(straight(), "vehicle.a_max_mps2[1]", 9.0)
    assert s.vehicle.a_max_mps2 == (5.0, 9.0, 5.0)
    s = with_field(straight(), "formation.offsets_m[2][0]", 1.0)
    assert s.formation.offsets_m[2] == (1.0, -5.0, 0.0)


# ------------------------------------------------------------------------------------------
# Builtins


def test_builtin_scenarios_lists_the_shipped_files() -> None:
    assert builtin_scenarios() == BUILTINS
    assert sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")) == BUILTINS


@pytest.mark.parametrize("name", BUILTINS)
def test_every_builtin_loads_and_validates(name: str) -> None:
    s = load_scenario(name)
    assert s.name == name
    assert validate(s, source=name) == s
    assert s.description


@pytest.mark.parametrize("name", BUILTINS)
def test_builtins_carry_table_1(name: str) -> None:
    s = load_scenario(name)
    d = s.controller.dmpc
    assert s.time.ts_s == 0.1
    assert s.time.steps == 150
    assert d.horizon == 5
    assert d.p_diag == (1.0, 1.0, 1.0, 0.1, 0.1, 0.1)
    assert d.g_diag == (10.0, 10.0, 10.0, 1.0, 1.0, 1.0)
    assert d.q_diag == (0.1, 0.1, 0.1)
    assert d.r_diag == (0.1, 0.1, 0.1)
    assert s.wind == config.WindConfig(components=[config.PaperWind()])
    assert s.reference.start_m == (5.0, 5.0, 0.0)
    assert s.reference.heading_rad == pytest.approx(math.pi / 2)
    assert s.initial.speed_mps is None  # = v_min: the paper's v = 0 is singular


def test_builtins_share_the_settings_the_paper_leaves_out() -> None:
    ref = straight()
    for name in ["paper-turn", "paper-8"]:
        s = load_scenario(name)
        for part in ["time", "vehicle", "wind", "sensors", "estimator", "controller"]:
            if (name, part) == ("paper-8", "vehicle"):
                continue  # its own input limits: test_paper_8_flies_6_mps_with_wider_limits
            assert getattr(s, part) == getattr(ref, part), (name, part)


def test_paper_8_flies_6_mps_with_wider_limits() -> None:
    """The paper's 6 m/s; a_max = da_max = 10 m/s^2, not in the paper (docs/model.md section
    9); every other vehicle value as the 4-UAV cases."""
    s, ref = load_scenario("paper-8"), straight()
    assert s.reference.speed_mps == ref.reference.speed_mps == 6.0
    assert s.vehicle.a_max_mps2 == s.vehicle.da_max_mps2 == (10.0, 10.0, 10.0)
    assert ref.vehicle.a_max_mps2 == ref.vehicle.da_max_mps2 == (5.0, 5.0, 5.0)
    widened = msgspec.structs.replace(
        s.vehicle, a_max_mps2=ref.vehicle.a_max_mps2, da_max_mps2=ref.vehicle.da_max_mps2
    )
    assert widened == ref.vehicle


def test_default_scenario_is_paper_straight() -> None:
    assert load_scenario() == straight()
    assert config.DEFAULT_SCENARIO == "paper-straight"


def test_paper_straight_is_the_diamond_with_the_papers_l() -> None:
    s = straight()
    assert s.formation.offsets_m == [(0, 0, 0), (-5, -5, 0), (5, -5, 0), (0, -10, 0)]
    assert sensing_targets(s) == [[], [0], [0], [1, 2]]
    assert s.reference.kind == "straight"


def test_paper_turn_differs_from_straight_only_in_the_reference() -> None:
    s, ref = load_scenario("paper-turn"), straight()
    assert s.reference.kind == "turn"
    assert (s.reference.turn_start_s, s.reference.radius_start_m, s.reference.radius_end_m) == (
        2.0,
        40.0,
        20.0,
    )
    assert s.formation == ref.formation
    assert s.initial == ref.initial
    assert s.formation.frame == "inertial"


def test_paper_8_is_table_4_as_printed() -> None:
    s = load_scenario("paper-8")
    assert s.n_agents == 8
    assert s.initial.positions_m[0] == (2.0, 2.0, 0.0)
    assert s.initial.positions_m[5] == s.initial.positions_m[7] == (-4.0, -4.0, 0.0)
    assert s.formation.offsets_m[7] == (0.0, -15.0, 0.0)
    assert sensing_targets(s) == [[], [0], [0], [0], [1], [2], [3], [5]]
    assert s.reference.kind == "straight"


# ------------------------------------------------------------------------------------------
# Semantic errors

D = "controller.dmpc"
SEMANTIC_CASES: list[tuple[str, Any, str, str]] = [
    # (field to replace, value, field reported, fragment of the reason)
    ("formation.offsets_m[0]", (1.0, 0.0, 0.0), "formation.offsets_m[0]", "(0.0, 0.0, 0.0)"),
    ("initial.positions_m", [(0.0, 0.0, 0.0)] * 3, "initial.positions_m", "got 3"),
    ("formation.sensing", [(2, 1), (3, 1), (5, 2)], "formation.sensing", "not a UAV id"),
    ("formation.sensing", [(2, 0), (3, 1), (4, 2)], "formation.sensing", "not a UAV id (1..4)"),
    ("formation.sensing", [(2, 1), (3, 1), (4, 4)], "formation.sensing", "itself"),
    ("formation.sensing", [(2, 1), (3, 1), (4, 2), (2, 1)], "formation.sensing", "duplicate"),
    ("formation.sensing", [(2, 4), (4, 2), (3, 1)], "formation.sensing", "cycle 2 -> 4 -> 2"),
    ("formation.sensing", [(2, 3), (3, 4), (4, 2)], "formation.sensing", "cycle 2 -> 3 -> 4 -> 2"),
    ("formation.sensing", [(1, 2), (2, 3), (3, 4)], "formation.sensing", "leader (UAV 1)"),
    (
        "formation.sensing",
        [(2, 1), (4, 2)],
        "formation.sensing",
        "UAV 3 cannot reach the leader (UAV 1) through the sensing graph",
    ),
    ("formation.sensing", [(2, 1), (3, 1), (4, 5 - 1)], "formation.sensing", "itself"),
    ("time.ts_s", -0.1, "time.ts_s", "must be > 0.0, got -0.1"),
    ("time.ts_s", 0.0, "time.ts_s", "must be > 0.0"),
    ("time.steps", 0, "time.steps", "must be >= 1, got 0"),
    ("time.substeps", 0, "time.substeps", ">= 1"),
    (f"{D}.horizon", 0, f"{D}.horizon", ">= 1"),
    ("vehicle.v_min_mps", 0.0, "vehicle.v_min_mps", "> 0"),
    ("vehicle.v_max_mps", 1.0, "vehicle.v_max_mps", "v_min_mps"),
    ("vehicle.gamma_max_rad", 0.0, "vehicle.gamma_max_rad", "> 0"),
    ("vehicle.gamma_max_rad", math.pi / 2, "vehicle.gamma_max_rad", "< pi/2"),
    ("vehicle.a_max_mps2[1]", 0.0, "vehicle.a_max_mps2[1]", "> 0"),
    ("vehicle.da_max_mps2[2]", -1.0, "vehicle.da_max_mps2[2]", "> 0"),
    (f"{D}.gain_min", 0.0, f"{D}.gain_min", "> 0"),
    (f"{D}.gain_max", 0.1, f"{D}.gain_max", "gain_min"),
    (f"{D}.gain_change_weight", -0.5, f"{D}.gain_change_weight", ">= 0"),
    (f"{D}.initial", 4, f"{D}.initial", ">= 8"),
    ("controller.backstepping.k1", 0.0, "controller.backstepping.k1", "> 0"),
    ("controller.backstepping.k2", -1.0, "controller.backstepping.k2", "> 0"),
    (f"{D}.ants", 1, f"{D}.ants", ">= 2"),
    (f"{D}.archive", 1, f"{D}.archive", ">= 2"),
    (f"{D}.iterations", 0, f"{D}.iterations", ">= 1"),
    (f"{D}.q", 0.0, f"{D}.q", "> 0"),
    (f"{D}.xi", -0.5, f"{D}.xi", "> 0"),
    (f"{D}.p_diag[4]", -0.1, f"{D}.p_diag[4]", ">= 0"),
    (f"{D}.p_diag[0]", 0.0, f"{D}.p_diag[0]", "> 0"),
    (f"{D}.g_diag[2]", 0.0, f"{D}.g_diag[2]", "> 0"),
    (f"{D}.g_diag[5]", -1.0, f"{D}.g_diag[5]", ">= 0"),
    (f"{D}.q_diag[0]", -1.0, f"{D}.q_diag[0]", ">= 0"),
    (f"{D}.r_diag[1]", -1.0, f"{D}.r_diag[1]", ">= 0"),
    ("sensors.vision_noise_std[1]", -0.01, "sensors.vision_noise_std[1]", ">= 0"),
    ("sensors.nav_position_noise_std_m", -1.0, "sensors.nav_position_noise_std_m", ">= 0"),
    ("sensors.nav_velocity_noise_std_mps", -1.0, "sensors.nav_velocity_noise_std_mps", ">= 0"),
    ("sensors.nav_angle_noise_std_rad", -1.0, "sensors.nav_angle_noise_std_rad", ">= 0"),
    ("sensors.fov_half_angle_rad", 0.0, "sensors.fov_half_angle_rad", "(0, pi]"),
    ("sensors.fov_half_angle_rad", 3.2, "sensors.fov_half_angle_rad", "(0, pi]"),
    ("sensors.max_range_m", 0.0, "sensors.max_range_m", "> 0"),
    ("estimator.kalman_accel_std_mps2", 0.0, "estimator.kalman_accel_std_mps2", "> 0"),
    ("estimator.kalman_position_std_m", 0.0, "estimator.kalman_position_std_m", "> 0"),
    ("reference.speed_mps", 0.5, "reference.speed_mps", "[v_min_mps, v_max_mps]"),
    ("reference.speed_mps", 25.0, "reference.speed_mps", "got 25.0"),
    ("reference.radius_start_m", 0.0, "reference.radius_start_m", "> 0"),
    ("reference.radius_end_m", -20.0, "reference.radius_end_m", "> 0"),
    ("reference.turn_start_s", -1.0, "reference.turn_start_s", ">= 0"),
    ("reference.climb_rad", 1.0, "reference.climb_rad", "gamma_max_rad"),
    ("initial.speed_mps", 0.0, "initial.speed_mps", "[v_min_mps, v_max_mps]"),
    ("initial.speed_mps", 21.0, "initial.speed_mps", "[v_min_mps, v_max_mps]"),
    ("initial.gamma_rad", -0.7, "initial.gamma_rad", "gamma_max_rad"),
    (
        "wind.components",
        [DrydenWind(sigma_mps=(1.0, -1.0, 0.5))],
        "wind.components[0].sigma_mps[1]",
        ">= 0",
    ),
    (
        "wind.components",
        [DrydenWind(length_m=(0.0, 1.0, 1.0))],
        "wind.components[0].length_m[0]",
        "> 0",
    ),
    ("wind.components", [DrydenWind(airspeed_mps=0.0)], "wind.components[0].airspeed_mps", "> 0"),
    (
        "wind.components",
        [config.PaperWind(), GustWind(duration_s=0.0)],
        "wind.components[1].duration_s",
        "> 0",
    ),
    ("time.ts_s", math.nan, "time.ts_s", "finite, got nan"),
    ("vehicle.a_max_mps2[0]", math.inf, "vehicle.a_max_mps2[0]", "finite, got inf"),
    ("formation.offsets_m[2][1]", math.nan, "formation.offsets_m[2][1]", "finite"),
    ("initial.positions_m[3][2]", -math.inf, "initial.positions_m[3][2]", "finite"),
    ("reference.heading_rad", math.inf, "reference.heading_rad", "finite"),
    ("seed", -1, "seed", ">= 0"),
    ("name", " ", "name", "empty"),
]


@pytest.mark.parametrize(
    ("path", "value", "field", "fragment"),
    SEMANTIC_CASES,
    ids=[f"{c[0]}={c[1]!r}"[:60] for c in SEMANTIC_CASES],
)
def test_semantic_errors_name_the_field(path: str, value: Any, field: str, fragment: str) -> None:
    bad = with_field(straight(), path, value)
    with pytest.raises(ScenarioError) as info:
        validate(bad, source="test-source")
    err = info.value
    assert (err.source, err.field) == ("test-source", field), str(err)
    assert fragment in err.reason
    assert str(err) == f"test-source: {field}: {err.reason}"


def test_no_uav_at_all() -> None:
    s = with_field(with_field(straight(), "formation.offsets_m", []), "initial.positions_m", [])
    s = with_field(s, "formation.sensing", [])
    with pytest.raises(ScenarioError) as info:
        validate(s, source="x")
    assert info.value.field == "formation.offsets_m"


def test_a_lone_leader_is_valid() -> None:
    s = msgspec.structs.replace(
        straight(),
        formation=config.FormationConfig(offsets_m=[(0.0, 0.0, 0.0)], sensing=[]),
        initial=config.InitialConfig(positions_m=[(1.0, 1.0, 0.0)]),
    )
    assert validate(s, source="x").n_agents == 1
    assert sensing_targets(s) == [[]]


def test_unreachable_follower_that_observes_no_one_is_explained() -> None:
    with pytest.raises(ScenarioError, match=r"UAV 4 cannot reach .* \(it observes no UAV\)"):
        validate(with_field(straight(), "formation.sensing", [(2, 1), (3, 1)]), source="x")


@pytest.mark.parametrize(
    ("old", "new", "field", "fragment"),
    [
        ("ts_s = 0.1", "ts_s = -0.1", "time.ts_s", "must be > 0.0, got -0.1"),
        ("ts_s = 0.1", "ts_s = nan", "time.ts_s", "finite"),
        ("steps = 150", "steps = 0", "time.steps", ">= 1"),
        ("[4, 2], [4, 3]]", "[4, 2], [2, 4]]", "formation.sensing", "cycle 2 -> 4 -> 2"),
        ("speed_mps = 6.0", "speed_mps = 0.5", "reference.speed_mps", "v_min_mps"),
        ("k1 = 0.5", "k1 = 0", "controller.backstepping.k1", "> 0"),
    ],
)
def test_semantic_errors_from_toml_text(old: str, new: str, field: str, fragment: str) -> None:
    text = straight_text()
    assert old in text
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text.replace(old, new, 1), source="edited.toml")
    assert (info.value.source, info.value.field) == ("edited.toml", field)
    assert fragment in info.value.reason


def test_validate_rechecks_types_of_structs_built_in_code() -> None:
    bad = with_field(straight(), "time.ts_s", "fast")
    with pytest.raises(ScenarioError) as info:
        validate(bad, source="x")
    assert info.value.field == "time.ts_s"
    assert "expected float, got str" in info.value.reason


def test_validate_normalises_ints_to_floats() -> None:
    s = validate(with_field(straight(), "time.ts_s", 1), source="x")
    assert type(s.time.ts_s) is float
    assert s.time.ts_s == 1.0


# ------------------------------------------------------------------------------------------
# Schema errors (msgspec) and TOML errors


@pytest.mark.parametrize(
    ("old", "new", "field", "fragment"),
    [
        ("steps = 150", "steps = 150\nfoo = 1", "time.foo", "unknown field"),
        ("ts_s = 0.1", "ts = 0.1", "time.ts", "did you mean `ts_s`?"),
        (
            "[controller.backstepping]",
            "[controller.backsteping]",
            "controller.backsteping",
            "backstepping",
        ),
        ('name = "paper-straight"', 'name = "x"\ncolour = "red"', "colour", "unknown field"),
        ("sensing = [[2, 1], [3, 1], [4, 2], [4, 3]]", "", "formation.sensing", "missing"),
        ('name = "paper-straight"', "", "name", "required field is missing"),
        ("steps = 150", 'steps = "many"', "time.steps", "expected int, got str"),
        ("steps = 150", "steps = 1.5", "time.steps", "expected int, got float"),
        ("seed = 0", "seed = true", "seed", "expected int, got bool"),
        ("[5.0, -5.0, 0.0],   # 3", "[5.0, -5.0],  # 3", "formation.offsets_m[2]", "length 3"),
        ("[4, 2], [4, 3]]", '[4, 2], [4, "3"]]', "formation.sensing[3][1]", "expected int"),
        (
            'kind = "dmpc"',
            'kind = "p i d"',
            "controller.kind",
            "not a built-in (dmpc, backstepping, qp, none), an entry-point name",
        ),
        ('kind = "paper"', 'kind = "storm"', "wind.components[0].kind", "'paper', 'constant'"),
        ('frame = "inertial"', 'frame = "body"', "formation.frame", "'heading', 'inertial'"),
        ('kind = "paper"', "", "wind.components[0].kind", "missing"),
        ("horizon = 5", "horizon = [5]", "controller.dmpc.horizon", "expected int, got array"),
        (
            "[controller.backstepping]",
            '[controller.backstepping]\nlaw = "eq13"',
            "controller.backstepping.law",
            "expected one of 'eq25', 'eq31'",
        ),
    ],
)
def test_schema_errors_name_the_field(old: str, new: str, field: str, fragment: str) -> None:
    text = straight_text()
    assert old in text
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text.replace(old, new, 1), source="edited.toml")
    assert info.value.source == "edited.toml"
    assert info.value.field == field, str(info.value)
    assert fragment in info.value.reason, str(info.value)


def test_schema_error_at_the_top_level() -> None:
    with pytest.raises(ScenarioError) as info:
        from_json(b"[1, 2]", source="x.json")
    assert info.value.field == "<scenario>"
    assert "expected object, got array" in info.value.reason


@pytest.mark.parametrize("text", ["name = ", "[time\nts_s = 0.1", "a = 1\na = 2", "x = [1, 2"])
def test_bad_toml(text: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="broken.toml")
    assert (info.value.source, info.value.field) == ("broken.toml", "<toml>")
    assert str(info.value).startswith("broken.toml: <toml>: ")
    assert info.value.reason


def test_scenario_error_attributes_and_pickling() -> None:
    err = ScenarioError("f.toml", "time.ts_s", "must be > 0.0, got -0.1")
    assert str(err) == "f.toml: time.ts_s: must be > 0.0, got -0.1"
    back = pickle.loads(pickle.dumps(err))
    assert (back.source, back.field, back.reason) == (err.source, err.field, err.reason)
    assert str(back) == str(err)


# ------------------------------------------------------------------------------------------
# load_scenario


def test_load_from_a_path(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(straight_text().replace('name = "paper-straight"', 'name = "mine"'))
    assert load_scenario(path).name == "mine"
    assert load_scenario(str(path)).name == "mine"


def test_errors_in_a_file_name_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(straight_text().replace("ts_s = 0.1", "ts_s = -1.0"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert info.value.source == str(path)
    assert str(info.value) == f"{path}: time.ts_s: must be > 0.0, got -1.0"


def test_unknown_builtin_name_lists_the_builtins() -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario("paper-nine")
    assert info.value.source == "paper-nine"
    assert info.value.field == "<scenario>"
    assert ", ".join(BUILTINS) in info.value.reason


def test_missing_file_names_it_and_lists_the_builtins(tmp_path: Path) -> None:
    path = tmp_path / "absent.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert (info.value.source, info.value.field) == (str(path), "<file>")
    assert "no such file" in info.value.reason
    assert "paper-straight" in info.value.reason


def test_a_directory_is_not_a_scenario(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path)
    assert info.value.field == "<file>"


# ------------------------------------------------------------------------------------------
# generated_scenario


@pytest.mark.parametrize("n", [1, 2, 5, 16, 64, 1000])
def test_generated_scenario_is_a_valid_tree(n: int) -> None:
    s = generated_scenario(n, base=straight(), seed=7)
    assert validate(s, source="x") == s
    assert s.name == f"generated-{n}"
    assert s.n_agents == len(s.initial.positions_m) == n
    assert s.seed == 7
    # A tree: every follower observes exactly one UAV, the leader none.
    targets = sensing_targets(s)
    assert targets[0] == []
    assert all(len(t) == 1 for t in targets[1:])
    offsets = s.formation.offsets_m
    width = math.ceil(math.sqrt(n))
    for i, (t,) in enumerate(targets[1:], start=1):
        x, y, _ = offsets[i]
        tx, ty, _ = offsets[t]
        assert y < 0
        if t == 0:
            assert y == -5.0  # the first row observes the leader
        else:
            assert (tx, ty) == (x, y + 5.0)  # the UAV directly ahead in its column
        assert abs(x) <= (width - 1) / 2 * 5.0
    # Rows are at most ceil(sqrt(N)) wide, centred on the leader's column.
    rows: dict[float, list[float]] = {}
    for x, y, _ in offsets[1:]:
        rows.setdefault(y, []).append(x)
    assert all(len(xs) <= width for xs in rows.values())
    assert all(abs(sum(xs) / len(xs)) <= 2.5 for xs in rows.values())
    # Initial positions: reference start - (3, 3, 0) + d_i + uniform +-1.5 m in x and y.
    sx, sy, sz = s.reference.start_m
    for (dx, dy, dz), (px, py, pz) in zip(offsets, s.initial.positions_m, strict=True):
        assert abs(px - (sx - 3.0 + dx)) <= 1.5
        assert abs(py - (sy - 3.0 + dy)) <= 1.5
        assert pz == sz + dz == 0.0


def test_generated_scenario_is_deterministic() -> None:
    base = straight()
    a = generated_scenario(16, base=base, seed=3)
    assert generated_scenario(16, base=base, seed=3) == a
    assert to_json(generated_scenario(16, base=base, seed=3)) == to_json(a)
    b = generated_scenario(16, base=base, seed=4)
    assert b.formation == a.formation
    assert b.initial.positions_m != a.initial.positions_m


def test_generated_scenario_defaults_to_the_base_seed_and_keeps_its_settings() -> None:
    base = msgspec.structs.replace(straight(), seed=11)
    s = generated_scenario(5, base=base)
    assert s.seed == 11
    assert s == generated_scenario(5, base=base, seed=11)
    for part in ["time", "vehicle", "reference", "wind", "sensors", "estimator", "controller"]:
        assert getattr(s, part) == getattr(base, part)


def test_generated_scenario_layout_for_small_n() -> None:
    assert generated_scenario(1, base=straight()).formation.offsets_m == [(0.0, 0.0, 0.0)]
    s = generated_scenario(5, base=straight())
    assert s.formation.offsets_m == [
        (0.0, 0.0, 0.0),
        (-5.0, -5.0, 0.0),
        (0.0, -5.0, 0.0),
        (5.0, -5.0, 0.0),
        (0.0, -10.0, 0.0),
    ]
    assert s.formation.sensing == [(2, 1), (3, 1), (4, 1), (5, 3)]


@pytest.mark.parametrize("n", [0, -3])
def test_generated_scenario_needs_a_uav(n: int) -> None:
    with pytest.raises(ScenarioError) as info:
        generated_scenario(n, base=straight())
    assert info.value.field == "formation.offsets_m"


# ------------------------------------------------------------------------------------------
# apply_overrides


def test_apply_overrides() -> None:
    base = straight()
    assert apply_overrides(base, source="x") == base
    s = apply_overrides(base, source="x", steps=20, seed=5, controller="backstepping")
    assert (s.time.steps, s.seed, s.controller.kind) == (20, 5, "backstepping")
    assert s.formation == base.formation
    assert apply_overrides(base, source="x", agents=4) == base


def test_apply_overrides_agents_generates_a_formation() -> None:
    base = load_scenario("paper-turn")
    s = apply_overrides(base, source="x", agents=9, seed=2, steps=30, controller="qp")
    assert s == msgspec.structs.replace(
        generated_scenario(9, base=base, seed=2),
        time=msgspec.structs.replace(base.time, steps=30),
        controller=msgspec.structs.replace(base.controller, kind="qp"),
    )
    assert s.reference == base.reference
    assert s.n_agents == 9


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"steps": 0}, "time.steps"),
        ({"seed": -1}, "seed"),
        ({"controller": "p i d"}, "controller.kind"),
        ({"controller": "mod:not-an-attr"}, "controller.kind"),
        ({"agents": 0}, "agents (--agents)"),
        ({"agents": 3, "seed": -2}, "seed"),
    ],
)
def test_apply_overrides_revalidates(kwargs: dict[str, Any], field: str) -> None:
    with pytest.raises(ScenarioError) as info:
        apply_overrides(straight(), source="cli", **kwargs)
    assert (info.value.source, info.value.field) == ("cli", field)


# ------------------------------------------------------------------------------------------
# JSON


@pytest.mark.parametrize("name", BUILTINS)
def test_json_round_trip(name: str) -> None:
    s = load_scenario(name)
    data = to_json(s)
    assert from_json(data, source="config.json") == s
    assert to_json(from_json(data, source="config.json")) == data


def test_json_round_trip_of_a_generated_scenario() -> None:
    s = generated_scenario(64, base=load_scenario("paper-8"), seed=9)
    assert from_json(to_json(s), source="x") == s


def test_json_is_the_resolved_configuration_in_schema_order() -> None:
    decoded = msgspec.json.decode(to_json(straight()))
    assert list(decoded) == list(Scenario.__struct_fields__)
    assert list(decoded["time"]) == ["ts_s", "steps", "substeps"]
    assert decoded["initial"]["speed_mps"] is None
    assert decoded["wind"]["components"][0]["kind"] == "paper"


def test_from_json_errors() -> None:
    with pytest.raises(ScenarioError) as info:
        from_json(b"{not json", source="rec.mcap")
    assert (info.value.source, info.value.field) == ("rec.mcap", "<json>")
    data = to_json(with_field(straight(), "seed", 3)).replace(b'"ts_s":0.1', b'"ts_s":0.0')
    with pytest.raises(ScenarioError) as info:
        from_json(data, source="rec.mcap")
    assert info.value.field == "time.ts_s"
    data = to_json(straight()).replace(b'"ts_s":0.1', b'"ts_s":"0.1"')
    with pytest.raises(ScenarioError) as info:
        from_json(data, source="rec.mcap")
    assert info.value.field == "time.ts_s"


# ------------------------------------------------------------------------------------------
# sensing_targets


def test_sensing_targets() -> None:
    assert sensing_targets(straight()) == [[], [0], [0], [1, 2]]
    s = with_field(straight(), "formation.sensing", [(4, 3), (3, 1), (2, 1), (4, 2)])
    assert sensing_targets(s) == [[], [0], [0], [1, 2]]
