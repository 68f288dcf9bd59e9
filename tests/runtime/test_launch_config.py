"""Launch configs: the demo validates; each kind of mistake is a ConfigError naming the key,
raised before any process starts."""

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.runtime.launch_config import LaunchSpec, load_launch_config, parse_launch_config

DEMO = repo_configs_dir() / "launch" / "demo.toml"
ROOT = Path(__file__).resolve().parents[2]


def _demo_dict() -> dict:
    with DEMO.open("rb") as f:
        return tomllib.load(f)


def _parse(data: dict) -> LaunchSpec:
    return parse_launch_config(Config.from_dict(data, source="test.toml"))


def test_demo_config_loads_and_round_trips():
    spec = load_launch_config(DEMO)
    assert [n.name for n in spec.nodes] == ["plant", "estimator", "mpc", "controller"]
    ctrl = spec.node("controller")
    assert ctrl.rate_hz == 400.0 and ctrl.period_ns == 2_500_000
    assert ctrl.inputs["plan"].topic == "cartpole/plan"
    assert spec.node("mpc").rate_hz == 70.0
    assert len({n.seed for n in spec.nodes}) == 4
    assert LaunchSpec.from_dict(spec.to_dict()) == spec
    assert spec.data_plane == "plain"
    stored = spec.to_dict()
    del stored["data_plane"]  # a spec recorded before the key existed ran Zenoh's default publishers
    assert LaunchSpec.from_dict(stored).data_plane == "plain"
    del stored["lowlatency"]  # likewise for the low-latency transport: off
    assert LaunchSpec.from_dict(stored).lowlatency is False


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["nodes"]["mpc"].__setitem__("class", "robot_stack.nope:Planner"), r"nodes\.mpc\.class.*cannot import"),
    (lambda d: d["nodes"]["mpc"].__setitem__("class", "robot_stack.runtime.node:NoSuchClass"), "no class"),
    (lambda d: d["nodes"]["mpc"].pop("rate_hz"), r"nodes\.mpc\.rate_hz' is missing"),
    (lambda d: d["nodes"]["mpc"].__setitem__("rate_hz", 0), r"nodes\.mpc\.rate_hz' must be > 0"),
    (lambda d: d["nodes"]["controller"]["inputs"]["plan"].__setitem__("topic", "cartpole/nobody"),
     "'cartpole/nobody' has no publisher"),
    (lambda d: d["nodes"]["controller"]["inputs"].pop("plan"), r"nodes\.controller\.inputs\.plan' is missing"),
    (lambda d: d["nodes"]["controller"]["inputs"].__setitem__("extra", {"topic": "cartpole/plan", "max_age_s": 1.0}),
     "no input port 'extra'"),
    (lambda d: d["nodes"]["controller"]["outputs"].__setitem__("force", "cartpole/measurement"),
     "published by both"),
    (lambda d: d["nodes"]["controller"]["inputs"]["plan"].__setitem__("topic", "cartpole/measurement"),
     "sends cartpole/measurement/v1 but 'controller.plan' reads cartpole/plan/v1"),
    (lambda d: d["nodes"]["plant"].__setitem__("cpus", [99]), "not a CPU"),
    (lambda d: d["nodes"]["plant"].__setitem__("offset_s", 0.5), "offset_s' must be < the period"),
    (lambda d: d["health"].__setitem__("heartbeat_timeout_s", 0.012), "heartbeat_timeout_s"),
    (lambda d: d["launch"].__setitem__("mode", "fast"), "expected one of"),
    (lambda d: d.pop("timing"), "'timing' is missing"),
    (lambda d: d["transport"].__setitem__("data_plane", "fast"), r"transport\.data_plane.*expected one of"),
    (lambda d: d["transport"].update(lowlatency=True, data_plane="express"), r"transport\.lowlatency.*no QoS"),
    (lambda d: d["transport"].update(lowlatency=True,
                                     zenoh_config=str(repo_configs_dir() / "launch" / "zenoh_router_client.json5")),
     r"transport\.lowlatency.*Zenoh config file"),
    (lambda d: d["transport"].__setitem__("lowlatency", "yes"), r"transport\.lowlatency"),
    (lambda d: d["nodes"]["plant"]["inputs"]["force"].pop("record_arrival"),
     r"arrival_latency_p99_ms\.cartpole/force.*record_arrival = true"),
    (lambda d: d["nodes"]["plant"]["inputs"]["force"].__setitem__("record_arrival", "yes"), "record_arrival"),
])
def test_config_mistakes_name_the_key(edit, match):
    data = _demo_dict()
    edit(data)
    with pytest.raises(ConfigError, match=match):
        _parse(data)


def test_launch_verb_rejects_a_bad_config_before_starting_anything(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(DEMO.read_text().replace('rate_hz = 70.0', 'rate_hz = 0.0'))
    proc = subprocess.run([sys.executable, "-m", "robot_stack.runtime.launch_command", str(bad), "--duration", "1"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "nodes.mpc.rate_hz" in proc.stderr
    assert "processes" not in proc.stdout  # the launcher never announced any process


def test_bad_node_params_fail_in_preflight_before_any_process(tmp_path):
    from robot_stack.runtime.launcher import preflight

    data = _demo_dict()
    data["nodes"]["controller"]["params"].pop("w_force")
    spec = _parse(data)
    with pytest.raises(ConfigError, match="w_force"):
        preflight(spec)


def test_a_node_constructor_error_is_reported_as_a_config_error():
    from robot_stack.runtime.launcher import preflight

    data = _demo_dict()
    data["nodes"]["plant"]["params"]["model"] = "no_such_model.toml"
    with pytest.raises(ConfigError, match="no_such_model.toml"):
        preflight(_parse(data))
    data = _demo_dict()
    data["nodes"]["estimator"]["params"]["process_noise_std"] = [1.0, 1.0]
    with pytest.raises(ConfigError, match="process_noise_std"):
        preflight(_parse(data))


def test_inspect_and_launch_reject_unreadable_paths(tmp_path):
    garbage = tmp_path / "garbage.rrd"
    garbage.write_text("not a recording")
    for args in (["robot_stack.runtime.inspect_command", str(garbage)],
                 ["robot_stack.runtime.inspect_command", str(tmp_path / "missing.rrd")],
                 ["robot_stack.runtime.launch_command", str(DEMO), "--record", str(tmp_path / "no" / "dir.rrd")]):
        proc = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith("robot-stack ") and "Traceback" not in proc.stderr
