"""Cached trained models carry a training key: reused when the task data and settings match,
retrained when either changed or the cached model has no key."""

from pathlib import Path

import numpy as np

from robot_stack.learning import TaskData, fit_offset
from robot_stack.learning.model_cache import KEY_FIELD, cached_model, trained_or_cached, training_key


def _tasks(shift: float = 0.0) -> list[TaskData]:
    rng = np.random.default_rng(0)
    return [TaskData(z=rng.normal(size=(40, 1)), y=rng.normal(size=(40, 1)) + shift + i, name=f"task{i}",
                     input_names=["z"], output_names=["y"]) for i in range(2)]


def test_key_depends_on_every_sample_name_and_setting():
    base = training_key(_tasks(), {"method": "offset", "seed": 0})
    assert base == training_key(_tasks(), {"seed": 0, "method": "offset"})  # order of settings: same key
    moved = _tasks()
    moved[1].y[17, 0] += 1e-12
    assert training_key(moved, {"method": "offset", "seed": 0}) != base
    renamed = _tasks()
    renamed[0].name = "other"
    assert training_key(renamed, {"method": "offset", "seed": 0}) != base
    assert training_key(_tasks(), {"method": "offset", "seed": 1}) != base
    assert training_key(_tasks()[::-1], {"method": "offset", "seed": 0}) != base


def test_trained_once_then_cached_then_retrained_on_new_data(tmp_path: Path):
    path = tmp_path / "models" / "offset.json"
    trained, said = [], []

    def fit(tasks):
        def train():
            trained.append(1)
            return fit_offset(tasks, seed=0)
        return train

    tasks = _tasks()
    settings = {"method": "offset", "seed": 0}
    m1 = trained_or_cached(path, tasks, settings, fit(tasks), said.append)
    assert len(trained) == 1 and path.is_file()
    assert m1.info[KEY_FIELD] == training_key(tasks, settings)
    m2 = trained_or_cached(path, tasks, settings, fit(tasks), said.append)
    assert len(trained) == 1  # reused
    np.testing.assert_array_equal(m2.stacked_prior_mean(), m1.stacked_prior_mean())
    new = _tasks(shift=2.0)
    m3 = trained_or_cached(path, new, settings, fit(new), said.append)
    assert len(trained) == 2 and any("other task data" in s for s in said)
    assert not np.allclose(m3.components[0].prior_var, m1.components[0].prior_var)  # fitted to the new data


def test_a_cached_model_without_key_is_not_trusted(tmp_path: Path):
    path = tmp_path / "offset.json"
    model = fit_offset(_tasks(), seed=0)
    model.save(path)  # as an older version cached it: no key
    said = []
    assert cached_model(path, training_key(_tasks(), {}), said.append) is None
    assert "no training key" in said[0]
    assert cached_model(tmp_path / "absent.json", "k") is None


def _scenario_settings(training_tasks: list[str], singletask_task: str, extra: tuple[str, ...] = ()):
    """b1_z1_load's settings with small training settings, models and task data below the root."""
    from robot_stack.scenarios import scenario

    tasks = ", ".join(f'"{t}"' for t in training_tasks)
    return scenario("b1_z1_load").settings([
        'models_dir="models"', 'tasks_dir="tasks"', f"training_tasks=[{tasks}]", "training.n_frequencies=1",
        f'training.singletask_task="{singletask_task}"', "training.nn_features=2", "training.nn_iter=5", *extra])


def test_the_scenarios_trained_model_retrains_after_recollection(tmp_path: Path):
    from robot_stack.scenarios.b1_z1.controllers import trained_model

    cfg = _scenario_settings(["task0", "task1"], "task0")
    (tmp_path / "tasks").mkdir()
    for t in _tasks():
        t.save(tmp_path / "tasks" / f"{t.name}.npz")
    said, collected = [], []
    trained_model("offset", cfg, tmp_path, collected.append, said.append)
    trained_model("offset", cfg, tmp_path, collected.append, said.append)
    assert sum("training on" in s for s in said) == 1  # the second call reused the cache
    _tasks(shift=1.0)[1].save(tmp_path / "tasks" / "task1.npz")  # recollected: other samples
    trained_model("offset", cfg, tmp_path, collected.append, said.append)
    assert sum("training on" in s for s in said) == 2
    for t in ("task0", "task1"):
        (tmp_path / "tasks" / f"{t}.npz").unlink()
    trained_model("offset", cfg, tmp_path, collected.append, said.append)  # data gone: the cache as it is
    assert collected == [] and sum("training on" in s for s in said) == 2


def test_the_multitask_search_options_reach_the_fit_and_the_key(tmp_path: Path):
    from robot_stack.scenarios.b1_z1.controllers import trained_model

    (tmp_path / "tasks").mkdir()
    for t in _tasks():
        t.save(tmp_path / "tasks" / f"{t.name}.npz")

    def cfg(lam_hi: float):
        return _scenario_settings(["task0", "task1"], "task0",
                                  ("training.multitask.n_restarts=1", f"training.multitask.lam_bounds=[1e-6, {lam_hi!r}]"))

    said = []
    m = trained_model("multitask", cfg(1e2), tmp_path, lambda names: None, said.append)
    assert m.info["options"]["lam_bounds"] == [1e-6, 1e2]
    assert float(np.max(m.components[0].prior_var)) <= 1e2 * float(np.mean(np.concatenate([t.y for t in _tasks()]) ** 2)) * 1.01
    trained_model("multitask", cfg(1e2), tmp_path, lambda names: None, said.append)
    assert sum("training on" in s for s in said) == 1
    trained_model("multitask", cfg(1e3), tmp_path, lambda names: None, said.append)  # other options: retrained
    assert sum("training on" in s for s in said) == 2


def test_task_data_of_a_changed_task_config_is_collected_again(tmp_path: Path):
    """A data file records the fingerprint of the task it was collected from; when the task's
    config (or its scene's) changes, trained_model collects it again and retrains. Files
    without a fingerprint (older collections, synthetic data) are used as they are."""
    from robot_stack.scenarios.b1_z1.controllers import NOISE_META, stale_task_data, trained_model
    from sim_bridge.tasks import load_task

    cfg = _scenario_settings(["door_free"], "door_free")
    tasks_dir = tmp_path / "tasks"
    tasks_dir.mkdir()
    now = load_task("door_free").fingerprint()
    assert now == load_task("door_free").fingerprint()                       # deterministic
    assert now != load_task("door_free", scene_overrides={"door": {"hinge_friction_torque": 0.0}}).fingerprint()

    def write(fingerprint: str | None, shift: float, noise: bool = True) -> None:
        t = _tasks(shift)[0]
        t.name = "door_free"
        if fingerprint is not None:
            t.meta["task_fingerprint"] = fingerprint
            if noise:
                t.meta[NOISE_META] = {"mean": 0.0, "var": 0.1, "n": t.n_samples}
        t.save(tasks_dir / "door_free.npz")

    collected, said = [], []

    def collect(names):
        collected.append(list(names))
        write(now, 2.0)   # what a collection of the current task writes

    write(None, 0.0)      # no fingerprint: current
    assert stale_task_data(tasks_dir, ["door_free"]) == []
    trained_model("offset", cfg, tmp_path, collect, said.append)
    write(now, 0.0)
    assert stale_task_data(tasks_dir, ["door_free"]) == []
    trained_model("offset", cfg, tmp_path, collect, said.append)
    assert collected == []
    write("0123456789abcdef", 0.0)   # collected from an older config of the task
    assert stale_task_data(tasks_dir, ["door_free"]) == ["door_free"]
    model = trained_model("offset", cfg, tmp_path, collect, said.append)
    assert collected == [["door_free"]] and any("older config" in s for s in said)
    assert sum("training on" in s for s in said) == 2          # retrained on the new data
    write(now, 0.0, noise=False)     # collected by a version that did not record y's noise
    assert stale_task_data(tasks_dir, ["door_free"]) == ["door_free"]


def test_models_are_cached_per_training_seed_whatever_the_run_seed(tmp_path: Path):
    from robot_stack.scenarios.b1_z1.controllers import model_path, trained_model

    (tmp_path / "tasks").mkdir()
    for t in _tasks():
        t.save(tmp_path / "tasks" / f"{t.name}.npz")
    said = []
    for training_seed in (0, 1, 0, 1):
        settings = _scenario_settings(["task0", "task1"], "task0", (f"training.seed={training_seed}",))
        trained_model("offset", settings, tmp_path, lambda names: None, said.append)
        assert model_path(settings, tmp_path, "offset").name == f"offset_seed{training_seed}.json"
    assert sum("training on" in s for s in said) == 2          # once per training seed
    assert sorted(p.name for p in (tmp_path / "models").iterdir()) == ["offset_seed0.json", "offset_seed1.json"]
