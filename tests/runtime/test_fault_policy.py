"""The per-node fault policy of a launch config (`on_failure`, `restart`): parsing, validation,
the B1 + Z1 configs' defaults, and bounded real-time runs of the runtime's fault nodes in which
the launcher restarts a node that raised or hung."""

from __future__ import annotations

import os

import pytest

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.launch_config import LaunchSpec, load_launch_config, parse_launch_config

from .launch_tables import BASE
from .process_set import ROOT, LauncherProcess, pid_alive

SOURCE = {"class": "robot_stack.runtime.fault_nodes:TickSource", "rate_hz": 100.0, "outputs": {"count": "count"}}
SINK = {"class": "robot_stack.runtime.fault_nodes:RaiseAfter", "rate_hz": 100.0,
        "inputs": {"count": {"topic": "count", "max_age_s": 0.05}}, "params": {"ticks": 10}}


def _spec(health: dict | None = None, source: dict | None = None, sink: dict | None = None) -> LaunchSpec:
    data = {**BASE, "health": {**BASE["health"], **(health or {})},
            "nodes": {"source": {**SOURCE, **(source or {})}, "sink": {**SINK, **(sink or {})}}}
    return parse_launch_config(Config.from_dict(data, source="fault.toml"))


def test_on_failure_defaults_to_the_health_table_and_a_node_overrides_it():
    spec = _spec()
    assert [n.on_failure for n in spec.nodes] == ["stop", "stop"]
    assert [(n.restart_max, n.restart_backoff_s) for n in spec.nodes] == [(0, 0.5), (0, 0.5)]
    spec = _spec(health={"on_failure": "continue"}, source={"on_failure": "stop"},
                 sink={"restart": {"max": 3, "backoff_s": 0.0}})
    assert spec.on_failure == "continue"
    assert spec.node("source").on_failure == "stop" and spec.node("sink").on_failure == "continue"
    assert (spec.node("sink").restart_max, spec.node("sink").restart_backoff_s) == (3, 0.0)
    assert (spec.node("sink").restart_max, spec.node("source").restart_max) == (3, 0)
    # stored in recordings and sent to the node processes: the dict round trip keeps it
    back = LaunchSpec.from_dict(spec.to_dict())
    assert back == spec
    old = spec.to_dict()
    for n in old["nodes"]:   # a spec stored before the keys existed
        for key in ("on_failure", "restart_max", "restart_backoff_s"):
            del n[key]
    assert LaunchSpec.from_dict(old).node("sink").restart_max == 0


@pytest.mark.parametrize("sink, key", [
    ({"on_failure": "restart"}, "nodes.sink.on_failure"),
    ({"on_failure": 1}, "nodes.sink.on_failure"),
    ({"restart": {"max": -1}}, "nodes.sink.restart.max"),
    ({"restart": {"max": 1.5}}, "nodes.sink.restart.max"),
    ({"restart": {"backoff_s": -0.1}}, "nodes.sink.restart.backoff_s"),
    ({"restart": {"maximum": 2}}, "maximum"),
    ({"restart": 2}, "nodes.sink.restart"),
])
def test_bad_fault_policies_are_config_errors_naming_the_file_and_key(sink, key):
    with pytest.raises(ConfigError) as err:
        _spec(sink=sink)
    assert "fault.toml" in str(err.value) and key in str(err.value)


def test_nodes_sharing_a_process_need_the_same_restart_table():
    with pytest.raises(ConfigError, match=r"nodes.sink.restart.*share process"):
        _spec(source={"process": "both"}, sink={"process": "both", "restart": {"max": 1}})
    spec = _spec(source={"process": "both", "restart": {"max": 1}}, sink={"process": "both", "restart": {"max": 1}})
    assert spec.processes() == {"both": ["source", "sink"]}


@pytest.mark.parametrize("name", ["b1_z1_door", "b1_z1_load"])
def test_the_b1_z1_sets_stop_when_the_plant_fails_and_continue_without_the_others(name):
    spec = load_launch_config(os.path.join(ROOT, "configs", "launch", f"{name}.toml"))
    assert {n.name: n.on_failure for n in spec.nodes} == {"plant": "stop", "estimator": "continue",
                                                          "mpc": "continue", "wbc": "continue"}
    assert all(n.restart_max == 0 for n in spec.nodes)


FAULT_SET = """
[launch]
name = "restart"
duration_s = {duration}
[health]
heartbeat_period_s = 0.01
heartbeat_timeout_s = 0.06
startup_timeout_s = 30.0
stop_timeout_s = 2.0
on_failure = "stop"
[timing]
spin_s = 0.0
realtime_policy = "fifo"
realtime_priority = 50
telemetry_period_s = 0.1
[budgets]
max_deadline_miss_fraction = 0.005
[nodes.source]
class = "robot_stack.runtime.fault_nodes:TickSource"
rate_hz = 100.0
outputs.count = "count"
[nodes.sink]
class = "robot_stack.runtime.fault_nodes:{fault}"
rate_hz = 100.0
offset_s = 0.001
on_failure = "{on_failure}"
restart = {{ max = 2, backoff_s = 0.2 }}
inputs.count = {{ topic = "count", max_age_s = 0.05 }}
params = {{ ticks = 40 }}
"""


def _run(tmp_path, fault: str, on_failure: str, duration: float = 6.0) -> tuple[int, list[str], dict]:
    cfg = tmp_path / "restart.toml"
    cfg.write_text(FAULT_SET.format(duration=duration, fault=fault, on_failure=on_failure))
    launcher = LauncherProcess(str(cfg), "--record", str(tmp_path / "restart.rrd"))
    try:
        ready = launcher.ready()
        code = launcher.finish(timeout=60)
    finally:
        launcher.kill()
    assert not any(pid_alive(p) for p in ready["pids"].values())
    return code, launcher.lines, ready


@pytest.mark.parametrize("fault", ["RaiseAfter", "HangAfter"])
def test_a_failed_node_is_restarted_at_most_max_times_then_its_on_failure_applies(tmp_path, fault):
    """The sink fails 0.4 s after each start (it raises, or hangs and is killed on its
    heartbeat): started again twice, 0.2 s after each failure, it rejoins the running set;
    its third failure is final and, with on_failure = continue, the source runs to the end."""
    code, lines, ready = _run(tmp_path, fault, "continue")
    text = "\n".join(lines)
    failed = [line for line in lines if line.startswith("[launch] ERROR: node sink") and "failed:" in line]
    assert len(failed) == 3, text
    assert "restart 1 of 2" in failed[0] and "restart 2 of 2" in failed[1], text
    assert "the others continue on their fallbacks" in failed[2] and "restarting" not in failed[2], text
    assert ("no heartbeat" if fault == "HangAfter" else "process died") in failed[0] + failed[1], text
    started = [line for line in lines if "process sink (sink) started again: pid" in line]
    assert len(started) == 2 and len([line for line in lines if "rejoined the set" in line]) == 2, text
    pids = {int(line.split("pid ")[1].split()[0]) for line in started}
    assert ready["pids"]["sink"] not in pids and len(pids) == 2
    stopped = next(line for line in lines if "stopped: exit codes" in line)
    assert "source=0" in stopped, text          # the source ran to the end of the duration
    assert code == 1                             # the exit code still reports the failures
    from robot_stack.runtime.inspect_recording import read_recording

    data = read_recording(tmp_path / "restart.rrd", keep=lambda e: e.startswith("/nodes/sink/timing"))
    t = data.scalars["/nodes/sink/timing/compute_ms"]["sim_time"]
    # three lives of 40 ticks (a raised tick has no row), each starting past the previous one's end;
    # a hung life loses the rows not yet shipped when it is killed (at most telemetry_period_s: 10)
    lost = 0 if fault == "RaiseAfter" else 11
    assert 3 * (40 - lost) <= t.size <= 3 * 40, t.size
    gaps = sorted(t[1:] - t[:-1])
    assert gaps[-2] >= 0.2 and gaps[0] > 0 and gaps[-3] < 0.015   # two restart gaps; 10 ms ticks otherwise


def test_with_on_failure_stop_the_set_stops_once_the_restarts_are_used_up(tmp_path):
    code, lines, ready = _run(tmp_path, "RaiseAfter", "stop", duration=20.0)
    text = "\n".join(lines)
    failed = [line for line in lines if line.startswith("[launch] ERROR: node sink") and "failed:" in line]
    assert len(failed) == 3 and "stopping the set" in failed[2], text
    assert code == 1
    t0 = next(i for i, line in enumerate(lines) if "READY" in line)
    assert len([line for line in lines[t0:] if "rejoined the set" in line]) == 2


def test_a_runner_forgets_the_messages_of_a_failed_nodes_topics_until_a_new_one_arrives():
    """ctl/failed: the launcher names a failed node's topics; a real-time loop hands them to its
    runner, whose next tick has no such input (the node's fallback) instead of the last message
    until it is max_age_s old."""
    import numpy as np

    from robot_stack.runtime.fault_nodes import COUNT
    from robot_stack.runtime.messages import encode
    from robot_stack.runtime.node_runner import NodeRunner

    spec = _spec()
    seen = []

    class Sink:
        INPUTS = {"count": COUNT}
        OUTPUTS: dict = {}

        def step(self, t, inputs):
            seen.append(sorted(inputs))
            return {}

    runner = NodeRunner(spec.node("sink"), Sink(), 16)
    runner.offer("count", encode(COUNT, 0, 0.0, 0.0, {"n": np.array([1.0])}))
    runner.tick(0.01, 0.01, 0.01)
    runner.forget(["other/topic"])
    runner.tick(0.02, 0.02, 0.02)
    runner.forget(["count"])
    runner.tick(0.03, 0.03, 0.03)                      # still within max_age_s = 0.05 of its stamp
    runner.offer("count", encode(COUNT, 0, 0.03, 0.03, {"n": np.array([1.0])}))   # a restarted publisher
    runner.tick(0.04, 0.04, 0.04)
    assert seen == [["count"], ["count"], [], ["count"]]
