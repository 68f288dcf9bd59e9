"""The sin + exp load tasks of the paper's Table III (Sec. IV-A) on scenario b1_z1_load.

A task is the `[sin_exp] task` file (configs/tasks/load_sin_exp.toml) with its disturbance's
(a, b) = (amplitude, exp_gain) overridden: f = a sin(-2 pi wbar z0) + b exp([z0, z0dot] . k).
The error model's inputs are z = [load z, load vz] (m, m/s). Controllers:

- nominal (e = 0), ground_truth (load_object.ground_truth_model, exact);
- multitask6 / multitask9: fit_multitask on the first `multitask_tasks` training tasks with
  E = 3 frequencies (6 features) / E = 4 plus a constant (9 features), as `robot-stack bench
  learning` sets up "multi-task (6)" and "multi-task (9)";
- nn9 / nn20: fit_nn (two tanh layers `nn_hidden`, L = 9 / 20 linear features) on the first
  `nn_tasks` training tasks.

Training data come from the nominal MPC on the scenario's [collect] sweep, cached as TaskData
in `[sin_exp] tasks_dir`, models in `models_dir`; learned models are adapted online with the
scenario's [adaptation] Kalman tuning (the same for every learned controller).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from robot_stack.learning import ErrorModel, TaskData, fit_multitask, fit_nn
from robot_stack.learning.model_cache import trained_or_cached
from robot_stack.scenarios.b1_z1.controllers import NOISE_META, noise_record, nominal_model, pooled_noise_var
from robot_stack.scenarios.b1_z1.loop import NOISE_VAR_INFO, Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1.loop_log import LoopLog
from robot_stack.scenarios.b1_z1_load.load_object import INPUT_NAMES_2D, OUTPUT_NAMES, LoadObject, ground_truth_model
from robot_stack.scenarios.b1_z1_load.load_settings import LoadScenarioSettings, SinExpSettings

CONTROLLERS = ("nominal", "ground_truth", "multitask6", "multitask9", "nn9", "nn20")
LEARNED = {"multitask6": ("multitask", 3, False), "multitask9": ("multitask", 4, True),
           "nn9": ("nn", 9, None), "nn20": ("nn", 20, None)}
# Table III's ablation: a learned name with its training-task count and (networks) hidden width,
# e.g. multitask9_t3 (the first 3 training tasks), nn20_t15_w100 (15 tasks, two layers of 100)
_ABLATION_NAME = re.compile(r"^(multitask6|multitask9|nn9|nn20)(?:_t(\d+))?(?:_w(\d+))?$")


@dataclass(frozen=True)
class LearnedSpec:
    """What a learned controller name asks for: method, size (frequencies or features), bias,
    training tasks (the first n_tasks of training_ab) and, for a network, its hidden layers."""

    method: str
    size: int
    bias: bool | None
    n_tasks: int
    hidden: tuple[int, ...] | None


def learned_spec(name: str, settings: LoadScenarioSettings) -> LearnedSpec:
    """The LearnedSpec of `name`: LEARNED's names use the config's multitask_tasks / nn_tasks and
    nn_hidden; `<name>_t<T>` trains on the first T tasks, `nn.._w<W>` two hidden layers of W.
    ValueError for another name."""
    m = _ABLATION_NAME.match(name)
    if m is None or (m.group(3) is not None and not m.group(1).startswith("nn")):
        raise ValueError(f"{name!r} is not a learned sin_exp controller ({', '.join(LEARNED)}, or one of them "
                         f"with _t<tasks> and, for nn, _w<hidden width>)")
    method, size, bias = LEARNED[m.group(1)]
    s = sin_exp_settings(settings)
    n_tasks = int(m.group(2)) if m.group(2) else (s.multitask_tasks if method == "multitask" else s.nn_tasks)
    hidden = None
    if method == "nn":
        hidden = (int(m.group(3)),) * 2 if m.group(3) else tuple(int(h) for h in s.nn_hidden)
    if n_tasks < 1 or (hidden is not None and min(hidden) < 1):
        raise ValueError(f"{name!r}: training tasks and hidden widths must be >= 1")
    return LearnedSpec(method, size, bias, n_tasks, hidden)


def task_name(ab: tuple[float, float]) -> str:
    """A file-name-safe label of the task (a, b), e.g. 'sin_exp_a6.00_b-8.00'."""
    return f"sin_exp_a{ab[0]:.2f}_b{ab[1]:.2f}"


def sin_exp_settings(settings: LoadScenarioSettings) -> SinExpSettings:
    """The [sin_exp] table (ValueError if the config has none)."""
    if settings.sin_exp is None:
        raise ValueError("the b1_z1_load config has no [sin_exp] table (the Table III protocol needs it)")
    return settings.sin_exp


def pairs(settings: LoadScenarioSettings, key: str) -> list[tuple[float, float]]:
    """[sin_exp].<key> (training_ab or test_ab) as (a, b) pairs."""
    return [(float(a), float(b)) for a, b in getattr(sin_exp_settings(settings), key)]


def task_overrides(settings: LoadScenarioSettings, ab: tuple[float, float]) -> dict:
    """The load_task / Plant overrides that set the task file's disturbance to (a, b)."""
    from sim_bridge.tasks import load_task

    base = sin_exp_settings(settings).task
    tables = load_task(base).disturbance_tables()
    if len(tables) != 1 or tables[0].string("type") != "load_force_sine_exp":
        raise ValueError(f"sin_exp.task {base!r} must have exactly one load_force_sine_exp disturbance")
    d = tables[0].to_dict()
    d["amplitude"], d["exp_gain"] = float(ab[0]), float(ab[1])
    return {"disturbances": [d]}


def until_runaway(z: np.ndarray, max_speed_m_s: float) -> int:
    """Number of leading samples before the load's speed |z[:, 1]| first exceeds max_speed_m_s.

    With b > 0 the exp([z0, z0dot] . k) force grows with the upward velocity (positive
    feedback): under the nominal MPC the load can run away (5.9 m/s on (a, b) = (-2.76,
    5.81) at 3.5 s, then MuJoCo reset the unstable simulation); samples from there on are
    not the task's error.
    """
    if not max_speed_m_s > 0:
        raise ValueError(f"max_speed_m_s must be > 0, got {max_speed_m_s}")
    fast = np.flatnonzero(np.abs(np.asarray(z, float)[:, 1]) > max_speed_m_s)
    return int(fast[0]) if fast.size else int(np.asarray(z).shape[0])


def collect(settings: LoadScenarioSettings, abs_: list[tuple[float, float]], root: Path, say: Callable[[str], None],
            seed: int = 0) -> list[TaskData]:
    """TaskData of each (a, b) under the nominal MPC on the [collect] sweep (cached files)."""
    s = sin_exp_settings(settings)
    out_dir = root / s.tasks_dir
    settle = settings.closed_loop.settle_s
    tasks = []
    for ab in abs_:
        path = out_dir / f"{task_name(ab)}.npz"
        if not path.exists() or NOISE_META not in TaskData.load(path).meta:   # none, or from an older version
            say(f"sin_exp: collecting {task_name(ab)} under the nominal MPC")
            nominal = Controller("nominal", *nominal_model(INPUT_NAMES_2D, OUTPUT_NAMES), adapt=False)
            loop = ManipulationLoop(settings, LoadObject, s.task, nominal, seed=seed,
                                    phase="collect", task_overrides=task_overrides(settings, ab))
            r = loop.run(settings.collect.duration_s, say)
            n = until_runaway(r.z, s.max_collect_speed_m_s)
            if n < r.t_s.size:
                say(f"sin_exp: {task_name(ab)}: the load ran away at t = {r.t_s[n]:.2f} s; keeping the samples before")
            keep = (r.t_s >= settle) & (np.arange(r.t_s.size) < n)
            os.makedirs(out_dir, exist_ok=True)
            TaskData(z=r.z[keep], y=r.y[keep], name=task_name(ab), t=r.t_s[keep], input_names=INPUT_NAMES_2D,
                     output_names=OUTPUT_NAMES, meta={"scenario": "b1_z1_load", "controller": "nominal",
                                                      "seed": seed, "a": ab[0], "b": ab[1],
                                                      NOISE_META: noise_record(r.y[keep], r.y_true[keep])}).save(path)
        tasks.append(TaskData.load(path))
    return tasks


def trained_model(name: str, settings: LoadScenarioSettings, root: Path, say: Callable[[str], None]) -> ErrorModel:
    """The cached model `name` of LEARNED if it was trained on the current task data and
    [sin_exp] settings (robot_stack.learning.model_cache), else collect its training tasks
    (noise seed 0), train it with the training seed ([training] seed) and cache it. A cached
    model whose task data were deleted is used as it is."""
    seed = settings.training.seed
    spec = learned_spec(name, settings)
    s = sin_exp_settings(settings)
    path = root / s.models_dir / f"{name}_seed{seed}.json"   # one cached model per training seed
    method, size, bias, n_tasks = spec.method, spec.size, spec.bias, spec.n_tasks
    training = pairs(settings, "training_ab")
    if n_tasks > len(training):
        raise ValueError(f"sin_exp: {n_tasks} training tasks asked, {len(training)} listed in training_ab")
    tasks_dir = root / s.tasks_dir
    if path.exists() and not all((tasks_dir / f"{task_name(ab)}.npz").exists() for ab in training[:n_tasks]):
        return ErrorModel.load(path)  # nothing to check it against
    tasks = collect(settings, training[:n_tasks], root, say)
    mt_options = dict(settings.training.multitask)   # the scenario's [training.multitask] (the protocol's split)

    def train() -> ErrorModel:
        say(f"sin_exp: training {name} on {[t.name for t in tasks]}")
        if method == "multitask":
            return fit_multitask(tasks, size, seed=seed, progress=say, **{"bias": bias, **mt_options})
        return fit_nn(tasks, hidden=spec.hidden, n_features=size, seed=seed, progress=say, n_iter=s.nn_iter)

    base = name.split("_")[0]
    key = {"method": base, "seed": seed, "size": size, "bias": bias,
           **({"multitask": mt_options} if method == "multitask" and mt_options else {})}
    if method != "multitask":
        key.update(nn_hidden=list(spec.hidden), nn_iter=s.nn_iter)
    if base != name:                  # an ablation name: its task count is part of the key too
        key["n_tasks"] = n_tasks
    var = pooled_noise_var(tasks)

    def train_and_note_noise() -> ErrorModel:
        model = train()
        if var is not None:
            model.info[NOISE_VAR_INFO] = var
        return model

    model = trained_or_cached(path, tasks, key, train_and_note_noise, lambda m: say(f"sin_exp: {name}: {m}"))
    if var is not None:
        model.info[NOISE_VAR_INFO] = var   # the Kalman filter's sigma_r in sigma_r_mode "true_variance"
    return model


def make_controller(name: str, settings: LoadScenarioSettings, ab: tuple[float, float], root: Path,
                    say: Callable[[str], None]) -> Controller:
    """The controller `name` on the task (a, b) (a learned model trained on first use)."""
    if name not in CONTROLLERS:
        try:
            learned_spec(name, settings)   # an ablation name
        except ValueError:
            raise ValueError(f"unknown sin_exp controller {name!r}; choose one of {', '.join(CONTROLLERS)}, or a "
                             f"learned one with _t<tasks> (and, for nn, _w<hidden width>), e.g. nn20_t15_w100") from None
    if name == "nominal":
        return Controller(name, *nominal_model(INPUT_NAMES_2D, OUTPUT_NAMES), adapt=False)
    if name == "ground_truth":
        m = settings.model.load_mass_kg
        return Controller(name, *ground_truth_model(sin_exp_settings(settings).task, m, task_overrides(settings, ab)),
                          adapt=False)
    model = trained_model(name, settings, root, say)
    return Controller(name, model, model.stacked_prior_mean(), adapt=True)


def run(settings: LoadScenarioSettings, controller: Controller, ab: tuple[float, float], duration_s: float, seed: int = 0,
        say: Callable[[str], None] | None = None) -> LoopLog:
    """One lockstep run of the sin + exp task (a, b) with `controller` (noise seed `seed`)."""
    loop = ManipulationLoop(settings, LoadObject, sin_exp_settings(settings).task, controller, seed=seed,
                            task_overrides=task_overrides(settings, ab))
    return loop.run(duration_s, say)
