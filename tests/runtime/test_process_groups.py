"""Nodes that share a `process` in the launch config run in one OS process (one Zenoh session,
one control thread per node): distributed lockstep still gives the in-process trajectory bit
for bit, and a real-time run ticks every node and stops cleanly."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.runtime.launch_config import load_launch_config
from tests.runtime.process_set import DEMO, LauncherProcess, inspect_json, pid_alive

# plant + controller share core 1, estimator + MPC core 0 (the demo's placement)
GROUPS = ['nodes.plant.process="core1"', 'nodes.controller.process="core1"',
          'nodes.estimator.process="core0"', 'nodes.mpc.process="core0"']


def test_process_groups_in_the_launch_config():
    spec = load_launch_config(DEMO, GROUPS)
    assert spec.processes() == {"core1": ["plant", "controller"], "core0": ["estimator", "mpc"]}
    assert load_launch_config(DEMO).processes() == {n: [n] for n in ("plant", "estimator", "mpc", "controller")}
    with pytest.raises(ConfigError, match="share process"):
        load_launch_config(DEMO, ['nodes.plant.process="all"', 'nodes.mpc.process="all"'])   # cpus [1] vs [0]
    # a node may join another node's own process (same cpus) ...
    assert load_launch_config(DEMO, ['nodes.controller.process="plant"']).processes()["plant"] == ["plant", "controller"]
    # ... but a process named after a node must hold that node
    with pytest.raises(ConfigError, match="another node's own process"):
        load_launch_config(DEMO, ['nodes.mpc.process="x"', 'nodes.estimator.process="x"',
                                  'nodes.controller.process="mpc"'])


def test_grouped_distributed_lockstep_equals_in_process_lockstep_bit_for_bit(tmp_path):
    from robot_stack.runtime.inspect_recording import read_recording
    from robot_stack.runtime.lockstep import run_lockstep

    duration = 0.25
    rrd = tmp_path / "dl.rrd"
    args = [str(DEMO), "--mode", "distributed-lockstep", "--duration", str(duration), "--record", str(rrd)]
    for s in GROUPS:
        args += ["--set", s]
    launcher = LauncherProcess(*args)
    try:
        ready = launcher.ready()
        assert launcher.finish(timeout=120) == 0, "\n".join(launcher.lines)
    finally:
        launcher.kill()
    pids = ready["pids"]
    assert len(set(pids.values())) == 2 and pids["plant"] == pids["controller"] and pids["estimator"] == pids["mpc"]
    reference = run_lockstep(load_launch_config(DEMO), duration)
    data = read_recording(rrd)
    for node, name in [("plant", "x"), ("plant", "theta"), ("estimator", "theta_hat"), ("controller", "force"),
                       ("mpc", "target")]:
        series = data.scalars[f"/nodes/{node}/scalars/{name}"]
        order = np.argsort(series["sim_time"], kind="stable")
        np.testing.assert_array_equal(series["sim_time"][order], reference.columns[node]["t_s"])
        assert series["value"][order].tobytes() == reference.columns[node][f"scalar/{name}"].tobytes(), (node, name)


def test_a_grouped_real_time_run_ticks_every_node_and_stops_cleanly(tmp_path):
    rrd = tmp_path / "rt.rrd"
    args = [str(DEMO), "--duration", "2", "--record", str(rrd)]
    for s in GROUPS:
        args += ["--set", s]
    launcher = LauncherProcess(*args)
    try:
        ready = launcher.ready()
        launcher.finish(timeout=60)
    finally:
        launcher.kill()
    assert len(set(ready["pids"].values())) == 2
    assert not any(pid_alive(p) for p in ready["pids"].values())
    stopped = launcher.wait_for("stopped: exit codes", 1)
    assert all(f"{n}=0" in stopped for n in ready["pids"])
    rc, report = inspect_json(rrd)
    nodes = {n["name"]: n for n in report["nodes"]}
    for name, node in nodes.items():   # every node ran on its own clock (rates are benchmark figures)
        assert node["ticks"] >= 0.5 * 2.0 * node["target_hz"], (name, node["ticks"])
    assert set(report["set_cpu"]["cores_by_process"]) == {"_launcher", "core0", "core1"}
