"""b1_z1_door as runtime nodes (configs/launch/b1_z1_door.toml): the door's pieces in the load's
nodes give the single-process lockstep loop; the start posture is the plant's."""

import numpy as np
import pytest

from robot_stack.config import Config
from robot_stack.runtime.launch_config import load_launch_config
from robot_stack.scenarios import RunOptions
from robot_stack.scenarios.b1_z1_door import closed_loop as dcl
from robot_stack.scenarios.b1_z1_door.controllers import nominal_model
from robot_stack.scenarios.b1_z1_door.nodes import DoorMpcNode, DoorPlantNode
from robot_stack.scenarios.b1_z1_door.process_set import LAUNCH_PATH, run_process_set


def _params(node: str) -> Config:
    return Config.load(LAUNCH_PATH).table("nodes").table(node).table("params")


def test_launch_config_holds_the_issue_budgets_and_the_load_placement():
    door, load = load_launch_config(LAUNCH_PATH), load_launch_config(LAUNCH_PATH.parent / "b1_z1_load.toml")
    assert [n.name for n in door.nodes] == ["plant", "estimator", "mpc", "wbc"]
    mpc, wbc = door.node("mpc"), door.node("wbc")
    assert (mpc.rate_hz, mpc.min_rate_hz, mpc.compute_p99_ms) == (70.0, 69.0, 14.0)
    assert (wbc.rate_hz, wbc.min_rate_hz, wbc.compute_p99_ms) == (400.0, 398.0, 2.5)
    assert door.max_deadline_miss_fraction == 0.005
    for name in ("plant", "estimator", "mpc", "wbc"):
        a, b = door.node(name), load.node(name)
        assert (a.rate_hz, a.cpus, a.offset_s, a.priority, a.transport_priority, a.tick_grid_s) == \
            (b.rate_hz, b.cpus, b.offset_s, b.priority, b.transport_priority, b.tick_grid_s), name
        assert {p: (i.wait_s, i.wait_age_s) for p, i in a.inputs.items()} == \
            {p: (i.wait_s, i.wait_age_s) for p, i in b.inputs.items()}, name
    assert door.node("mpc").params["controller"] == "multitask"


def test_start_configuration_is_the_door_plant_start():
    plant = DoorPlantNode(_params("plant"), np.random.default_rng(0), 1000.0)
    out = plant.step(0.0, {})["sensors"]
    cfg = dcl.scenario_config([])
    np.testing.assert_allclose(dcl.start_configuration(cfg), out["q_pin"], atol=1e-12)
    assert out["object_q"].shape == (1,) and abs(out["object_q"][0]) < 0.01   # the door closed


def test_mpc_node_is_warm_before_its_first_tick():
    mpc = DoorMpcNode(Config.from_dict({"controller": "nominal", "task": "door_free"}), np.random.default_rng(0), 70.0)
    assert mpc.warm_up_plan.status == "ok" and mpc.warm_up_plan.sqp_iterations > 1


def test_lockstep_node_set_gives_the_single_process_loop(tmp_path):
    """The launch config in the runtime's in-process lockstep vs closed_loop.run_loop, 2 s of the
    opening ramp, nominal MPC. They differ by the node set's 400 Hz exchange (readings every
    2.5 ms, 2-3 ms of command delay) and the sensor noise draws: the true door angles agree to
    a fraction of a degree, and both open the door with the robot standing."""
    cfg = dcl.scenario_config([])
    model, k0 = nominal_model()
    a = dcl.run_loop(cfg, "door_friction_2p5kg", model, k0, False, 2.0)
    opts = RunOptions(controller="nominal", mode="lockstep", record=str(tmp_path / "run.rrd"), quiet=True)
    fields, b = run_process_set(cfg, opts, "door_friction_2p5kg", 2.0, lambda s: None)
    assert fields["exit_code"] == 0 and len(set(fields["pids"].values())) == 1   # one process
    assert abs(b.t.size - a.t.size) <= 1 and b.t[0] == 0.0
    d = np.degrees(np.interp(a.t, b.t, b.alpha_true) - a.alpha_true)
    assert np.sqrt(np.mean(d ** 2)) < 0.15 and np.abs(d).max() < 0.3      # deg (measured 0.04, 0.08)
    np.testing.assert_allclose(np.interp(a.t[5:], b.t, b.alpha_des), a.alpha_des[5:], atol=0.005)
    assert np.degrees(b.alpha_true[-1]) > 10.0                                 # the door opens
    assert np.abs(b.base_height - b.base_height0).max() < 0.005               # the robot stands
    # one posture-hold tick: the WBC's first (at 0.4 ms) comes before the MPC's first plan (0.9 ms)
    assert b.wbc_fallbacks <= 1 and all(s == "ok" for s in b.statuses)
    assert b.z.shape == (b.t.size, 2)                                          # z = (alpha, alpha_dot)


def test_demo_summary_names_the_tracking_and_the_verdict():
    from robot_stack.scenarios.b1_z1_door.demo import format_summary

    s = {"controller": "multitask", "task": "door_friction_2p5kg", "duration_s": 5.0,
         "pids": {"plant": 1, "estimator": 2, "mpc": 3, "wbc": 4}, "final_angle_deg": 25.7,
         "desired_final_angle_deg": 25.8, "tracking_rmse_deg": 0.21, "max_angle_deg": 25.9,
         "base_height_error_max": 0.002, "fell": False, "k_final": [0.5, -1.25],
         "rate_hz": {"mpc": 69.9}, "compute_ms_p99": {"mpc": 9.5}, "deadline_miss_fraction": {"mpc": 0.002},
         "budgets_met": False, "missed_checks": ["mpc: deadline_miss_fraction <= max (0.006 vs 0.005)"],
         "recording": "/tmp/x.rrd", "plots": ["a.png"]}
    text = format_summary(s)
    assert "4 processes" in text and "final 25.7 deg (desired 25.8)" in text and "RMSE 0.21 deg" in text
    assert "budgets met: False (mpc: deadline_miss_fraction" in text and "mpc 69.9 Hz" in text


def test_demo_command_offers_the_door_and_the_cartpole_sets():
    import argparse

    from robot_stack import demo_command

    p = argparse.ArgumentParser()
    demo_command.add_arguments(p)
    assert p.parse_args([]).process_set == "door"
    assert p.parse_args(["--process-set", "cartpole"]).process_set == "cartpole"
    with pytest.raises(SystemExit):
        p.parse_args(["--process-set", "ballbot"])


@pytest.mark.slow
def test_door_demo_runs_four_processes_and_reports(tmp_path, capsys):
    """The demo end to end, 2 s (needs the multi-task model: trained on first use). Nothing
    here depends on timing: a busy machine may miss a budget (exit code 1)."""
    from robot_stack.scenarios.b1_z1_door.demo import run_door_demo

    code = run_door_demo(2.0, str(tmp_path / "demo.rrd"))
    out = capsys.readouterr().out
    assert code in (0, 1) and (tmp_path / "demo.rrd").is_file()
    assert "door demo: multitask MPC" in out and "4 processes" in out and "budgets met:" in out
