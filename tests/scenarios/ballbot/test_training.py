"""Models trained on demand from task files, cached, and the right shape for the MPC."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.learning import TaskData
from robot_stack.scenarios.ballbot.ocp import ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.scenario import SCENARIO
from robot_stack.scenarios.ballbot.trajectories import trajectory_names
from robot_stack.scenarios.ballbot.training import model_path, trained_model


def _fake_tasks(folder, names, offsets):
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name, off in zip(names, offsets):
        z = rng.normal(size=(60, 13))
        y = off + 0.01 * rng.normal(size=(60, 8))
        TaskData(z=z, y=y, name=name, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS).save(folder / f"{name}.npz")


def _no_collection(names, folder):
    raise AssertionError(f"every training task has a file: nothing to collect, asked for {names}")


def test_offset_model_is_trained_once_cached_and_recovers_the_offset(tmp_path):
    settings = SCENARIO.settings()
    names = trajectory_names(settings.trajectories)[0]
    offsets = [np.full(8, 0.5) + 0.05 * i for i in range(len(names))]
    _fake_tasks(tmp_path / "tasks" / "ballbot", names, offsets)
    model = trained_model(settings, "offset", tmp_path, _no_collection)
    assert model.input_dim == 13 and model.n_outputs == 8
    assert model_path(tmp_path, "offset", 0).is_file()
    # adapted online on a few samples of a new offset, it predicts that offset
    from robot_stack.learning import KalmanAdapter

    adapter = KalmanAdapter(model, sigma_q=0.0, sigma_r=1e-4)
    rng = np.random.default_rng(1)
    z = rng.normal(size=(20, 13))
    adapter.update(z, np.full((20, 8), 0.65))
    mean, _ = adapter.predict(rng.normal(size=(3, 13)))
    np.testing.assert_allclose(mean, 0.65, atol=0.02)
    again = trained_model(settings, "offset", tmp_path, _no_collection)  # from the cache: identical
    assert [c.prior_var.tolist() for c in again.components] == [c.prior_var.tolist() for c in model.components]


def test_unknown_model_kind_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="kind must be one of"):
        trained_model(SCENARIO.settings(), "nn", tmp_path, _no_collection)


def test_every_learned_controller_gets_the_guard_and_a_sigma_r_from_the_sensor_noise(tmp_path):
    """make_controller wraps the learned model in the prediction guard (bounds from its training
    tasks' error range) and tunes the Kalman filter's sigma_r to the error samples' noise."""
    from robot_stack.scenarios.ballbot.closed_loop import sampler_noise_var
    from robot_stack.scenarios.ballbot.controllers import make_controller
    from robot_stack.scenarios.ballbot.prediction_guard import BoundedErrorModel, prediction_bounds

    settings = SCENARIO.settings(["solver.codegen.codegen=false", "closed_loop.state_source=sensors",
                                  "learning.guard.enabled=true"])
    names = trajectory_names(settings.trajectories)[0]
    _fake_tasks(tmp_path / "tasks" / "ballbot", names, [np.full(8, 0.1 * i) for i in range(len(names))])
    controller, _ = make_controller(settings, "offset", "ballbot_perturbed", tmp_path)
    model = controller.error_model
    assert isinstance(model, BoundedErrorModel)
    ys = np.vstack([TaskData.load(tmp_path / "tasks" / "ballbot" / f"{n}.npz").y for n in names])
    g = settings.learning.guard
    low, high = prediction_bounds(ys.min(axis=0), ys.max(axis=0), g.margin, g.min_width)
    np.testing.assert_allclose(model.low, low)
    np.testing.assert_allclose(model.high, high)
    zs = np.vstack([TaskData.load(tmp_path / "tasks" / "ballbot" / f"{n}.npz").z for n in names])
    z_low, z_high = prediction_bounds(zs.min(axis=0), zs.max(axis=0), g.domain_margin, g.domain_min_width)
    np.testing.assert_allclose(model.z_low, z_low)
    np.testing.assert_allclose(model.z_high, z_high)
    np.testing.assert_allclose(controller.adapter.sigma_r, np.maximum(sampler_noise_var(settings, "ballbot_perturbed"),
                                                                     settings.learning.sigma_r_min))
    assert min(controller.adapter.sigma_r) > 0.4  # sensors: 0.44 (m/s^2)^2 from 0.01 velocity noise
