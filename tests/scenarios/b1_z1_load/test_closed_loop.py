"""Lockstep closed loops of b1_z1_load: the robot stays up and the load tracks its reference."""

import numpy as np
import pytest

from robot_stack.learning import TaskData
from robot_stack.scenarios import CollectOptions, RunOptions, scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1_load.load_object import INPUT_NAMES, OUTPUT_NAMES, LoadObject, ground_truth_model

# a 10 cm step of the load at 0.3 s
STEP = ["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]"]
LOAD = scenario("b1_z1_load")


def _nominal(adapt: bool = False) -> Controller:
    return Controller("nominal", *nominal_model(INPUT_NAMES, OUTPUT_NAMES), adapt=adapt)


def _run(settings, task: str, controller: Controller, duration_s: float):
    return ManipulationLoop(settings, LoadObject, task, controller).run(duration_s)


@pytest.fixture(scope="module")
def short_nominal_run():
    settings = LOAD.settings(STEP)
    return settings, _run(settings, "load_sin_w2", _nominal(), 1.5)


def test_robot_stays_up_and_load_moves_toward_the_reference(short_nominal_run):
    settings, r = short_nominal_run
    s = LOAD.summarise(settings, r)
    assert not s["fell"]
    assert s["base_height_error_max"] < 0.01
    assert s["mpc_failures"] == 0 and s["wbc_fallback_ticks"] == 0
    z0, target = r.object_q[0, 2], r.object_ref[-1, 2]
    assert target - z0 == pytest.approx(0.10, abs=1e-9)
    # at the end the load has covered most of the 10 cm step (the unmodelled 3 N
    # disturbance leaves a steady-state error of a few cm)
    assert r.object_q[-1, 2] - z0 > 0.05
    assert abs(r.object_q[-1, 2] - target) < abs(r.object_q[0, 2] - target) / 2


def test_error_measurement_sees_the_disturbance_sign(short_nominal_run):
    """On load_sin_w2 near z = 0.8-0.9 m the true disturbance 3 sin(4 pi z) is negative."""
    _, r = short_nominal_run
    late = r.t_s > 1.0
    assert np.all(r.disturbance[late] < 0)
    assert np.mean(r.y[late]) < 0


def test_collect_writes_loadable_task_data(tmp_path):
    files = LOAD.collect(CollectOptions(out_dir=str(tmp_path), tasks=["load_constant"], quiet=True,
                                        overrides=["collect.duration_s=1.0"]))
    assert files == [str(tmp_path / "load_constant.npz")]
    data = TaskData.load(files[0])
    assert data.name == "load_constant"
    assert data.input_names == ["load_z"] and data.output_names == ["load_acc_z"]
    # 70 Hz over 1 s, without the filter's settling time (0.1 s)
    assert data.n_samples == 64 and data.t.min() >= 0.1
    assert np.all(np.isfinite(data.y)) and data.z.shape == (64, 1)
    assert 0.6 < float(np.median(data.z)) < 1.0      # load heights (m)


@pytest.mark.slow
def test_ground_truth_tracks_better_than_nominal_on_a_sinusoid():
    settings = LOAD.settings()
    costs = {}
    controllers = {"nominal": _nominal(),
                   "ground_truth": Controller("ground_truth", *ground_truth_model("load_sin_w2", 1.0), adapt=False)}
    for name, controller in controllers.items():
        s = LOAD.summarise(settings, _run(settings, "load_sin_w2", controller, 4.0))
        assert not s["fell"]
        costs[name] = s["tracking_cost"]
    assert costs["ground_truth"] < 0.8 * costs["nominal"]


@pytest.mark.slow
def test_run_writes_plots_and_summary(tmp_path):
    s = LOAD.run(RunOptions(controller="ground_truth", duration_s=1.0, plots=str(tmp_path), quiet=True)).summary
    for key in ("tracking_rmse", "final_error", "closed_loop_cost", "fell", "base_height_error_max"):
        assert key in s
    assert s["k_final"] == pytest.approx([3.0, 0.0])
    assert all((tmp_path / f).exists() for f in ("load_height.png", "k.png", "error.png"))


def test_estimated_robot_state_keeps_the_robot_up():
    settings = LOAD.settings(STEP + ['closed_loop.state_source="estimator"'])
    s = LOAD.summarise(settings, _run(settings, "load_sin_w2", _nominal(), 1.0))
    assert not s["fell"] and s["base_height_error_max"] < 0.02
    assert s["mpc_failures"] == 0 and s["wbc_fallback_ticks"] == 0


def test_kalman_adaptation_moves_an_offset_toward_the_constant_disturbance():
    """load_constant pushes the 1 kg load with -1.6 N: an adapted offset K starts at 0 and goes negative."""
    settings = LOAD.settings(STEP + ['adaptation.sigma_r_mode="fixed"', "adaptation.sigma_r=2.0"])
    r = _run(settings, "load_constant", _nominal(adapt=True), 3.0)   # one constant feature, prior N(0, 1)
    assert r.k[0, 0] == 0.0
    assert -2.1 < r.k[-1, 0] < -1.2
    assert np.allclose(r.disturbance, -1.6)


def test_lateral_set_point_change():
    settings = LOAD.settings(["closed_loop.height_reference=[[0.0, 0.0]]",
                              "closed_loop.lateral_reference=[[0.0, 0.0], [0.2, 0.08]]"])
    controller = Controller("ground_truth", *ground_truth_model("load_sin_w2", 1.0), adapt=False)
    r = _run(settings, "load_sin_w2", controller, 1.5)
    s = LOAD.summarise(settings, r)
    assert not s["fell"]
    dy = r.object_q[-1, 1] - r.object_q[0, 1]
    assert dy == pytest.approx(0.08, abs=0.01)
    assert abs(r.object_q[-1, 2] - r.object_ref[-1, 2]) < 0.02   # height held meanwhile
