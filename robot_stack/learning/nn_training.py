"""Neural-network baseline (B6): MLP features under a Bayesian last layer, trained with Adam.

The network phi(z; theta) (two tanh hidden layers, L linear outputs) replaces the
trigonometric features in the same predictive objective (paper Eq. 3), and all
of theta, lambda and the task noises are trained jointly by Adam on the
CasADi gradient of that objective (full batch: every task, every split).
"""

from __future__ import annotations

import time
from typing import Sequence

import casadi as ca
import numpy as np

from robot_stack.learning.component_data import check_positive_int, component_data, pop_split_options
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.mlp_features import MLPFeatures
from robot_stack.learning.predictive_objective import multitask_objective
from robot_stack.learning.task_data import TaskData, check_tasks
from robot_stack.learning.trig_fitting import ProgressFn


def adam(grad_fn, x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, n_iter: int, lr: float,
         beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8,
         progress=None, every: int = 0) -> tuple[np.ndarray, float]:
    """Projected Adam: x <- clip(x - lr m_hat / (sqrt(v_hat) + eps)); returns the best iterate and its value."""
    x = x0.copy()
    m = np.zeros_like(x)
    v = np.zeros_like(x)
    best_x, best_f = x.copy(), np.inf
    for k in range(1, n_iter + 1):
        f, g = grad_fn(x)
        if not np.isfinite(f) or not np.all(np.isfinite(g)):
            break
        if f < best_f:
            best_x, best_f = x.copy(), f
        m = beta1 * m + (1 - beta1) * g
        v = beta2 * v + (1 - beta2) * g * g
        x = np.clip(x - lr * (m / (1 - beta1**k)) / (np.sqrt(v / (1 - beta2**k)) + eps), lbx, ubx)
        if progress and every and k % every == 0:
            progress(k, f)
    return best_x, float(best_f)


def fit_nn(tasks: Sequence[TaskData], hidden: tuple[int, int] = (50, 50), n_features: int = 9, seed: int = 0,
           progress: ProgressFn | None = None, n_iter: int = 2000, lr: float = 0.01,
           lam_bounds: tuple[float, float] = (1e-6, 1e4), noise_bounds: tuple[float, float] = (1e-6, 1e1),
           **split_options) -> ErrorModel:
    """Train MLP features (hidden widths, n_features = L outputs) with a Bayesian last layer."""
    tasks = check_tasks(tasks)
    n_features = check_positive_int(n_features, "n_features")
    n_iter = check_positive_int(n_iter, "n_iter")
    split_opts, rest = pop_split_options(split_options)
    if rest:
        raise ValueError(f"fit_nn: unknown options {sorted(rest)}")
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    components, infos = [], []
    for j in range(tasks[0].n_outputs):
        data = component_data(tasks, j, seed, **split_opts)
        fm = MLPFeatures(tasks[0].input_dim, tuple(hidden), n_features, seed=seed + j)
        expr, x, layout = multitask_objective(fm, data.z, data.y, data.splits)
        fg = ca.Function("objective_and_gradient", [x], [expr, ca.gradient(expr, x)])

        def grad_fn(xv, fg=fg):
            f, g = fg(xv)
            return float(f), np.asarray(g, dtype=float).ravel()

        theta0 = _input_scaled_init(fm, data.z_all)
        x0 = layout.pack(theta0, np.zeros(layout.n_lam), np.full(len(tasks), np.log(0.1)))
        lbx = layout.pack(np.full(fm.n_params, -np.inf), np.full(layout.n_lam, np.log(lam_bounds[0])),
                          np.full(len(tasks), np.log(noise_bounds[0])))
        ubx = layout.pack(np.full(fm.n_params, np.inf), np.full(layout.n_lam, np.log(lam_bounds[1])),
                          np.full(len(tasks), np.log(noise_bounds[1])))
        label = tasks[0].output_names[j]
        xb, fb = adam(grad_fn, x0, lbx, ubx, n_iter, lr,
                      progress=lambda k, f: say(f"[{label}] adam {k}/{n_iter}: objective {f:.5f}"),
                      every=max(1, n_iter // 10))
        theta, log_lam, log_s2 = layout.unpack(xb)
        components.append(ComponentModel(fm.with_params(theta), prior_var=np.exp(log_lam) * data.y_scale**2,
                                         noise_var=np.exp(log_s2) * data.y_scale**2))
        infos.append({"objective": fb})
    return ErrorModel(components, input_names=tasks[0].input_names, output_names=tasks[0].output_names,
                      task_names=[t.name for t in tasks], method="nn",
                      info={"seed": seed, "hidden": list(hidden), "n_features": n_features, "n_iter": n_iter,
                            "lr": lr, "components": infos, "train_time_s": time.perf_counter() - t0})


def _input_scaled_init(fm: MLPFeatures, z: np.ndarray) -> np.ndarray:
    """Glorot weights with the first layer scaled by 1/std(z) and biased to centre z, so tanh starts unsaturated."""
    theta = fm.get_params()
    d, h1 = fm.input_dim, fm.hidden[0]
    std = np.where(np.std(z, axis=0) > 0, np.std(z, axis=0), 1.0)
    w1 = theta[:d * h1].reshape((d, h1), order="F") / std[:, None]
    b1 = -(np.mean(z, axis=0) @ w1)
    theta = theta.copy()
    theta[:d * h1] = w1.flatten(order="F")
    theta[d * h1:d * h1 + h1] = b1
    return theta
