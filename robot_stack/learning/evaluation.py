"""Scores of a trained error model on task data: per-task training/validation NLL, RMSE."""

from __future__ import annotations

import numpy as np

from robot_stack.learning.bayes_linear import log_predictive, posterior
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.splits import block_split
from robot_stack.learning.task_data import TaskData


def task_nll(model: ErrorModel, task: TaskData, n_blocks: int = 10) -> list[tuple[float, float]]:
    """Per component, (training NLL, validation NLL): mean -log q on each half of the block split,
    the posterior computed from the training half with the task's own noise variance
    (the model's default for a task it was not trained on)."""
    train, val = block_split(task, n_blocks)
    out = []
    for j, comp in enumerate(model.components):
        noise = (comp.noise_var[model.task_names.index(task.name)]
                 if task.name in model.task_names and comp.noise_var.size == len(model.task_names)
                 else comp.default_noise_var)
        phi = comp.features.numpy(task.z)
        post = posterior(phi[train], task.y[train, j], comp.prior_var, noise, comp.prior_mean)
        scores = []
        for idx in (train, val):
            mean, var = post.predict(phi[idx], include_noise=True)
            scores.append(float(-np.mean(log_predictive(task.y[idx, j], mean, var))))
        out.append((scores[0], scores[1]))
    return out


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square difference of two arrays."""
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def adapted_scores(model: ErrorModel, stream: TaskData, test: TaskData, truth, sigma_q: float,
                   sigma_r: float | None) -> dict:
    """Adapt K on `stream` (in time order) with a Kalman filter, then score on `test`.

    Returns RMSE of the adapted mean against the noiseless error `truth(z)` and
    the mean NLL of the noisy test targets under the adapted predictive
    (noise included); both for the first component.
    """
    from robot_stack.learning.kalman_adapter import KalmanAdapter

    adapter = KalmanAdapter(model, sigma_q=sigma_q, sigma_r=sigma_r)
    adapter.update(stream.z, stream.y)
    mean, var = adapter.predict(test.z, include_noise=True)
    mean, var = mean.reshape(test.n_samples, -1)[:, 0], var.reshape(test.n_samples, -1)[:, 0]
    return {"rmse": rmse(mean, truth(test.z)),
            "nll": float(-np.mean(log_predictive(test.y[:, 0], mean, var))),
            "sigma_r": adapter.sigma_r[0]}
