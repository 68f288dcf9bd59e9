"""The MPC's error model per controller: nominal, ground truth, and the learned ones.

Every controller is (ErrorModel, K0, adapt): the model e(z; K) on the load's vertical
acceleration (m/s^2, z = load CoM height in m), its initial coefficients and whether the
Kalman adapter updates K online.

- nominal: e = 0 (a constant feature with K = 0), no adaptation.
- ground_truth: the task's true disturbance force divided by the load mass, exactly
  representable (constant: ConstantFeatures; a sin(2 pi w (z - h)): TrigFeatures(w) with
  K = [a cos(2 pi w h), -a sin(2 pi w h)] / m; the sin + exp task a sin(-2 pi wbar z0) +
  b exp(k . [z0, z0_dot]), z0 = z - h: SinExpFeatures with w = [-wbar, 0] on z = [load z,
  load vz] and K = [a cos(2 pi w h), -a sin(2 pi w h), b exp(-k_0 h)] / m), no adaptation.
- offset, singletask, multitask, nn: trained with robot_stack.learning on task data
  collected under the nominal controller; adapted online from the prior.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from robot_stack.config import Config
from robot_stack.learning import (ComponentModel, ConstantFeatures, ErrorModel, TaskData, TrigFeatures,
                                  fit_multitask, fit_nn, fit_offset, fit_singletask)
from robot_stack.learning.model_cache import trained_or_cached

CONTROLLERS = ("nominal", "ground_truth", "offset", "singletask", "multitask", "nn")
LEARNED = ("offset", "singletask", "multitask", "nn")
INPUT_NAMES = ["load_z"]
INPUT_NAMES_2D = ["load_z", "load_vz"]   # the sin + exp task's error depends on the load's vertical velocity too
OUTPUT_NAMES = ["load_acc_z"]


def check_controller(name: str) -> str:
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r} for b1_z1_load; choose one of {', '.join(CONTROLLERS)}")
    return name


def nominal_model(input_names: list[str] = INPUT_NAMES) -> tuple[ErrorModel, np.ndarray]:
    """e = 0 on inputs `input_names` (the collected z has that many columns)."""
    comp = ComponentModel(ConstantFeatures(len(input_names)), prior_var=[1.0], noise_var=[1.0])
    return ErrorModel([comp], input_names=list(input_names), output_names=OUTPUT_NAMES, method="nominal"), np.zeros(1)


def ground_truth_model(task_name: str, load_mass: float, task_overrides: dict | None = None) -> tuple[ErrorModel, np.ndarray]:
    """The task's disturbance (with `task_overrides` as the Plant gets them) as an error model
    with its exact K (ValueError if not representable)."""
    from sim_bridge.tasks import load_task

    from robot_stack.scenarios.b1_z1_load.sin_exp_features import SinExpFeatures

    tables = load_task(task_name, **(task_overrides or {})).disturbance_tables()
    if len(tables) != 1:
        raise ValueError(f"ground_truth: task {task_name!r} has {len(tables)} disturbances; one is supported")
    d = tables[0]
    kind = d.string("type")
    if kind == "load_force_constant":
        comp = ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0])
        k = np.array([d.number("value") / load_mass])
    elif kind == "load_force_sine":
        w, a, h = d.number("frequency"), d.number("amplitude"), d.number("height_offset", 0.0)
        comp = ComponentModel(TrigFeatures(np.array([[w]])), prior_var=[1.0, 1.0], noise_var=[1.0])
        k = np.array([a * math.cos(2 * math.pi * w * h), -a * math.sin(2 * math.pi * w * h)]) / load_mass
    elif kind == "load_force_sine_exp":
        a, b, h = d.number("amplitude"), d.number("exp_gain"), d.number("height_offset", 0.0)
        w, k_exp = -d.number("frequency"), d.vector("exponent", length=2)
        comp = ComponentModel(SinExpFeatures([w, 0.0], k_exp), prior_var=[1.0, 1.0, 1.0], noise_var=[1.0])
        k = np.array([a * math.cos(2 * math.pi * w * h), -a * math.sin(2 * math.pi * w * h),
                      b * math.exp(-k_exp[0] * h)]) / load_mass
        model = ErrorModel([comp], input_names=INPUT_NAMES_2D, output_names=OUTPUT_NAMES, method="ground_truth")
        return model, k
    else:
        raise ValueError(f"ground_truth: disturbance type {kind!r} of task {task_name!r} is not representable "
                         "by this scenario's error models (supported: load_force_constant, load_force_sine, "
                         "load_force_sine_exp)")
    model = ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="ground_truth")
    return model, k


def load_task_data(tasks_dir: Path, names: list[str]) -> list[TaskData]:
    return [TaskData.load(tasks_dir / f"{n}.npz") for n in names]


def stale_task_data(tasks_dir: Path, names: list[str]) -> list[str]:
    """The tasks among `names` whose data file in tasks_dir records a task fingerprint
    (sim_bridge.tasks.Task.fingerprint, written by the scenarios' collection) other than the
    task's current one. Files without a fingerprint (older collections, synthetic data) count
    as current."""
    from sim_bridge.tasks import load_task

    stale = []
    for n in names:
        path = tasks_dir / f"{n}.npz"
        if not path.exists():
            continue
        recorded = TaskData.load(path).meta.get("task_fingerprint")
        if recorded is not None and recorded != load_task(n).fingerprint():
            stale.append(n)
    return stale


def trained_model(name: str, cfg: Config, root: Path, collect: Callable[[list[str]], list[str]],
                  say: Callable[[str], None], seed: int = 0) -> ErrorModel:
    """The cached artifact models_dir/<name>.json if it was trained on the current task data and
    [training] settings (robot_stack.learning.model_cache), else collect missing task data,
    train and cache it. A cached model whose task data were deleted is used as it is. Task data
    collected from a task whose config has changed since (its `task_fingerprint` differs from
    the task's now: `stale_task_data`) is collected again, and the model retrained on it."""
    if name not in LEARNED:
        raise ValueError(f"controller {name!r} is not a learned one ({', '.join(LEARNED)})")
    path = root / cfg.string("models_dir") / f"{name}.json"
    tasks_dir = root / cfg.string("tasks_dir")
    names = [str(n) for n in cfg.get("training_tasks", type=list)]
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
    tasks = load_task_data(tasks_dir, names)
    tr = cfg.table("training")
    mt_options = tr.table("multitask", {}).to_dict()  # [training.multitask]: fit_multitask's search options

    def train() -> ErrorModel:
        say(f"{name}: training on {names}")
        if name == "multitask":
            return fit_multitask(tasks, tr.integer("n_frequencies", min=1), seed=seed, progress=say, **mt_options)
        if name == "singletask":
            which = tr.string("singletask_task")
            return fit_singletask(tasks[names.index(which)], tr.integer("n_frequencies", min=1), seed=seed,
                                  progress=say)
        if name == "offset":
            return fit_offset(tasks, seed=seed, progress=say)
        return fit_nn(tasks, n_features=tr.integer("nn_features", min=1), seed=seed, progress=say,
                      n_iter=tr.integer("nn_iter", min=1))

    used = {"multitask": ["n_frequencies"], "singletask": ["n_frequencies", "singletask_task"], "offset": [],
            "nn": ["nn_features", "nn_iter"]}[name]   # the [training] keys this fit reads
    settings = {"method": name, "seed": seed, **{k: tr.get(k) for k in used},
                **({"multitask": mt_options} if name == "multitask" and mt_options else {})}
    return trained_or_cached(path, tasks, settings, train, lambda s: say(f"{name}: {s}"))


def controller_model(name: str, cfg: Config, task: str, root: Path, collect, say,
                     seed: int = 0) -> tuple[ErrorModel, np.ndarray, bool]:
    """(model, K0, adapt) for controller `name` on `task`."""
    check_controller(name)
    if name == "nominal":
        return (*nominal_model(), False)
    if name == "ground_truth":
        return (*ground_truth_model(task, cfg.table("model").positive("load_mass_kg")), False)
    model = trained_model(name, cfg, root, collect, say, seed)
    return model, model.stacked_prior_mean(), True
