"""The guard bounding every learned model's prediction to its training range (prediction_guard.py)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ErrorModel, TaskData, TrigFeatures
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import robot
from robot_stack.scenarios.ballbot.controllers import guarded
from robot_stack.scenarios.ballbot.ocp import ERROR_INPUTS, ERROR_OUTPUTS, STATE_NAMES, ballbot_ocp
from robot_stack.scenarios.ballbot.prediction_guard import BoundedErrorModel, prediction_bounds, soft_clip
from robot_stack.scenarios.ballbot.scenario import SCENARIO
from robot_stack.scenarios.ballbot.training import y_range

RADIUS = BallbotParameters.from_config().ball_radius


def _trig_model(seed=0, amplitude=1.0):
    rng = np.random.default_rng(seed)
    comps = [ComponentModel(TrigFeatures(rng.uniform(0, 3, (3, 13))), prior_var=np.full(6, amplitude**2),
                            noise_var=[0.1], prior_mean=rng.normal(0, amplitude, 6)) for _ in range(8)]
    return ErrorModel(comps, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS, task_names=["a"], method="test")


def test_soft_clip_is_the_identity_inside_and_saturates_outside():
    low, high = np.array([-1.0, 10.0]), np.array([1.0, 18.0])
    s = 0.05 * (high - low)
    inside = np.array([[0.3, 14.0], [-0.6, 11.5]])
    d = np.minimum(inside - low, high - inside)  # distance to the nearer bound
    dev = np.abs(soft_clip(inside, low, high, s) - inside)
    assert np.all(dev <= s * np.exp(-d / s) + 1e-15)  # exponentially close to the identity inside
    assert np.all(dev < 1e-2)
    far = np.array([[1e6, -1e6], [-1e6, 1e6]])
    out = soft_clip(far, low, high, s)
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, [[high[0], low[1]], [low[0], high[1]]], atol=1e-9)
    e = np.linspace(-5, 25, 301)[:, None] * np.ones(2)
    c = soft_clip(e, low, high, s)
    assert np.all(np.diff(c, axis=0) >= -1e-12)  # monotone (to rounding)
    assert np.all(c >= low - s * np.log(2) - 1e-12) and np.all(c <= high + s * np.log(2) + 1e-12)


def test_soft_clip_casadi_equals_numpy_and_has_the_right_slope():
    low, high, s = np.array([-1.0, 10.0]), np.array([1.0, 18.0]), np.array([0.1, 0.4])
    x = ca.SX.sym("e", 2)
    f = ca.Function("clip", [x], [soft_clip(x, low, high, s)])
    J = ca.Function("dclip", [x], [ca.jacobian(soft_clip(x, low, high, s), x)])
    for e in ([0.0, 14.0], [3.0, 5.0], [-40.0, 90.0], [0.95, 17.9]):
        np.testing.assert_allclose(np.array(f(e)).ravel(), soft_clip(np.array(e), low, high, s), atol=1e-12)
    np.testing.assert_allclose(np.diag(np.array(J([0.0, 14.0]))), [1.0, 1.0], atol=1e-4)   # inside: unchanged
    np.testing.assert_allclose(np.diag(np.array(J([30.0, -50.0]))), [0.0, 0.0], atol=1e-9)  # far outside: flat


def test_prediction_bounds_widen_the_training_range():
    low, high = prediction_bounds([0.0, 13.0, 2.0], [2.0, 15.0, 2.0], margin=0.5, min_width=0.1)
    np.testing.assert_allclose(low, [-1.0, 12.0, 1.9])
    np.testing.assert_allclose(high, [3.0, 16.0, 2.1])
    with pytest.raises(ValueError, match="y_max"):
        prediction_bounds([1.0], [0.0], 0.5, 0.1)
    with pytest.raises(ValueError, match="margin"):
        prediction_bounds([0.0], [1.0], -1.0, 0.1)


def test_bounded_model_keeps_the_parameters_and_bounds_every_prediction():
    model = _trig_model(amplitude=30.0)  # predicts tens of m/s^2, like an over-confident SSGP
    low, high = np.full(8, -2.0), np.full(8, 2.0)
    bounded = BoundedErrorModel(model, low, high, 0.05)
    assert bounded.n_parameters == model.n_parameters
    np.testing.assert_array_equal(bounded.stacked_prior_mean(), model.stacked_prior_mean())
    z = np.random.default_rng(1).normal(size=(200, 13))
    raw, _ = model.predict(z)
    mean, _ = bounded.predict(z)
    assert np.max(np.abs(raw)) > 20
    assert np.max(np.abs(mean)) <= 2.0 + 0.2 * np.log(2) + 1e-9
    small = np.abs(raw) < 1.0
    np.testing.assert_allclose(mean[small], raw[small], atol=0.01)
    with pytest.raises(ValueError, match="high > low"):
        BoundedErrorModel(model, high, low, 0.05)
    with pytest.raises(ValueError, match="smoothness"):
        BoundedErrorModel(model, low, high, 0.7)


def test_ocp_dynamics_see_the_bounded_prediction():
    model = _trig_model(amplitude=30.0)
    bounded = BoundedErrorModel(model, np.full(8, -2.0), np.full(8, 2.0), 0.05)
    nominal = robot("ballbot")
    ocp_raw = ballbot_ocp(SCENARIO.settings(), nominal, RADIUS, error_model=model)
    ocp_b = ballbot_ocp(SCENARIO.settings(), nominal, RADIUS, error_model=bounded)
    ocp_0 = ballbot_ocp(SCENARIO.settings(), nominal, RADIUS)
    k = model.stacked_prior_mean()
    x = np.concatenate([[0, 0, 0, 0.02, -0.01, 0.3, 0.1, -0.4], np.random.default_rng(2).normal(0, 0.5, 8)])
    u = np.zeros(6)

    def xdot(ocp, with_k=True):
        args = [ocp.x, ocp.u] + ([ocp.parameter_block("K").symbol] if with_k else [])
        return np.array(ca.Function("f", args, [ocp.dynamics()])(x, u, *([k] if with_k else []))).ravel()

    e_raw = xdot(ocp_raw)[8:] - xdot(ocp_0, False)[8:]
    e_b = xdot(ocp_b)[8:] - xdot(ocp_0, False)[8:]
    z = x[[STATE_NAMES.index(n) for n in ERROR_INPUTS]]
    np.testing.assert_allclose(e_raw, model.predict(z)[0].ravel(), atol=1e-9)
    np.testing.assert_allclose(e_b, bounded.bounded(e_raw), atol=1e-9)
    assert np.max(np.abs(e_b)) < 2.2


def test_guard_takes_the_range_of_the_model_s_training_tasks(tmp_path):
    folder = tmp_path / "tasks" / "ballbot"
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    ys = {"a": rng.uniform(0, 1, (50, 8)), "b": rng.uniform(5, 6, (50, 8))}
    for name, y in ys.items():
        TaskData(z=rng.normal(size=(50, 13)), y=y, name=name, input_names=ERROR_INPUTS,
                 output_names=ERROR_OUTPUTS).save(folder / f"{name}.npz")
    model = _trig_model()  # trained on task "a" only
    y_min, y_max = y_range(model, tmp_path)
    np.testing.assert_allclose(y_min, ys["a"].min(axis=0))
    np.testing.assert_allclose(y_max, ys["a"].max(axis=0))
    model.info["y_range"] = {"min": [0.0] * 8, "max": [2.0] * 8}  # stored at training: preferred
    guard = SCENARIO.settings(["learning.guard.enabled=true", "learning.guard.margin=0.5",
                               "learning.guard.min_width=0.1"]).learning.guard
    g = guarded(guard, model, tmp_path)
    np.testing.assert_allclose(g.low, -1.0) and np.testing.assert_allclose(g.high, 3.0)
    assert guarded(SCENARIO.settings(["learning.guard.enabled=false"]).learning.guard, model, tmp_path) is model
    model.task_names = ["missing"]
    model.info.pop("y_range")
    with pytest.raises(FileNotFoundError, match="missing"):
        y_range(model, tmp_path)


def test_domain_weight_is_one_inside_and_fades_outside():
    from robot_stack.scenarios.ballbot.prediction_guard import domain_weight

    low, high, s = np.array([0.0, -1.0]), np.array([1.0, 1.0]), np.array([0.1, 0.2])
    inside = np.array([[0.0, -1.0], [0.5, 0.3], [1.0, 1.0]])
    np.testing.assert_array_equal(domain_weight(inside, low, high, s), np.ones(3))
    assert domain_weight(np.array([1.1, 0.0]), low, high, s) == pytest.approx(np.exp(-1.0))
    assert domain_weight(np.array([1.1, -1.2]), low, high, s) == pytest.approx(np.exp(-2.0))
    assert domain_weight(np.array([5.0, 0.0]), low, high, s) == 0.0
    x = ca.SX.sym("z", 2)
    f = ca.Function("w", [x], [domain_weight(x, low, high, s)])
    for z in ([0.5, 0.0], [1.05, 1.3], [-0.2, -1.1]):
        assert float(f(z)) == pytest.approx(float(domain_weight(np.array(z), low, high, s)), abs=1e-14)


def test_outside_its_input_domain_the_prediction_fades_to_the_middle_of_its_bounds():
    model = _trig_model(amplitude=30.0)
    low, high = np.full(8, 10.0), np.full(8, 18.0)
    z_low, z_high = np.full(13, -0.5), np.full(13, 0.5)
    g = BoundedErrorModel(model, low, high, 0.05, z_low, z_high, 0.1)
    unbounded_domain = BoundedErrorModel(model, low, high, 0.05)
    z_in = np.random.default_rng(3).uniform(-0.4, 0.4, (20, 13))
    np.testing.assert_allclose(g.predict(z_in)[0], unbounded_domain.predict(z_in)[0], atol=1e-12)
    z_far = z_in.copy()
    z_far[:, 4] = 3.0  # one input far outside the training box
    np.testing.assert_allclose(g.predict(z_far)[0], 14.0, atol=1e-9)
    # the CasADi mean (what the MPC embeds) agrees
    zc, kc = ca.SX.sym("z", 13), ca.SX.sym("k", model.n_parameters)
    f = ca.Function("e", [zc, kc], [g.casadi_mean(zc, kc)])
    k = model.stacked_prior_mean()
    for z in (z_in[0], z_far[0], np.full(13, 0.55)):
        np.testing.assert_allclose(np.array(f(z, k)).ravel(), g.predict(z)[0].ravel(), atol=1e-9)
    with pytest.raises(ValueError, match="z_low"):
        BoundedErrorModel(model, low, high, 0.05, z_low, None)


@pytest.mark.slow
def test_single_task_controller_balances_on_the_test_trajectory(tmp_path):
    """Regression: the paper's single-task model (SSGP on one training task, here
    arm_reach, the one seed 0 draws) made the MPC fall on the test trajectory (with sensors in
    half the seeds; on ground-truth states with the value bound alone). With the guard it balances."""
    from robot_stack.learning import fit_singletask
    from robot_stack.scenarios import CollectOptions
    from robot_stack.scenarios.ballbot.closed_loop import run_lockstep
    from robot_stack.scenarios.ballbot.collection import ee_function
    from robot_stack.scenarios.ballbot.controllers import make_controller
    from robot_stack.scenarios.ballbot.trajectories import load_trajectory
    from robot_stack.scenarios.ballbot.training import _strided, model_path
    from sim_bridge.plant import Plant

    settings = SCENARIO.settings()
    folder = tmp_path / "tasks" / "ballbot"
    SCENARIO.collect(CollectOptions(out_dir=str(folder), tasks=["arm_reach"], quiet=True))
    task = TaskData.load(folder / "arm_reach.npz")
    lrn = settings.learning
    model = fit_singletask(_strided(task, lrn.train_stride), n_frequencies=lrn.n_frequencies)
    model_path(tmp_path, "singletask", 0).parent.mkdir(parents=True)
    model.save(model_path(tmp_path, "singletask", 0))
    controller, nominal = make_controller(settings, "singletask", "ballbot_perturbed", tmp_path)
    assert isinstance(controller.error_model, BoundedErrorModel) and controller.error_model.z_low is not None
    logs = run_lockstep(settings, controller, Plant("ballbot_perturbed", seed=0),
                        load_trajectory(settings.trajectories, "test_mix"), 8.0, nominal, RADIUS, ee_function(nominal))
    assert not logs["fell"]
    assert np.max(logs["tilt_deg"]) < 10.0
    assert all(s == "ok" for s in logs["status"])
