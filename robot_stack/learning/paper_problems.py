"""The paper's regression problems (Sec. IV-A) as task data, for benchmarks, demos and tests.

Input locations follow a closed-loop-like trajectory: a load height that steps
between random set-points and approaches each one with a first-order response,
so every task holds set-point changes (as Eq. 3's splits require). `domain`
is the range of heights visited: about 0.3 m for a real load-carrying run
(the paper's training frequencies are learnable there), or [0, 1] sampled
uniformly (`uniform=True`), where Task 4's frequency is orthogonal to every
training frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robot_stack.learning.task_data import TaskData


@dataclass(frozen=True)
class TrajectoryOptions:
    """Set-point trajectory of the load height (every number of the problem lives here)."""

    n_samples: int = 500
    dt: float = 0.01            # s between samples
    hold_samples: int = 100     # samples between set-point changes
    response_rate: float = 0.05  # first-order approach per sample
    position_noise: float = 0.002  # m, jitter of the visited heights
    noise_std: float = 0.1      # m/s^2, measurement noise on y
    uniform: bool = False       # heights drawn i.i.d. uniform on the domain instead of a trajectory


def height_trajectory(domain: tuple[float, float], opts: TrajectoryOptions,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, z0, z0_dot): times [s], heights [m] and vertical velocities [m/s]."""
    n = opts.n_samples
    lo, hi = domain
    t = np.arange(n) * opts.dt
    if opts.uniform:
        return t, rng.uniform(lo, hi, size=n), np.zeros(n)
    setpoints = rng.uniform(lo, hi, size=n // opts.hold_samples + 1)
    z = np.empty(n)
    z[0] = setpoints[0]
    for i in range(1, n):
        z[i] = z[i - 1] + opts.response_rate * (setpoints[i // opts.hold_samples] - z[i - 1])
    z = np.clip(z + opts.position_noise * rng.normal(size=n), lo, hi)
    return t, z, np.gradient(z, opts.dt)


def sinusoid_error(name: str):
    """Problem 1: Task 1 e = -1.6; Tasks 2, 3, 4: e = 3 sin(2 pi w z), w = 2, 6, 4."""
    table = {"task1": lambda z: np.full_like(z, -1.6),
             "task2": lambda z: 3.0 * np.sin(2 * np.pi * 2.0 * z),
             "task3": lambda z: 3.0 * np.sin(2 * np.pi * 6.0 * z),
             "task4": lambda z: 3.0 * np.sin(2 * np.pi * 4.0 * z)}
    return table[name]


def sin_exp_error(a: float, b: float, omega_bar: float = -3.0, k: tuple[float, float] = (1.0, 1.0)):
    """Problem 2: e = a sin(-2 pi w_bar z0) + b exp([z0, z0_dot] . k)."""
    def e(z: np.ndarray) -> np.ndarray:
        return a * np.sin(-2 * np.pi * omega_bar * z[:, 0]) + b * np.exp(z @ np.asarray(k))
    return e


def sinusoid_tasks(domain: tuple[float, float], seed: int, opts: TrajectoryOptions = TrajectoryOptions(),
                   names: tuple[str, ...] = ("task1", "task2", "task3")) -> tuple[list[TaskData], dict]:
    """Noisy task data of Problem 1 (z = load height) and the noiseless error functions."""
    rng = np.random.default_rng(seed)
    tasks, truth = [], {}
    for name in names:
        t, z, _ = height_trajectory(domain, opts, rng)
        f = sinusoid_error(name)
        truth[name] = lambda zz, f=f: f(zz[:, 0])
        y = f(z) + opts.noise_std * rng.normal(size=z.size)
        tasks.append(TaskData(z[:, None], y, name, t=t, input_names=["load_z"], output_names=["load_acc_z"]))
    return tasks, truth


def sin_exp_parameters(n_tasks: int, seed: int) -> list[tuple[float, float]]:
    """Training (a, b) drawn uniformly from [-6, 6] x [-8, 8] (seeded)."""
    rng = np.random.default_rng(seed)
    return [(float(a), float(b)) for a, b in zip(rng.uniform(-6, 6, n_tasks), rng.uniform(-8, 8, n_tasks))]


def sin_exp_tasks(params: list[tuple[float, float]], domain: tuple[float, float], seed: int,
                  opts: TrajectoryOptions = TrajectoryOptions(), prefix: str = "ab") -> tuple[list[TaskData], dict]:
    """Noisy task data of Problem 2 (z = [load height, vertical velocity])."""
    rng = np.random.default_rng(seed)
    tasks, truth = [], {}
    for i, (a, b) in enumerate(params):
        t, z0, z0d = height_trajectory(domain, opts, rng)
        z = np.column_stack([z0, z0d])
        f = sin_exp_error(a, b)
        name = f"{prefix}{i}(a={a:.2f},b={b:.2f})"
        truth[name] = f
        tasks.append(TaskData(z, f(z) + opts.noise_std * rng.normal(size=z0.size), name, t=t,
                              input_names=["load_z", "load_vz"], output_names=["load_acc_z"]))
    return tasks, truth
