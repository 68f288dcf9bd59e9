"""Short lockstep closed loops of the door scenario in MuJoCo."""

import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel, TaskData
from robot_stack.scenarios import CollectOptions, RunOptions, scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1_door.door_object import INPUT_NAMES, OUTPUT_NAMES, DoorObject

# Reference ramp: closed until 0.5 s, then 0.2 rad/s: 0.40 rad at 2.5 s.
SHORT_S = 2.5
DOOR = scenario("b1_z1_door")


def _nominal() -> Controller:
    return Controller("nominal", *nominal_model(INPUT_NAMES, OUTPUT_NAMES), adapt=False)


def _run(settings, task: str, controller: Controller, duration_s: float):
    return ManipulationLoop(settings, DoorObject, task, controller).run(duration_s)


@pytest.fixture(scope="module")
def short_nominal_run():
    settings = DOOR.settings()
    return settings, _run(settings, "door_free", _nominal(), SHORT_S)


def test_robot_pulls_the_door_open_without_falling(short_nominal_run):
    """2.5 s on the light door: the door follows the ramp to 0.40 rad within 0.03 rad."""
    settings, r = short_nominal_run
    s = DOOR.summarise(settings, r)
    assert not s["fell"]
    assert s["base_height_error_max"] < 0.01
    assert r.object_ref[-1, 0] == pytest.approx(0.40, abs=0.01)
    assert r.object_q_true[-1, 0] > 0.37                 # opened by more than 21 deg
    assert s["tracking_rmse"] < 0.03
    assert s["grasp_error_max"] < 1e-3                   # the gripper stays on the handle
    assert s["mpc_failures"] == 0 and s["wbc_fallback_ticks"] == 0


@pytest.fixture(scope="module")
def nominal_heavy_box_run():
    return _run(DOOR.settings(), "door_friction_5p35kg", _nominal(), 3.0)


def test_measured_error_sees_the_box_friction(nominal_heavy_box_run):
    """5.35 kg box: Coulomb torque 0.4 * 5.35 * 9.81 * 0.6 = 12.6 N m against the motion. The
    true door (box included) has I = 4.74 kg m^2, so while opening y ~ -12.6 / 4.74 = -2.7
    rad/s^2 (the arm's inertia and the WBC's force tracking blur it)."""
    r = nominal_heavy_box_run
    moving = r.object_v[:, 0] > 0.05
    assert moving.sum() > 50
    y_mean = float(np.mean(r.y[moving]))
    assert -4.0 < y_mean < -1.5


def test_kalman_adaptation_learns_the_friction_sign(nominal_heavy_box_run):
    """An offset model adapted online on the 5.35 kg box: the bias goes negative (friction
    opposes the opening) and the door ends closer to the reference than under nominal."""
    comp = ComponentModel(ConstantFeatures(2), prior_var=[4.0], noise_var=[1.0])
    model = ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="offset")
    r = _run(DOOR.settings(), "door_friction_5p35kg", Controller("offset", model, np.zeros(1), adapt=True), 3.0)
    assert r.k[-1][0] < -1.0
    r0 = nominal_heavy_box_run
    assert abs(r.object_ref[-1, 0] - r.object_q_true[-1, 0]) < abs(r0.object_ref[-1, 0] - r0.object_q_true[-1, 0])


@pytest.mark.slow
def test_collect_writes_loadable_task_data(tmp_path):
    files = DOOR.collect(CollectOptions(out_dir=str(tmp_path), tasks=["door_free"], quiet=True,
                                        overrides=["collect.duration_s=1.0"]))
    data = TaskData.load(files[0])
    assert data.input_names == INPUT_NAMES and data.n_samples > 50
    assert np.all(np.isfinite(data.y))


@pytest.mark.slow
def test_ground_truth_tracks_better_than_nominal_on_the_heaviest_box():
    settings = DOOR.settings()
    ground_truth = Controller("ground_truth", *DoorObject(settings).ground_truth_model("door_friction_7p11kg"),
                              adapt=False)
    out = {}
    for name, controller in {"nominal": _nominal(), "ground_truth": ground_truth}.items():
        out[name] = DOOR.summarise(settings, _run(settings, "door_friction_7p11kg", controller, 4.0))
        assert not out[name]["fell"]
    assert out["ground_truth"]["tracking_rmse"] < 0.6 * out["nominal"]["tracking_rmse"]


@pytest.mark.slow
def test_run_writes_plots_and_summary(tmp_path):
    s = DOOR.run(RunOptions(controller="ground_truth", duration_s=1.0, plots=str(tmp_path), quiet=True)).summary
    for key in ("tracking_rmse", "final_error", "closed_loop_cost", "fell", "final_angle_deg"):
        assert key in s
    assert len(s["plots"]) == 3
