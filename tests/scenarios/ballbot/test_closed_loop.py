"""The ballbot in lockstep on the MuJoCo plant: balance, end-effector tracking, data, errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.learning import TaskData
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.scenarios import CollectOptions, RunOptions, scenario
from robot_stack.scenarios.ballbot.closed_loop import run_lockstep
from robot_stack.scenarios.ballbot.collection import collect_task, ee_function
from robot_stack.scenarios.ballbot.controllers import make_controller
from robot_stack.scenarios.ballbot.ocp import ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.scenario import SCENARIO
from robot_stack.scenarios.ballbot.trajectories import TargetTrajectory, load_trajectory, trajectory_names
from sim_bridge.plant import Plant

RADIUS = BallbotParameters.from_config().ball_radius


def test_nominal_mpc_balances_and_reaches_a_target(tmp_path):
    settings = SCENARIO.settings()
    controller, nominal = make_controller(settings, "nominal", "ballbot_nominal", tmp_path)
    ee = ee_function(nominal)
    start = ee(np.array(settings.closed_loop.q0))
    target = start + np.array([0.15, 0.1, -0.05])
    traj = TargetTrajectory("step", [[0.0, *target]])
    logs = run_lockstep(settings, controller, Plant("ballbot_nominal"), traj, 3.0, nominal, RADIUS, ee)
    err = np.linalg.norm(logs["ee"] - logs["target"], axis=1)
    assert not logs["fell"]
    assert np.max(logs["tilt_deg"]) < 10.0
    assert err[0] > 0.15
    assert err[-1] < 0.02  # from 19 cm to below 2 cm in 3 s
    assert all(s == "ok" for s in logs["status"])
    # the plant saw torques at 400 Hz: the command changes every 2.5 ms, not only every MPC tick
    changes = np.flatnonzero(np.any(np.diff(logs["u_plant"], axis=0) != 0, axis=1))
    assert len(changes) > 2 * len(logs["t"])


def test_error_samples_are_small_on_the_nominal_plant_and_large_on_the_perturbed(tmp_path):
    """y = measured - nominal acceleration: ~0 when the plant is the model, clearly not when perturbed."""
    settings = SCENARIO.settings(["trajectories.duration_s=1.0"])
    clean = collect_task(settings, "move_x", "ballbot_nominal")
    pert = collect_task(settings, "move_x", "ballbot_perturbed")
    assert clean.z.shape[1] == 13 and clean.y.shape[1] == 8
    clean_mean = np.abs(clean.y.mean(axis=0))
    pert_mean = np.abs(pert.y.mean(axis=0))
    j3 = ERROR_OUTPUTS.index("a_arm_joint3")
    assert clean_mean[j3] < 0.05 * pert_mean[j3]
    assert np.max(clean_mean) < 0.1  # m/s^2, rad/s^2: MuJoCo's soft contact vs exact rolling


def test_collect_writes_loadable_task_files(tmp_path):
    files = scenario("ballbot").collect(CollectOptions(out_dir=str(tmp_path), tasks=["move_y"], quiet=True,
                                                       overrides=["trajectories.duration_s=0.5"]))
    assert [p.endswith("move_y.npz") for p in files] == [True]
    data = TaskData.load(files[0])
    assert data.name == "move_y"
    assert data.input_names == ERROR_INPUTS and data.output_names == ERROR_OUTPUTS
    assert data.z.shape[1] == 13 and data.y.shape[1] == 8
    assert data.n_samples >= 30  # 70 Hz over 0.5 s, minus the first window
    assert np.all(np.diff(data.t) > 0)


def test_unknown_trajectory_in_collect_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="unknown ballbot trajectories"):
        scenario("ballbot").collect(CollectOptions(out_dir=str(tmp_path), tasks=["nope"], quiet=True))


def test_bad_controller_name_gives_a_clear_error():
    with pytest.raises(ValueError, match="unknown controller 'pid'.*nominal"):
        scenario("ballbot").run(RunOptions(controller="pid", quiet=True))
    cli = subprocess.run([sys.executable, "-m", "robot_stack", "run", "ballbot", "--controller", "pid"],
                         capture_output=True, text=True, timeout=120)
    assert cli.returncode == 2
    assert "unknown controller 'pid'" in cli.stderr


def test_trajectories_are_the_settings_tables():
    settings = SCENARIO.settings()
    names = trajectory_names(settings.trajectories)
    assert names == (list(settings.trajectories.training), settings.trajectories.test)
    rows = settings.trajectories.named["move_x"].targets
    traj = load_trajectory(settings.trajectories, "move_x")
    np.testing.assert_array_equal(traj.at([rows[0][0], rows[-1][0] + 1.0]), [rows[0][1:], rows[-1][1:]])
    with pytest.raises(ConfigError, match="no trajectory 'nope'.*move_x"):
        load_trajectory(settings.trajectories, "nope")


def test_bad_trajectory_rows_are_rejected():
    with pytest.raises(ValueError, match="increasing"):
        TargetTrajectory("t", [[1.0, 0, 0, 1], [0.5, 0, 0, 1]])
    with pytest.raises(ValueError, match="rows"):
        TargetTrajectory("t", [[0.0, 0, 0]])


@pytest.mark.slow
def test_ground_truth_beats_nominal_on_the_perturbed_plant():
    sc = scenario("ballbot")
    nominal = sc.run(RunOptions(controller="nominal", quiet=True)).summary
    truth = sc.run(RunOptions(controller="ground_truth", quiet=True)).summary
    assert not nominal["fell"] and not truth["fell"]
    assert truth["final_ee_error"] < 0.5 * nominal["final_ee_error"]
    assert truth["tracking_rmse"] < nominal["tracking_rmse"]


def test_state_from_sensors_matches_ground_truth_within_noise():
    from robot_stack.scenarios.ballbot.closed_loop import state_from_sensors

    plant = Plant("ballbot_nominal", seed=4)
    q0 = np.array([0.1, -0.2, 0.3, 0.05, -0.04, 0.2, 0.3, -0.4])
    v0 = np.array([0.2, -0.1, 0.3, 0.2, -0.3, 0.1, 0.2, -0.2])
    plant.reset(q=q0, v=v0)
    out = plant.step(0.0)
    q, v = state_from_sensors(out["sensors"])
    gt = out["ground_truth"]
    np.testing.assert_allclose(q, gt["q_pin"], atol=0.01)   # noise 0.002 rad, 1 mm
    np.testing.assert_allclose(v, gt["v_pin"], atol=0.06)   # noise 0.01 rad/s, m/s
    np.testing.assert_allclose(gt["q_pin"], q0, atol=1e-9)


@pytest.mark.slow
def test_realtime_run_balances(tmp_path):
    """Three processes on the wall clock (bounded: 3 s plus start-up), judged from the recording."""
    s = scenario("ballbot").run(RunOptions(controller="nominal", mode="realtime", duration_s=3.0,
                                           record=str(tmp_path / "run.rrd"), quiet=True)).summary
    assert s["exit_code"] == 0
    assert not s["fell"] and s["max_tilt_deg"] < 10.0
    assert s["final_ee_error"] < 0.1
