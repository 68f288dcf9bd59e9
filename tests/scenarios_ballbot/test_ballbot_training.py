"""Models trained on demand from task files, cached, and the right shape for the MPC."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.learning import TaskData
from robot_stack.scenarios.ballbot.ocp import ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.scenario import scenario_config
from robot_stack.scenarios.ballbot.trajectories import trajectory_names
from robot_stack.scenarios.ballbot.training import model_path, trained_model


def _fake_tasks(folder, names, offsets):
    folder.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for name, off in zip(names, offsets):
        z = rng.normal(size=(60, 13))
        y = off + 0.01 * rng.normal(size=(60, 8))
        TaskData(z=z, y=y, name=name, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS).save(folder / f"{name}.npz")


def test_offset_model_is_trained_once_cached_and_recovers_the_offset(tmp_path):
    cfg = scenario_config()
    names = trajectory_names(cfg)[0]
    offsets = [np.full(8, 0.5) + 0.05 * i for i in range(len(names))]
    _fake_tasks(tmp_path / "tasks" / "ballbot", names, offsets)
    model = trained_model(cfg, "offset", tmp_path)
    assert model.input_dim == 13 and model.n_outputs == 8
    assert model_path(tmp_path, "offset").is_file()
    # adapted online on a few samples of a new offset, it predicts that offset
    from robot_stack.learning import KalmanAdapter

    adapter = KalmanAdapter(model, sigma_q=0.0, sigma_r=1e-4)
    rng = np.random.default_rng(1)
    z = rng.normal(size=(20, 13))
    adapter.update(z, np.full((20, 8), 0.65))
    mean, _ = adapter.predict(rng.normal(size=(3, 13)))
    np.testing.assert_allclose(mean, 0.65, atol=0.02)
    again = trained_model(cfg, "offset", tmp_path)  # from the cache: identical
    assert [c.prior_var.tolist() for c in again.components] == [c.prior_var.tolist() for c in model.components]


def test_unknown_model_kind_is_rejected(tmp_path):
    with pytest.raises(ValueError, match="kind must be one of"):
        trained_model(scenario_config(), "nn", tmp_path)
