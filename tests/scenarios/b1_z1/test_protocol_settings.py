"""The published protocol's settings of the B1 + Z1 scenarios: the Kalman filter's sigma_r per
sigma_r_mode, the pooled noise variance of the training data, one single-task model per
training task."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robot_stack.learning import TaskData


def _settings(name: str, *extra: str):
    from robot_stack.scenarios import scenario

    return scenario(name).settings(list(extra))


def test_pooled_noise_variance_is_the_variance_of_all_samples():
    from robot_stack.scenarios.b1_z1.controllers import NOISE_META, noise_record, pooled_noise_var

    rng = np.random.default_rng(3)
    noises = [rng.normal(0.2, 0.5, 40), rng.normal(-0.1, 1.5, 90), rng.normal(0.0, 0.1, 7)]
    tasks = []
    for m, n in enumerate(noises):
        y_true = rng.normal(size=n.size)
        t = TaskData(z=rng.normal(size=(n.size, 1)), y=y_true + n, name=f"t{m}")
        t.meta[NOISE_META] = noise_record(t.y[:, 0], y_true)
        tasks.append(t)
    assert pooled_noise_var(tasks) == pytest.approx(np.var(np.concatenate(noises)), rel=1e-12)
    del tasks[1].meta[NOISE_META]
    assert pooled_noise_var(tasks) is None            # a task without the record: unknown


def test_sigma_r_per_mode():
    from robot_stack.scenarios.b1_z1.controllers import nominal_model
    from robot_stack.scenarios.b1_z1.loop import NOISE_VAR_INFO, Controller, kalman_sigma_r, make_adapter

    model, k0 = nominal_model(["load_z"], ["load_acc_z"])
    s = _settings("b1_z1_load")
    assert s.adaptation.sigma_r_mode == "true_variance"            # the paper's default
    with pytest.raises(ValueError, match="true_variance"):
        kalman_sigma_r(s, model)                                   # no noise variance recorded
    model.info[NOISE_VAR_INFO] = 0.37
    assert kalman_sigma_r(s, model) == 0.37
    adapter = make_adapter(s, Controller("multitask", model, k0, adapt=True))
    assert adapter.sigma_r == [0.37]
    assert make_adapter(s, Controller("nominal", model, k0, adapt=False)) is None
    fixed = _settings("b1_z1_load", 'adaptation.sigma_r_mode="fixed"', "adaptation.sigma_r=2.5")
    assert kalman_sigma_r(fixed, model) == 2.5
    door = _settings("b1_z1_door")
    assert door.adaptation.sigma_r_mode == "estimated" and kalman_sigma_r(door, model) is None
    assert make_adapter(door, Controller("multitask", model, k0, adapt=True)).sigma_r == [None]


def test_one_singletask_model_per_training_task(tmp_path: Path):
    from robot_stack.scenarios.b1_z1.controllers import check_controller, model_path, trained_model

    rng = np.random.default_rng(0)
    (tmp_path / "tasks").mkdir()
    for m in range(2):
        z = np.sort(rng.uniform(0, 1, 60))
        TaskData(z=z[:, None], y=np.sin(2 * np.pi * (m + 1) * z) + 0.05 * rng.normal(size=60), name=f"task{m}",
                 t=np.arange(60) / 70.0).save(tmp_path / "tasks" / f"task{m}.npz")
    s = _settings("b1_z1_load", 'models_dir="models"', 'tasks_dir="tasks"', 'training_tasks=["task0", "task1"]',
                  "training.n_frequencies=1", 'training.singletask_task="task0"')
    said: list[str] = []
    m0 = trained_model("singletask@task0", s, tmp_path, lambda names: None, said.append)
    m1 = trained_model("singletask@task1", s, tmp_path, lambda names: None, said.append)
    assert m0.task_names == ["task0"] and m1.task_names == ["task1"]
    assert model_path(s, tmp_path, "singletask@task1").is_file()
    default = trained_model("singletask", s, tmp_path, lambda names: None, said.append)
    assert default.task_names == ["task0"]
    with pytest.raises(ValueError, match="not one of the training tasks"):
        check_controller("b1_z1_load", "singletask@load_sin_w4", s.training_tasks)
    with pytest.raises(ValueError, match="unknown controller"):
        check_controller("b1_z1_load", "bogus@task0", s.training_tasks)


def test_load_table2_runs_single_task_m_on_task_m_and_the_unseen_task():
    from robot_stack.experiments import experiment
    from robot_stack.experiments.protocol import ExperimentOptions

    keys = experiment("load-table2").runs(ExperimentOptions(seeds=1))
    pairs = {(k.controller, k.task) for k in keys}
    assert {(c, t) for c, t in pairs if c.startswith("singletask")} == {
        ("singletask@load_constant", "load_constant"), ("singletask@load_constant", "load_sin_w4"),
        ("singletask@load_sin_w2", "load_sin_w2"), ("singletask@load_sin_w2", "load_sin_w4"),
        ("singletask@load_sin_w6", "load_sin_w6"), ("singletask@load_sin_w6", "load_sin_w4")}
    assert {t for c, t in pairs if c == "multitask"} == {"load_constant", "load_sin_w2", "load_sin_w6", "load_sin_w4"}
