"""The sin + exp load tasks of the paper's Table III (Sec. IV-A) on scenario b1_z1_load.

A task is the `[sin_exp] task` file (configs/tasks/load_sin_exp.toml) with its disturbance's
(a, b) = (amplitude, exp_gain) overridden: f = a sin(-2 pi wbar z0) + b exp([z0, z0dot] . k).
The error model's inputs are z = [load z, load vz] (m, m/s). Controllers:

- nominal (e = 0), ground_truth (controllers.ground_truth_model, exact);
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

import json
import os
from pathlib import Path
from typing import Callable

import numpy as np

from robot_stack.config import Config
from robot_stack.learning import ErrorModel, TaskData, fit_multitask, fit_nn
from robot_stack.learning.model_cache import trained_or_cached
from robot_stack.scenarios.b1_z1_load.controllers import INPUT_NAMES_2D, OUTPUT_NAMES, ground_truth_model, nominal_model

CONTROLLERS = ("nominal", "ground_truth", "multitask6", "multitask9", "nn9", "nn20")
LEARNED = {"multitask6": ("multitask", 3, False), "multitask9": ("multitask", 4, True),
           "nn9": ("nn", 9, None), "nn20": ("nn", 20, None)}


def task_name(ab: tuple[float, float]) -> str:
    """A file-name-safe label of the task (a, b), e.g. 'sin_exp_a6.00_b-8.00'."""
    return f"sin_exp_a{ab[0]:.2f}_b{ab[1]:.2f}"


def pairs(cfg: Config, key: str) -> list[tuple[float, float]]:
    """[sin_exp].<key> as (a, b) pairs (ValueError naming the key if malformed)."""
    rows = cfg.table("sin_exp").get(key, type=list)
    if not rows or any(not isinstance(r, list) or len(r) != 2 for r in rows):
        raise ValueError(f"sin_exp.{key} must be a non-empty list of [a, b] rows")
    return [(float(r[0]), float(r[1])) for r in rows]


def task_overrides(cfg: Config, ab: tuple[float, float]) -> dict:
    """The load_task / Plant overrides that set the task file's disturbance to (a, b)."""
    from sim_bridge.tasks import load_task

    base = cfg.table("sin_exp").string("task")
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


def collect(cfg: Config, abs_: list[tuple[float, float]], root: Path, say: Callable[[str], None],
            seed: int = 0) -> list[TaskData]:
    """TaskData of each (a, b) under the nominal MPC on the [collect] sweep (cached files)."""
    from robot_stack.scenarios.b1_z1_load.closed_loop import run_loop

    out_dir = root / cfg.table("sin_exp").string("tasks_dir")
    c = cfg.table("collect")
    sweep_cfg = cfg.with_overrides([f"closed_loop.height_reference={json.dumps(c.get('height_reference', type=list))}"])
    settle = cfg.table("closed_loop").number("settle_s", min=0.0)
    tasks = []
    for ab in abs_:
        path = out_dir / f"{task_name(ab)}.npz"
        if not path.exists():
            say(f"sin_exp: collecting {task_name(ab)} under the nominal MPC")
            model, k0 = nominal_model(INPUT_NAMES_2D)
            r = run_loop(sweep_cfg, cfg.table("sin_exp").string("task"), model, k0, False, c.positive("duration_s"),
                         seed=seed, progress=say, task_overrides=task_overrides(cfg, ab))
            n = until_runaway(r.z, cfg.table("sin_exp").positive("max_collect_speed_m_s"))
            if n < r.t.size:
                say(f"sin_exp: {task_name(ab)}: the load ran away at t = {r.t[n]:.2f} s; keeping the samples before")
            keep = (r.t >= settle) & (np.arange(r.t.size) < n)
            os.makedirs(out_dir, exist_ok=True)
            TaskData(z=r.z[keep], y=r.y[keep], name=task_name(ab), t=r.t[keep], input_names=INPUT_NAMES_2D,
                     output_names=OUTPUT_NAMES, meta={"scenario": "b1_z1_load", "controller": "nominal",
                                                      "seed": seed, "a": ab[0], "b": ab[1]}).save(path)
        tasks.append(TaskData.load(path))
    return tasks


def trained_model(name: str, cfg: Config, root: Path, say: Callable[[str], None], seed: int = 0) -> ErrorModel:
    """The cached model `name` of LEARNED if it was trained on the current task data and
    [sin_exp] settings (robot_stack.learning.model_cache), else collect its training tasks,
    train and cache it. A cached model whose task data were deleted is used as it is."""
    if name not in LEARNED:
        raise ValueError(f"{name!r} is not a learned sin_exp controller ({', '.join(LEARNED)})")
    s = cfg.table("sin_exp")
    path = root / s.string("models_dir") / f"{name}.json"
    method, size, bias = LEARNED[name]
    n_tasks = s.integer("multitask_tasks" if method == "multitask" else "nn_tasks", min=1)
    training = pairs(cfg, "training_ab")
    if n_tasks > len(training):
        raise ValueError(f"sin_exp: {n_tasks} training tasks asked, {len(training)} listed in training_ab")
    tasks_dir = root / s.string("tasks_dir")
    if path.exists() and not all((tasks_dir / f"{task_name(ab)}.npz").exists() for ab in training[:n_tasks]):
        return ErrorModel.load(path)  # nothing to check it against
    tasks = collect(cfg, training[:n_tasks], root, say, seed)

    def train() -> ErrorModel:
        say(f"sin_exp: training {name} on {[t.name for t in tasks]}")
        if method == "multitask":
            return fit_multitask(tasks, size, seed=seed, progress=say, bias=bias)
        hidden = tuple(int(h) for h in s.get("nn_hidden", type=list))
        return fit_nn(tasks, hidden=hidden, n_features=size, seed=seed, progress=say,
                      n_iter=s.integer("nn_iter", min=1))

    settings = {"method": name, "seed": seed, "size": size, "bias": bias}
    if method != "multitask":
        settings.update(nn_hidden=s.get("nn_hidden", type=list), nn_iter=s.integer("nn_iter", min=1))
    return trained_or_cached(path, tasks, settings, train, lambda m: say(f"sin_exp: {name}: {m}"))


def controller_model(name: str, cfg: Config, ab: tuple[float, float], root: Path, say: Callable[[str], None],
                     seed: int = 0) -> tuple[ErrorModel, np.ndarray, bool]:
    """(model, K0, adapt) of controller `name` on the task (a, b)."""
    if name not in CONTROLLERS:
        raise ValueError(f"unknown sin_exp controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    if name == "nominal":
        return (*nominal_model(INPUT_NAMES_2D), False)
    if name == "ground_truth":
        m = cfg.table("model").positive("load_mass_kg")
        return (*ground_truth_model(cfg.table("sin_exp").string("task"), m, task_overrides(cfg, ab)), False)
    model = trained_model(name, cfg, root, say, seed)
    return model, model.stacked_prior_mean(), True
