"""The MPC's error model per controller of a B1 + Z1 manipulation scenario.

Every controller is a `Controller` (loop.py): the model e(z; K) on the object's acceleration,
its initial coefficients and whether the Kalman adapter updates K online.

- nominal: e = 0 (a constant feature with K = 0), no adaptation.
- ground_truth: the task's true error, exactly representable (the object's
  `ground_truth_model`), no adaptation.
- NAME_cautious (an object's `extra_controllers`, e.g. the door's multitask_cautious and
  nominal_cautious): controller NAME's model with the object's cautious row on (the settings
  overrides of `ManipulatedObject.controller_overrides`).
- offset, singletask, multitask, nn: trained with robot_stack.learning on task data collected
  under the nominal controller, cached by their training key (robot_stack.learning.model_cache),
  adapted online from the prior. "singletask" is trained on [training] singletask_task,
  "singletask@TASK" on the training task TASK (paper Table II: one single-task MPC per
  training task).

Every collected task records the mean and variance of its measured minus true error y
(meta NOISE_META); a learned model carries the pooled variance over its training tasks in
info[NOISE_VAR_INFO], the Kalman filter's sigma_r in [adaptation] sigma_r_mode "true_variance".
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

from robot_stack.learning import (ComponentModel, ConstantFeatures, ErrorModel, TaskData, fit_multitask, fit_nn,
                                  fit_offset, fit_singletask)
from robot_stack.learning.model_cache import trained_or_cached
from robot_stack.scenarios.b1_z1.loop import NOISE_VAR_INFO, Controller
from robot_stack.scenarios.b1_z1.object_model import ManipulatedObject
from robot_stack.scenarios.b1_z1.settings import B1Z1ScenarioSettings

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn")
LEARNED = ("offset", "singletask", "multitask", "nn")
SINGLETASK_ON = "singletask@"      # "singletask@TASK": the single-task model of training task TASK
NOISE_META = "measurement_noise"   # TaskData.meta: {"mean", "var", "n"} of measured minus true error y


def controller_family(name: str) -> str:
    """"singletask" for "singletask@TASK", else the name itself."""
    return "singletask" if name.startswith(SINGLETASK_ON) else name


CAUTIOUS = "_cautious"             # "NAME_cautious": controller NAME with the object's cautious row on


def base_controller(name: str) -> str:
    """NAME of "NAME_cautious" (the model it uses), else the name itself."""
    return name[: -len(CAUTIOUS)] if name.endswith(CAUTIOUS) else name


def check_controller(scenario: str, name: str, training_tasks: tuple[str, ...] | None = None,
                     extra: tuple[str, ...] = ()) -> str:
    """`name` if it is a controller of the scenario (a "singletask@TASK" one: TASK among
    `training_tasks` when given; `extra` the object's own names), else ValueError."""
    if controller_family(name) not in CONTROLLERS and name not in extra:
        raise ValueError(f"unknown controller {name!r} for {scenario}; choose one of "
                         f"{', '.join(CONTROLLERS + tuple(extra))} or {SINGLETASK_ON}TASK")
    if name.startswith(SINGLETASK_ON) and training_tasks is not None and name[len(SINGLETASK_ON):] not in training_tasks:
        raise ValueError(f"controller {name!r}: {name[len(SINGLETASK_ON):]!r} is not one of the training tasks "
                         f"{list(training_tasks)}")
    return name


def singletask_task(name: str, settings: B1Z1ScenarioSettings) -> str:
    """The training task of single-task controller `name`."""
    return name[len(SINGLETASK_ON):] if name.startswith(SINGLETASK_ON) else settings.training.singletask_task


def noise_record(y: np.ndarray, y_true: np.ndarray) -> dict:
    """The NOISE_META record of a collection: mean, variance and count of y - y_true."""
    noise = np.asarray(y, float) - np.asarray(y_true, float)
    return {"mean": float(np.mean(noise)), "var": float(np.var(noise)), "n": int(noise.size)}


def pooled_noise_var(tasks: list[TaskData]) -> float | None:
    """The variance of measured minus true error over all samples of `tasks` (from their
    NOISE_META), None if a task has no such record (synthetic data, or an older collection)."""
    stats = [t.meta.get(NOISE_META) for t in tasks]
    if not stats or any(s is None for s in stats):
        return None
    n = sum(int(s["n"]) for s in stats)
    mean = sum(int(s["n"]) * float(s["mean"]) for s in stats) / n
    second = sum(int(s["n"]) * (float(s["var"]) + float(s["mean"]) ** 2) for s in stats) / n
    return max(second - mean**2, 0.0)


def nominal_model(input_names: list[str], output_names: list[str]) -> tuple[ErrorModel, np.ndarray]:
    """e = 0 on inputs `input_names` (the collected z has that many columns)."""
    comp = ComponentModel(ConstantFeatures(len(input_names)), prior_var=[1.0], noise_var=[1.0])
    model = ErrorModel([comp], input_names=list(input_names), output_names=list(output_names), method="nominal")
    return model, np.zeros(1)


def stale_task_data(tasks_dir: Path, names: list[str]) -> list[str]:
    """The tasks among `names` whose data file in tasks_dir records a task fingerprint
    (sim_bridge.tasks.Task.fingerprint, written by the collection) other than the task's
    current one, or a fingerprint but no noise record (NOISE_META: collected by an older
    version). Files without a fingerprint (synthetic data) count as current."""
    from sim_bridge.tasks import load_task

    stale = []
    for n in names:
        path = tasks_dir / f"{n}.npz"
        if not path.exists():
            continue
        meta = TaskData.load(path).meta
        recorded = meta.get("task_fingerprint")
        if recorded is not None and (recorded != load_task(n).fingerprint() or NOISE_META not in meta):
            stale.append(n)
    return stale


def model_path(settings: B1Z1ScenarioSettings, root: Path, name: str) -> Path:
    """<root>/<models_dir>/<name>_seed<training seed>.json: one cached model per training seed."""
    return Path(root) / settings.models_dir / f"{name}_seed{settings.training.seed}.json"


def trained_model(name: str, settings: B1Z1ScenarioSettings, root: Path, collect: Callable[[list[str]], list[str]],
                  say: Callable[[str], None]) -> ErrorModel:
    """The cached model (model_path) if it was trained on the current task data and [training]
    settings, else collect missing (or stale) task data, train it with the training seed
    ([training] seed: the same model for every noise seed of a sweep) and cache it. A cached model
    whose task data were deleted is used as it is."""
    family = controller_family(name)
    if family not in LEARNED:
        raise ValueError(f"controller {name!r} is not a learned one ({', '.join(LEARNED)})")
    seed = settings.training.seed
    path = model_path(settings, root, name)
    tasks_dir = root / settings.tasks_dir
    names = list(settings.training_tasks)
    missing = [n for n in names if not (tasks_dir / f"{n}.npz").exists()]
    if missing and path.exists():
        return ErrorModel.load(path)  # nothing to check it against
    if missing:
        say(f"{name}: no task data for {missing}; collecting under the nominal controller")
        collect(missing)
    stale = stale_task_data(tasks_dir, names)
    if stale:
        say(f"{name}: task data of {stale} is from an older config of the task; collecting it again")
        collect(stale)
    tasks = [TaskData.load(tasks_dir / f"{n}.npz") for n in names]
    tr = settings.training
    mt_options = dict(tr.multitask)  # [training.multitask]: fit_multitask's search options

    single = singletask_task(name, settings)
    trained_on = [single] if family == "singletask" else names

    def train() -> ErrorModel:
        say(f"{name}: training on {trained_on}")
        if family == "multitask":
            return fit_multitask(tasks, tr.n_frequencies, seed=seed, progress=say, **mt_options)
        if family == "singletask":
            return fit_singletask(tasks[names.index(single)], tr.n_frequencies, seed=seed, progress=say)
        if family == "offset":
            return fit_offset(tasks, seed=seed, progress=say)
        return fit_nn(tasks, n_features=tr.nn_features, seed=seed, progress=say, n_iter=tr.nn_iter)

    used = {"multitask": ["n_frequencies"], "singletask": ["n_frequencies"], "offset": [],
            "nn": ["nn_features", "nn_iter"]}[family]   # the [training] keys this fit reads
    key = {"method": family, "seed": seed, **{k: getattr(tr, k) for k in used},
           **({"singletask_task": single} if family == "singletask" else {}),
           **({"multitask": mt_options} if family == "multitask" and mt_options else {})}
    var = pooled_noise_var([tasks[names.index(n)] for n in trained_on])

    def train_and_note_noise() -> ErrorModel:
        model = train()
        if var is not None:
            model.info[NOISE_VAR_INFO] = var   # of the data it was trained on (saved with the model)
        return model

    model = trained_or_cached(path, tasks, key, train_and_note_noise, lambda s: say(f"{name}: {s}"))
    if var is not None:
        model.info[NOISE_VAR_INFO] = var
    return model


def make_controller(name: str, obj: ManipulatedObject, task: str, root: Path, collect: Callable[[list[str]], list[str]],
                    say: Callable[[str], None]) -> Controller:
    """The controller `name` for a run on `task` (a learned model trained on first use)."""
    check_controller(obj.name, name, obj.settings.training_tasks, obj.extra_controllers)
    if name in obj.extra_controllers and base_controller(name) != name:
        # the base controller's model; the cautious row itself is the object's (its settings)
        base = make_controller(base_controller(name), obj, task, root, collect, say)
        return Controller(name, base.error_model, base.k0, base.adapt)
    if name == "nominal":
        return Controller(name, *nominal_model(obj.input_names, obj.output_names), adapt=False)
    if name == "ground_truth":
        return Controller(name, *obj.ground_truth_model(task), adapt=False)
    model = trained_model(name, obj.settings, root, collect, say)
    return Controller(name, model, model.stacked_prior_mean(), adapt=True)
