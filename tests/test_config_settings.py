"""Typed settings (robot_stack.config.read_settings) and the scenario configs' settings
(each scenario package's settings module): unknown keys in a file or a --set override, wrong
types and ranges, defaults, nested tables."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from robot_stack.config import (Config, ConfigError, close_matches, load_settings, read_settings, setting,
                                settings_keys)
from robot_stack.scenarios.b1_z1_door.door_settings import DoorScenarioSettings
from robot_stack.scenarios.b1_z1_load.load_settings import LoadScenarioSettings
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotScenarioSettings
from robot_stack.scenarios.scenario_file import scenario_config_path

SETTINGS = {"b1_z1_load": LoadScenarioSettings, "b1_z1_door": DoorScenarioSettings,
            "ballbot": BallbotScenarioSettings}


def scenario_settings(name: str, overrides=()):
    return SETTINGS[name].load(overrides)


# -- a small schema of every supported field type -------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class Inner:
    rate_hz: float = setting(positive=True)
    mode: str = setting("a", choices=("a", "b"))
    rows: tuple[tuple[float, float], ...] = setting(((0.0, 0.0),), min_length=1, increasing=True)


@dataclass(frozen=True, kw_only=True)
class Named:
    value: int = setting(min=0)


@dataclass(frozen=True, kw_only=True)
class Outer:
    duration_s: float = setting(positive=True)
    steps: int = setting(1, min=1, max=10)
    flag: bool = False
    name: str
    gains: tuple[float, ...] = setting(length=3, min=0.0)
    tasks: list[str] = setting(default_factory=list)
    weights: dict[str, float] = setting(default_factory=dict, keys=("x", "y"), positive=True)
    limit: float | None = None
    anything: Any = None
    raw: Config | None = None
    even: int = setting(2, check=lambda v: None if v % 2 == 0 else f"must be even, got {v}")
    inner: Inner
    maybe: Inner | None = None


@dataclass(frozen=True, kw_only=True)
class WithRest:
    fixed: str
    named: dict[str, Named] = setting(default_factory=dict, rest=True)


BASE = {"duration_s": 2, "name": "n", "gains": [1, 2, 3], "inner": {"rate_hz": 70}}


def outer(**changes) -> Outer:
    return read_settings(Outer, Config.from_dict({**BASE, **changes}, "x.toml"))


def error_of(fn, *args) -> str:
    with pytest.raises(ConfigError) as info:
        fn(*args)
    return str(info.value)


def test_every_field_type_and_the_defaults():
    s = outer(tasks=["a", "b"], weights={"x": 1.5}, anything={"k": [1]}, raw={"q": 1}, maybe={"rate_hz": 1.0})
    assert s.duration_s == 2.0 and isinstance(s.duration_s, float)
    assert s.steps == 1 and s.flag is False and s.name == "n"
    assert s.gains == (1.0, 2.0, 3.0) and s.tasks == ["a", "b"] and s.weights == {"x": 1.5}
    assert s.limit is None and s.anything == {"k": [1]} and s.raw.get("q") == 1 and s.even == 2
    assert s.inner == Inner(rate_hz=70.0) and s.inner.rows == ((0.0, 0.0),) and s.inner.mode == "a"
    assert s.maybe.rate_hz == 1.0
    with pytest.raises(AttributeError):
        s.name = "other"  # frozen


@pytest.mark.parametrize("changes, key, words", [
    ({"duration_s": 0}, "duration_s", "> 0.0"),
    ({"duration_s": "long"}, "duration_s", "must be a number"),
    ({"duration_s": True}, "duration_s", "must be a number"),
    ({"steps": 0}, "steps", ">= 1"),
    ({"steps": 11}, "steps", "<= 10"),
    ({"steps": 1.5}, "steps", "must be an integer"),
    ({"flag": 1}, "flag", "must be bool"),
    ({"gains": [1, 2]}, "gains", "3 entries"),
    ({"gains": [1, -2, 3]}, "gains[1]", ">= 0.0"),
    ({"tasks": ["a", 3]}, "tasks[1]", "must be str"),
    ({"weights": {"x": 0.0}}, "weights.x", "> 0.0"),
    ({"even": 3}, "even", "must be even"),
    ({"inner": {"rate_hz": 70, "mode": "c"}}, "inner.mode", "expected one of"),
    ({"inner": {"rate_hz": 70, "rows": []}}, "inner.rows", "at least 1"),
    ({"inner": {"rate_hz": 70, "rows": [[0, 1, 2]]}}, "inner.rows[0]", "2 entries"),
    ({"inner": {"rate_hz": 70, "rows": [[1, 0], [1, 0]]}}, "inner.rows", "strictly increasing"),
    ({"inner": 3}, "inner", "must be a table"),
])
def test_wrong_types_and_ranges_name_the_key(changes, key, words):
    message = error_of(lambda: outer(**changes))
    assert message.startswith("x.toml: ") and f"'{key}'" in message and words in message


def test_missing_keys_and_unknown_keys():
    missing = {k: v for k, v in BASE.items() if k != "name"}
    assert "key 'name' is missing" in error_of(read_settings, Outer, Config.from_dict(missing, "x.toml"))
    assert "key 'inner.rate_hz' is missing" in error_of(lambda: outer(inner={}))
    message = error_of(lambda: outer(duraton_s=3))
    assert message.startswith("x.toml: unknown key 'duraton_s'") and "did you mean 'duration_s'?" in message
    # a key in the wrong table: its own name elsewhere is suggested
    assert "did you mean 'inner.rate_hz' or 'maybe.rate_hz'?" in error_of(lambda: outer(rate_hz=3))
    assert "'inner.mode'" in error_of(lambda: outer(inner={"rate_hz": 1, "mdoe": "a"}))
    # a dict's keys
    message = error_of(lambda: outer(weights={"z": 1.0}))
    assert "unknown key 'weights.z'" in message and "'weights.x'" in message
    # no close match: the table's keys are listed
    assert "keys of 'inner': inner.mode, inner.rate_hz, inner.rows" in error_of(
        lambda: outer(inner={"rate_hz": 1, "qqqqqq": 1}))


def test_rest_field_takes_the_other_sub_tables():
    s = read_settings(WithRest, Config.from_dict({"fixed": "f", "a": {"value": 1}, "b": {"value": 2}}, "r.toml"))
    assert s.named == {"a": Named(value=1), "b": Named(value=2)}
    assert "'a.value'" in error_of(read_settings, WithRest,
                                   Config.from_dict({"fixed": "f", "a": {"value": -1}}, "r.toml"))
    # a value where a table is expected: a misspelt fixed key
    assert "unknown key 'fixd'" in error_of(read_settings, WithRest, Config.from_dict({"fixed": "f", "fixd": "g"}, "r"))


def test_overrides_are_checked_and_named_as_typed():
    cfg = Config.from_dict(BASE, "x.toml")
    message = error_of(read_settings, Outer, cfg.with_overrides(["inner.rate_hx=3"]))
    assert "unknown key 'inner.rate_hx' (from --set inner.rate_hx=3)" in message
    assert "did you mean 'inner.rate_hz'?" in message
    # a misspelt table in an override: the key as typed, the right one suggested
    message = error_of(read_settings, Outer, cfg.with_overrides(["iner.rate_hz=3"]))
    assert "unknown key 'iner.rate_hz'" in message and "did you mean 'inner.rate_hz'" in message
    message = error_of(read_settings, Outer, cfg.with_overrides(["inner.rate_hz=-1"]))
    assert "key 'inner.rate_hz' must be > 0.0" in message and "(from --set inner.rate_hz=-1)" in message
    assert read_settings(Outer, cfg.with_overrides(["inner.rate_hz=3"])).inner.rate_hz == 3.0


def test_settings_keys_and_close_matches():
    keys = settings_keys(Outer)
    assert "inner" in keys and "inner.rows" in keys and "maybe.rate_hz" in keys and "weights" in keys
    assert close_matches("closed_loop.duraton_s", ["duration_s", "closed_loop.settle_s", "closed_loop.duration_s"]) \
        [0] == "closed_loop.duration_s"
    assert close_matches("ocp.n", ["ocp.N", "ocp.T_s"]) == ["ocp.N"]
    assert close_matches("zzz", ["duration_s"]) == []


def test_config_keeps_its_behaviour_and_records_overrides():
    cfg = Config.from_dict({"a": {"b": 1}}, "x.toml")
    assert cfg.overrides == ()
    over = cfg.with_overrides(["a.b=2", "a.c=3"])
    assert over.source == "x.toml (+ overrides)" and over.table("a").get("c") == 3 and over.table("a").number("b") == 2
    assert over.overrides == ("a.b=2", "a.c=3") and over.table("a").overrides == over.overrides
    assert cfg.table("a").with_overrides(["b=5"]).overrides == ("a.b=5",)
    with pytest.raises(ConfigError, match="not of the form KEY=VALUE"):
        cfg.with_overrides(["a.b"])


def test_load_settings_reads_the_file_then_the_overrides(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('duration_s = 2\nname = "n"\ngains = [1, 2, 3]\n[inner]\nrate_hz = 70\n')
    s, cfg = load_settings(Outer, path, ["steps=4"])
    assert s.steps == 4 and cfg.get("steps") == 4 and cfg.overrides == ("steps=4",)
    path.write_text('duration_s = 2\nname = "n"\ngains = [1, 2, 3]\nstep = 3\n[inner]\nrate_hz = 70\n')
    message = error_of(load_settings, Outer, path, ["steps=4"])
    assert message.startswith(f"{path}: unknown key 'step'") and "(+ overrides)" not in message


# -- the three scenario configs -----------------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(SETTINGS))
def test_each_scenario_config_loads(name):
    settings, cfg = scenario_settings(name)
    assert isinstance(settings, SETTINGS[name])
    assert cfg.source == str(scenario_config_path(name))
    # the B1 + Z1 MPCs on HPIPM's OCP API (AVX2 kernels, with its fallback), the ballbot on CasADi's plugin
    expected = "hpipm" if name == "ballbot" else "hpipm-ocp"
    assert settings.ocp.N >= 1 and settings.solver.string("qp_solver") == expected


def test_load_settings_values():
    s, _ = LoadScenarioSettings.load()
    assert s.default_task == "load_sin_w2" and s.training_tasks == ("load_constant", "load_sin_w2", "load_sin_w6")
    assert s.model.load_mass_kg == 1.0 and s.closed_loop.state_source == "ground_truth"
    assert s.closed_loop.height_reference[1] == (1.0, 0.15) and s.collect.duration_s == 8.0
    assert s.bounds.joint_limits is True and len(s.bounds.base_box_search) == 6
    assert s.sin_exp.nn_hidden == (50, 50) and len(s.sin_exp.training_ab) == 15
    assert s.training.multitask == {"context_size": 5}   # Eq. 3's D_t size (chosen on the training tasks)
    assert s.wbc.overrides[0] == "tasks.arm.weight=0.05"


def test_door_settings_values():
    s, _ = DoorScenarioSettings.load()
    assert s.default_task == "door_friction_2p5kg" and s.door.hinge_side == "left"
    assert s.plant.arm_home == {"joint2": 1.2, "joint3": -1.2}
    assert s.reference.points[-1] == (2.75, 0.45) and s.collect.points[0] == (0.0, 0.0)
    assert s.bounds.shared_slacks is True and s.cost.q_alpha == 400.0
    assert s.ground_truth.coulomb_smoothing_rad_s == 0.05 and s.ocp.integrator_steps == 1


def test_ballbot_settings_values_and_nested_tables():
    s, _ = BallbotScenarioSettings.load()
    assert s.ocp.name == "ballbot" and s.ocp.expand is False
    assert s.trajectories.test == "test_mix" and set(s.trajectories.training) < set(s.trajectories.named)
    assert s.trajectories.named["move_x"].targets[1] == (1.0, 0.55, 0.0, 1.05)
    assert s.learning.guard.enabled is False and s.learning.guard.smoothness == 0.05
    assert s.learning.sigma_q_per_model == {} and s.learning.sigma_q == 1e-5   # one sigma_q (the protocol)
    per_model, _ = BallbotScenarioSettings.load(["learning.sigma_q_per_model.multitask=1e-6"])
    assert per_model.learning.sigma_q_per_model == {"multitask": 1e-6}          # the named option
    assert s.learning.multitask == {"n_restarts": 1}
    assert s.run_trajectory == "test_mix" and len(s.closed_loop.q0) == 8


def _copy_with(tmp_path: Path, name: str, old: str, new: str) -> Path:
    text = scenario_config_path(name).read_text()
    assert len(re.findall(re.escape(old), text)) >= 1, old
    path = tmp_path / f"{name}.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_a_misspelt_key_in_a_file_names_the_file_and_suggests(tmp_path):
    path = _copy_with(tmp_path, "b1_z1_door", "settle_s = 0.1", "setle_s = 0.1")
    message = error_of(DoorScenarioSettings.load, [], path)
    assert message.startswith(f"{path}: unknown key 'closed_loop.setle_s'")
    assert "did you mean 'closed_loop.settle_s'?" in message
    path = _copy_with(tmp_path, "ballbot", "[learning.guard]", "[learning.gaurd]")
    assert "did you mean 'learning.guard'?" in error_of(BallbotScenarioSettings.load, [], path)


def test_a_missing_key_and_a_default(tmp_path):
    path = _copy_with(tmp_path, "b1_z1_load", "fall_height_tolerance_m = 0.05", "")
    assert "key 'closed_loop.fall_height_tolerance_m' is missing" in error_of(LoadScenarioSettings.load, [], path)
    path = _copy_with(tmp_path, "b1_z1_door", "innovation_gate_std = 0.0", "")
    assert DoorScenarioSettings.load([], path)[0].adaptation.innovation_gate_std == 0.0
    path = _copy_with(tmp_path, "ballbot", 'state_source = "ground_truth"', "")
    assert BallbotScenarioSettings.load([], path)[0].closed_loop.state_source == "ground_truth"


@pytest.mark.parametrize("name, typed, suggested", [
    ("b1_z1_door", "closed_loop.duraton_s", "duration_s"),       # the door's closed_loop has no duration_s
    ("b1_z1_load", "closed_loop.setle_s", "closed_loop.settle_s"),
    ("ballbot", "closed_loop.duraton_s", "closed_loop.duration_s"),
    ("ballbot", "learnig.sigma_q", "learning.sigma_q"),
])
def test_a_misspelt_override_is_an_error_with_suggestions(name, typed, suggested):
    message = error_of(SETTINGS[name].load, [f"{typed}=3"])
    assert f"{name}.toml (+ overrides): unknown key '{typed}' (from --set {typed}=3)" in message
    assert f"'{suggested}'" in message.split("did you mean", 1)[1]


@pytest.mark.parametrize("name, override, key", [
    ("b1_z1_door", "closed_loop.settle_s=-1", "closed_loop.settle_s"),
    ("b1_z1_door", 'closed_loop.state_source="sensors"', "closed_loop.state_source"),
    ("b1_z1_load", "ocp.N=0", "ocp.N"),
    ("b1_z1_load", "closed_loop.height_reference=[[0.0, 0.0, 1.0]]", "closed_loop.height_reference[0]"),
    ("b1_z1_door", "reference.points=[[1.0, 0.0], [0.5, 0.2]]", "reference.points"),
    ("ballbot", "cost.tilt=[1.0, -1.0]", "cost.tilt[1]"),
    ("ballbot", "learning.guard.smoothness=0.6", "learning.guard.smoothness"),
    ("ballbot", "closed_loop.q0=[0.0]", "closed_loop.q0"),
])
def test_a_wrong_value_names_the_key(name, override, key):
    message = error_of(SETTINGS[name].load, [override])
    assert f"key '{key}'" in message and "(from --set" in message


def test_cross_checks_name_the_keys():
    assert "training.singletask_task" in error_of(LoadScenarioSettings.load, ["training.singletask_task=x"])
    assert "sin_exp.nn_tasks" in error_of(LoadScenarioSettings.load, ["sin_exp.nn_tasks=16"])
    assert "bounds.alpha_min_rad" in error_of(DoorScenarioSettings.load, ["bounds.alpha_min_rad=2.0"])
    assert "bounds.reach_min_m" in error_of(LoadScenarioSettings.load, ["bounds.reach_min_m=[1.0, 0.0, 0.0]"])
    assert "closed_loop.trajectory" in error_of(BallbotScenarioSettings.load, ["closed_loop.trajectory=nowhere"])
    assert "['nowhere']" in error_of(BallbotScenarioSettings.load, ["trajectories.test=nowhere"])


def test_tables_read_by_libraries_are_checked_against_them():
    assert "did you mean 'solver.qp_solver'?" in error_of(LoadScenarioSettings.load, ["solver.qp_solvr=hpipm"])
    assert "did you mean 'solver.codegen.flags'?" in error_of(DoorScenarioSettings.load, ["solver.codegen.flag=[]"])
    assert "expected one of" in error_of(BallbotScenarioSettings.load, ["solver.qp_solver=nope"])
    message = error_of(DoorScenarioSettings.load, ['wbc.overrides=["tasks.arm.wieght=0.05"]'])
    assert "key 'wbc.overrides'" in message and "did you mean 'tasks.arm.weight'" in message
    assert "did you mean 'learning.multitask.n_restarts'?" in error_of(
        BallbotScenarioSettings.load, ["learning.multitask.n_restart=2"])
    assert "'training.multitask.n_restarts'" in error_of(LoadScenarioSettings.load, ["training.multitask.n_restart=2"])
    assert "'learning.sigma_q_per_model.multitask'" in error_of(
        BallbotScenarioSettings.load, ["learning.sigma_q_per_model.multitsk=1e-5"])
    assert "'plant.arm_home.joint2'" in error_of(DoorScenarioSettings.load, ["plant.arm_home.joint_2=1.0"])
    # what the library accepts goes through
    s, _ = LoadScenarioSettings.load(["training.multitask.n_restarts=1", "solver.codegen.codegen=false",
                                      'wbc.overrides=["self_collision.enabled=false"]', "solver.hpipm.tol=1e-6"])
    assert s.training.multitask == {"context_size": 5, "n_restarts": 1} and s.solver.table("hpipm").number("tol") == 1e-6


def test_the_overrides_the_scenarios_use_are_accepted():
    LoadScenarioSettings.load(["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]",
                               "closed_loop.lateral_reference=[[0.0, 0.0], [0.2, 0.08]]", "collect.duration_s=1.0",
                               "bounds.limits_l1=0.0", "bounds.limits_l2=1e-9", "training.nn_iter=100",
                               'closed_loop.state_source="estimator"', "ocp.N=3", "ocp.T_s=0.15"])
    DoorScenarioSettings.load(["reference.points=[[0.0, 0.0], [0.5, 0.2]]", "plant.arm_home.joint4=0.1"])
    s, _ = BallbotScenarioSettings.load(["closed_loop.state_source=sensors", "learning.sigma_r_mode=fixed",
                                         "learning.guard.enabled=false", "trajectories.duration_s=0.5",
                                         "closed_loop.trajectory=move_x", "ocp.expand=true"])
    assert s.run_trajectory == "move_x" and s.closed_loop.state_source == "sensors"
