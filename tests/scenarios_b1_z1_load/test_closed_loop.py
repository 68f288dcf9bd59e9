"""Lockstep closed loops of b1_z1_load: the robot stays up and the load tracks its reference."""

import numpy as np
import pytest

from robot_stack.learning import TaskData
from robot_stack.scenarios import CollectOptions, RunOptions, scenario_module
from robot_stack.scenarios.b1_z1_load import collect, run, summarise
from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop, scenario_config
from robot_stack.scenarios.b1_z1_load.controllers import ground_truth_model, nominal_model

# a 10 cm step of the load at 0.3 s
STEP = ["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]"]


@pytest.fixture(scope="module")
def short_nominal_run():
    cfg = scenario_config(STEP)
    model, k0 = nominal_model()
    return cfg, run_loop(cfg, "load_sin_w2", model, k0, False, 1.5)


def test_robot_stays_up_and_load_moves_toward_the_reference(short_nominal_run):
    cfg, r = short_nominal_run
    s = summarise(cfg, r)
    assert not s["fell"]
    assert s["base_height_error_max"] < 0.01
    assert s["mpc_failures"] == 0 and s["wbc_fallback_ticks"] == 0
    z0, target = r.load_pos[0, 2], r.load_ref[-1, 2]
    assert target - z0 == pytest.approx(0.10, abs=1e-9)
    # at the end the load has covered most of the 10 cm step (the unmodelled 3 N
    # disturbance leaves a steady-state error of a few cm)
    assert r.load_pos[-1, 2] - z0 > 0.05
    assert abs(r.load_pos[-1, 2] - target) < abs(r.load_pos[0, 2] - target) / 2


def test_error_measurement_sees_the_disturbance_sign(short_nominal_run):
    """On load_sin_w2 near z = 0.8-0.9 m the true disturbance 3 sin(4 pi z) is negative."""
    _, r = short_nominal_run
    late = r.t > 1.0
    assert np.all(r.true_disturbance[late] < 0)
    assert np.mean(r.y[late]) < 0


def test_bad_controller_and_mode_are_clear_errors():
    with pytest.raises(ValueError, match="unknown controller 'mpc'.*nominal, ground_truth"):
        run(RunOptions(controller="mpc"))
    with pytest.raises(ValueError, match="lockstep, realtime"):
        run(RunOptions(controller="nominal", mode="warp"))


def test_registered_in_scenarios():
    mod = scenario_module("b1_z1_load")
    assert set(mod.CONTROLLERS) == {"nominal", "ground_truth", "offset", "singletask", "multitask", "nn"}
    assert mod.DEFAULT_TASK == "load_sin_w2"


def test_collect_writes_loadable_task_data(tmp_path):
    files = collect(CollectOptions(out_dir=str(tmp_path), tasks=["load_constant"], quiet=True,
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
    cfg = scenario_config()
    costs = {}
    for name, (model, k0) in {"nominal": nominal_model(), "ground_truth": ground_truth_model("load_sin_w2", 1.0)}.items():
        r = run_loop(cfg, "load_sin_w2", model, k0, False, 4.0)
        s = summarise(cfg, r)
        assert not s["fell"]
        costs[name] = s["tracking_cost"]
    assert costs["ground_truth"] < 0.8 * costs["nominal"]


@pytest.mark.slow
def test_run_writes_plots_and_summary(tmp_path):
    s = run(RunOptions(controller="ground_truth", duration_s=1.0, plots=str(tmp_path), quiet=True))
    for key in ("tracking_rmse", "final_error", "closed_loop_cost", "fell", "base_height_error_max"):
        assert key in s
    assert s["k_final"] == pytest.approx([3.0, 0.0])
    assert all((tmp_path / f).exists() for f in ("load_height.png", "k.png", "error.png"))


def test_estimated_robot_state_keeps_the_robot_up():
    cfg = scenario_config(STEP + ['closed_loop.state_source="estimator"'])
    model, k0 = nominal_model()
    s = summarise(cfg, run_loop(cfg, "load_sin_w2", model, k0, False, 1.0))
    assert not s["fell"] and s["base_height_error_max"] < 0.02
    assert s["mpc_failures"] == 0 and s["wbc_fallback_ticks"] == 0


def test_kalman_adaptation_moves_an_offset_toward_the_constant_disturbance():
    """load_constant pushes the 1 kg load with -1.6 N: an adapted offset K starts at 0 and goes negative."""
    cfg = scenario_config(STEP)
    model, k0 = nominal_model()   # one constant feature, prior N(0, 1)
    r = run_loop(cfg, "load_constant", model, k0, True, 3.0)
    assert r.k[0, 0] == 0.0
    assert -2.1 < r.k[-1, 0] < -1.2
    assert np.allclose(r.true_disturbance, -1.6)


def test_lateral_set_point_change():
    cfg = scenario_config(["closed_loop.height_reference=[[0.0, 0.0]]",
                           "closed_loop.lateral_reference=[[0.0, 0.0], [0.2, 0.08]]"])
    model, k0 = ground_truth_model("load_sin_w2", 1.0)
    r = run_loop(cfg, "load_sin_w2", model, k0, False, 1.5)
    s = summarise(cfg, r)
    assert not s["fell"]
    dy = r.load_pos[-1, 1] - r.load_pos[0, 1]
    assert dy == pytest.approx(0.08, abs=0.01)
    assert abs(r.load_pos[-1, 2] - r.load_ref[-1, 2]) < 0.02   # height held meanwhile
