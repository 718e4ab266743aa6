"""Loading a controller (agents/loading.py, docs/controllers.md "Loading" and "Failures"):
the four forms of ``kind``, the typed parameters, and every way a plugin can be refused,
each a ScenarioError naming the field and the reason, before anything runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
import numpy as np
import pytest
from conftest import scenario

from agents.agent import AgentLogic
from agents.builtin_controllers import BUILTINS
from agents.loading import (
    ENTRY_POINT_GROUP,
    available_controllers,
    build_controller,
    check_controller,
    formation_offsets,
    load_plugin,
)
from swarm.core import config as cfg
from swarm.core.config import ScenarioError
from world.simulation import WorldModel

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "formation_pd.py"


def _with(kind: str, steps: int = 10, **params: Any) -> cfg.Scenario:
    base = scenario("paper-straight", steps=steps)
    c = msgspec.structs.replace(base.controller, kind=kind, params=dict(params))
    return msgspec.structs.replace(base, controller=c)


def _refused(kind: str, **params: Any) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        check_controller(_with(kind, **params), source="test", base=ROOT)
    return info.value


def register_entry_point(path: Path, name: str, value: str) -> None:
    """A distribution on ``path`` with one controller entry point (as pip would install it)."""
    info = path / "swarm_test_plugin-0.1.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: swarm-test-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\n{name} = {value}\n")


@pytest.mark.parametrize("name", list(BUILTINS))
def test_builtins_load_as_plugins(name: str) -> None:
    loaded = load_plugin(name)
    assert loaded.origin == "built-in"
    assert loaded.plugin.params is cfg.ControllerConfig
    s = _with(name)
    assert check_controller(s, source="test") is s  # nothing to resolve


def test_a_relative_file_path_is_made_absolute_and_params_completed() -> None:
    s = check_controller(
        _with("examples/formation_pd.py:PLUGIN", kp_per_s2=2), source="test", base=ROOT
    )
    assert s.controller.kind == f"{EXAMPLE}:PLUGIN"
    assert s.controller.params == {"kp_per_s2": 2.0, "kd_per_s": 2.0}
    assert load_plugin(s.controller.kind).origin == f"file {EXAMPLE}"


def test_module_attr_loads() -> None:
    s = check_controller(_with("tests.helpers.plugins:RAISES"), source="test")
    assert s.controller.params == {"at_step": 5, "agent": 2}
    assert load_plugin(s.controller.kind).plugin.name == "raises"


def test_an_entry_point_loads(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    register_entry_point(tmp_path, "pd-test", "tests.helpers.plugins:NAN")
    monkeypatch.syspath_prepend(str(tmp_path))
    loaded = load_plugin("pd-test")
    assert loaded.plugin.name == "nan"
    assert loaded.origin == "entry point tests.helpers.plugins:NAN (swarm-test-plugin)"
    names = [(n, o) for n, o, _p in available_controllers()]
    assert ("pd-test", loaded.origin) in names


@pytest.mark.parametrize(
    ("kind", "field", "reason"),
    [
        ("pdd", "controller.kind", "no controller 'pdd': not a built-in"),
        ("dmcp", "controller.kind", "did you mean 'dmpc'?"),
        ("no_such_module_xyz:PLUGIN", "controller.kind", "module 'no_such_module_xyz' failed"),
        ("tests.helpers.plugins:MISSING", "controller.kind", "has no attribute 'MISSING'"),
        ("tests.helpers.plugins:NOT_A_PLUGIN", "controller.kind", "is a object, not an agents"),
        ("examples/nothing.py:PLUGIN", "controller.kind", "no such file"),
        ("tests.helpers.plugins:REQUIRED", "controller.params.gain", "required parameter"),
    ],
)
def test_a_bad_plugin_is_refused_naming_the_reason(kind: str, field: str, reason: str) -> None:
    error = _refused(kind)
    assert (error.source, error.field) == ("test", field)
    assert reason in error.reason, error.reason


def test_a_file_that_fails_to_import_is_named(tmp_path: Path) -> None:
    broken = tmp_path / "broken.py"
    broken.write_text("import numpy\nraise RuntimeError('plugin import went wrong')\n")
    error = _refused(f"{broken}:PLUGIN")
    assert error.field == "controller.kind"
    assert str(broken) in error.reason and "RuntimeError: plugin import went wrong" in error.reason


@pytest.mark.parametrize(
    ("params", "field", "reason"),
    [
        ({"kp_per_s2": "fast"}, "controller.params.kp_per_s2", "expected float, got str"),
        ({"kp_per_s": 1.0}, "controller.params.kp_per_s", "did you mean `kp_per_s2`?"),
    ],
)
def test_bad_params_name_the_parameter(params: dict[str, Any], field: str, reason: str) -> None:
    error = _refused(str(EXAMPLE) + ":PLUGIN", **params)
    assert error.field == field and reason in error.reason, str(error)


def test_a_builtin_refuses_a_params_table() -> None:
    with pytest.raises(ScenarioError) as info:
        cfg.validate(_with("dmpc", gain=1.0), source="test")
    assert info.value.field == "controller.params"


def test_set_reaches_a_plugin_parameter() -> None:
    s = check_controller(_with(f"{EXAMPLE}:PLUGIN"), source="t")
    s = cfg.set_fields(s, {"controller.params.kd_per_s": 3}, source="t")
    s = check_controller(s, source="t")
    assert s.controller.params["kd_per_s"] == 3.0
    with pytest.raises(ScenarioError) as info:
        check_controller(
            cfg.set_fields(s, {"controller.params.kd_per_s": "x"}, source="t"), source="t"
        )
    assert info.value.field == "controller.params.kd_per_s"


def _fly(s: cfg.Scenario) -> list[Any]:
    world = WorldModel(s)
    agents = [AgentLogic(s, i) for i in range(1, s.n_agents + 1)]
    outputs = []
    for _ in range(s.time.steps):
        outs = [a.step(b) for a, b in zip(agents, world.sensor_bundles(), strict=True)]
        outputs.append(outs)
        world.advance(np.array([o.u_mps2 for o in outs]))
    return outputs


@pytest.mark.parametrize(("kind", "text"), [("RAISES", "ZeroDivisionError"), ("NAN", "non-finite")])
def test_a_failing_period_holds_the_last_command(kind: str, text: str) -> None:
    s = check_controller(_with(f"tests.helpers.plugins:{kind}", at_step=3), source="t")
    outputs = _fly(s)
    for k, outs in enumerate(outputs):
        follower = outs[1]  # agent 2
        if k < 3:
            assert follower.failure is None and follower.result is not None
        else:
            assert follower.failure is not None and text in follower.failure
            assert follower.result is None
            np.testing.assert_array_equal(follower.u_mps2, outputs[2][1].u_mps2)
        assert all(o.failure is None for i, o in enumerate(outs) if i != 1)
    if kind == "RAISES":
        assert "Traceback" in outputs[5][1].failure and "plugins.py" in outputs[5][1].failure


def test_build_gives_each_agent_its_seeded_generator() -> None:
    s = _with("dmpc")
    a, _ = build_controller(s, 2)
    b, name = build_controller(s, 2)
    assert name == "dmpc"
    ra, rb = a.solver._rng, b.solver._rng  # type: ignore[attr-defined]
    assert ra is not rb and ra.random() == rb.random()


def _estimated_by(name: str, **params: Any) -> cfg.Scenario:
    base = scenario("paper-straight", steps=12)
    e = msgspec.structs.replace(base.estimator, method=name, params=dict(params))
    s = cfg.validate(msgspec.structs.replace(base, estimator=e), source="t")
    return check_controller(s, source="t")


def test_an_estimator_plugin_behind_the_api_flies_the_builtin_bit_for_bit() -> None:
    builtin = _fly(_estimated_by("kalman"))
    plugin = _estimated_by("tests.helpers.plugins:DELEGATING_ESTIMATOR", method="kalman")
    assert plugin.estimator.params == {"method": "kalman", "fail_at_s": -1.0}
    flown = _fly(plugin)
    for a, b in zip(builtin, flown, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x.u_mps2, y.u_mps2)
    assert any(o.neighbours_seen for outs in flown for o in outs)


@pytest.mark.parametrize(
    ("method", "params", "field", "reason"),
    [
        ("kalmann", {}, "estimator.method", "did you mean 'kalman'?"),
        ("tests.helpers.plugins:RAISES", {}, "estimator.method", "not an agents.api.Estimator"),
        ("difference", {"x": 1}, "estimator.params", "takes no [estimator.params]"),
        ("tests.helpers.plugins:DELEGATING_ESTIMATOR", {"fail_at": 1}, "estimator.params.fail_at",
         "did you mean `fail_at_s`?"),
    ],
)  # fmt: skip
def test_a_bad_estimator_is_refused(
    method: str, params: dict[str, Any], field: str, reason: str
) -> None:
    with pytest.raises(ScenarioError) as info:
        _estimated_by(method, **params)
    assert info.value.field == field and reason in info.value.reason, str(info.value)


def test_an_estimator_that_raises_holds_the_last_command() -> None:
    s = _estimated_by("tests.helpers.plugins:DELEGATING_ESTIMATOR", fail_at_s=0.5)
    outputs = _fly(s)
    late = outputs[8][1]  # agent 2 at t = 0.8 s
    assert late.failure is not None and "the estimator plugin gave up" in late.failure
    np.testing.assert_array_equal(late.u_mps2, outputs[4][1].u_mps2)  # held since t = 0.5 s
    assert outputs[8][0].failure is None  # the leader estimates no one


def test_formation_offsets_are_one_read_only_array_per_scenario() -> None:
    """Every agent of a process shares one offsets array (issue 16: O(N), not O(N^2)); another
    scenario gets its own, and a controller's Setup a writable copy of it."""
    four = scenario("paper-straight", steps=10)
    five = scenario("paper-straight", steps=10, agents=5)
    first = formation_offsets(four)
    assert formation_offsets(four) is first
    assert not first.flags.writeable
    np.testing.assert_array_equal(first, np.asarray(four.formation.offsets_m))
    other = formation_offsets(five)
    assert other.shape == (5, 3)
    np.testing.assert_array_equal(other, np.asarray(five.formation.offsets_m))
    controller, _ = build_controller(four, 2)
    setup_offsets = controller._setup.offsets_m  # type: ignore[attr-defined]
    assert setup_offsets.flags.writeable and setup_offsets is not first
    np.testing.assert_array_equal(setup_offsets, first)
