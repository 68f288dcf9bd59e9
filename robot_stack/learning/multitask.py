"""Multi-task training of trigonometric error models (paper Sec. II-A, Eq. 3) and the offset baseline.

`fit_multitask` learns, per error component, E shared frequencies, the prior
variances lambda of K and one noise variance per task by minimising the mean
negative log posterior predictive over each task's validation split (the
posterior from its training split), with Ipopt; the frequency search is
`trig_fitting.search_frequencies`. `fit_offset` is the same objective with the
single constant feature (offset-free MPC, baseline B3).
"""

from __future__ import annotations

import time
from typing import Sequence

import numpy as np

from robot_stack.learning.component_data import check_positive_int, component_data, pop_split_options
from robot_stack.learning.constant_features import ConstantFeatures
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.hyperparameter_solver import HyperparameterSolver
from robot_stack.learning.predictive_objective import multitask_objective
from robot_stack.learning.task_data import TaskData, check_tasks
from robot_stack.learning.trig_fitting import ProgressFn, TrigSearchOptions, lam_map, search_frequencies

def fit_multitask(tasks: Sequence[TaskData], n_frequencies: int, seed: int = 0,
                  progress: ProgressFn | None = None, **options) -> ErrorModel:
    """Train one trigonometric model per error component on several tasks.

    Options: split (n_blocks=10, few_shot_sizes=(2, 5, 10), few_shot_weight=0.0: Eq. 3;
    > 0 adds few-shot splits)
    and search (`TrigSearchOptions`: n_restarts, bias, tie_lambda, max_cycles,
    grid_per_cycle, n_random_candidates, spectral_scale, max_iter, polish_iter,
    tol, lam_bounds, noise_bounds). `progress` receives one line per step.
    """
    tasks = check_tasks(tasks)
    n_frequencies = check_positive_int(n_frequencies, "n_frequencies")
    split_opts, search_opts = pop_split_options(options)
    opts = TrigSearchOptions(**search_opts)
    t0 = time.perf_counter()
    components, infos = [], []
    names = tasks[0].output_names
    for j in range(tasks[0].n_outputs):
        data = component_data(tasks, j, seed, **split_opts)

        def builder(fm, lmap, data=data):
            return multitask_objective(fm, data.z, data.y, data.splits, lam_map=lmap)

        fm, log_lam, log_s2, info = search_frequencies(
            builder, data.z_all, n_frequencies, len(tasks), seed, opts, progress, label=f"[{names[j]}] ")
        lam = lam_map(n_frequencies, opts.tie_lambda, opts.bias) @ np.exp(log_lam)
        components.append(ComponentModel(fm, prior_var=lam * data.y_scale**2,
                                         noise_var=np.exp(log_s2) * data.y_scale**2))
        infos.append(info)
    return ErrorModel(components, input_names=tasks[0].input_names, output_names=names,
                      task_names=[t.name for t in tasks], method="multitask",
                      info={"seed": seed, "n_frequencies": n_frequencies, "options": options,
                            "components": infos, "train_time_s": time.perf_counter() - t0})


def fit_offset(tasks: Sequence[TaskData], seed: int = 0, progress: ProgressFn | None = None,
               max_iter: int = 200, tol: float = 1e-8, lam_bounds: tuple[float, float] = (1e-8, 1e4),
               noise_bounds: tuple[float, float] = (1e-8, 1e1), **split_options) -> ErrorModel:
    """The constant-feature model e = K (an adaptive offset) with lambda and task noises from Eq. 3."""
    tasks = check_tasks(tasks)
    split_opts, rest = pop_split_options(split_options)
    if rest:
        raise ValueError(f"fit_offset: unknown options {sorted(rest)}")
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    components = []
    for j in range(tasks[0].n_outputs):
        data = component_data(tasks, j, seed, **split_opts)
        fm = ConstantFeatures(tasks[0].input_dim)
        expr, x, layout = multitask_objective(fm, data.z, data.y, data.splits)
        solver = HyperparameterSolver(expr, x, max_iter=max_iter, tol=tol)
        lbx = layout.pack([], np.log([lam_bounds[0]]), np.full(len(tasks), np.log(noise_bounds[0])))
        ubx = layout.pack([], np.log([lam_bounds[1]]), np.full(len(tasks), np.log(noise_bounds[1])))
        res = solver.solve(layout.pack([], [0.0], np.full(len(tasks), np.log(0.1))), lbx, ubx)
        _, log_lam, log_s2 = layout.unpack(res.x)
        say(f"[{tasks[0].output_names[j]}] offset: objective {res.objective:.5f}, {res.status}")
        components.append(ComponentModel(fm, prior_var=np.exp(log_lam) * data.y_scale**2,
                                         noise_var=np.exp(log_s2) * data.y_scale**2))
    return ErrorModel(components, input_names=tasks[0].input_names, output_names=tasks[0].output_names,
                      task_names=[t.name for t in tasks], method="offset",
                      info={"seed": seed, "train_time_s": time.perf_counter() - t0})
