"""Single-task baseline (B4): the trigonometric model with hyperparameters from one task's
marginal likelihood (sparse-spectrum GP, Lazaro-Gredilla et al. 2010).

Same features and frequency search as `fit_multitask`, but the objective is the
evidence -(1/N) log p(y | Omega, lambda, sigma) of all the task's samples, and by
default the sin and cos of one frequency share one prior variance, as in SSGP.
"""

from __future__ import annotations

import time

import numpy as np

from robot_stack.learning.component_data import check_positive_int, component_data
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.predictive_objective import marginal_likelihood_objective
from robot_stack.learning.task_data import TaskData, check_tasks
from robot_stack.learning.trig_fitting import ProgressFn, TrigSearchOptions, lam_map, search_frequencies


def fit_singletask(task: TaskData, n_frequencies: int, seed: int = 0,
                   progress: ProgressFn | None = None, **options) -> ErrorModel:
    """Train one trigonometric model per error component on a single task by marginal likelihood.

    Options are those of `TrigSearchOptions` (tie_lambda defaults to True here).
    """
    if not isinstance(task, TaskData):
        raise ValueError(f"task must be one TaskData, got {type(task).__name__}")
    tasks = check_tasks([task], "task")
    n_frequencies = check_positive_int(n_frequencies, "n_frequencies")
    options = dict(options)
    options.setdefault("tie_lambda", True)
    opts = TrigSearchOptions(**options)
    t0 = time.perf_counter()
    components, infos = [], []
    for j in range(task.n_outputs):
        data = component_data(tasks, j, seed)

        def builder(fm, lmap, data=data):
            return marginal_likelihood_objective(fm, data.z[0], data.y[0], lam_map=lmap)

        fm, log_lam, log_s2, info = search_frequencies(
            builder, data.z_all, n_frequencies, 1, seed, opts, progress, label=f"[{task.output_names[j]}] ")
        lam = lam_map(n_frequencies, opts.tie_lambda, opts.bias) @ np.exp(log_lam)
        components.append(ComponentModel(fm, prior_var=lam * data.y_scale**2,
                                         noise_var=np.exp(log_s2) * data.y_scale**2))
        infos.append(info)
    return ErrorModel(components, input_names=task.input_names, output_names=task.output_names,
                      task_names=[task.name], method="singletask",
                      info={"seed": seed, "n_frequencies": n_frequencies, "options": options,
                            "components": infos, "train_time_s": time.perf_counter() - t0})
