"""A plain RK4 plant simulator for closed-loop tests (numpy, independent of the MPC's CasADi model)."""

from __future__ import annotations

from typing import Callable

import numpy as np

Dynamics = Callable[[np.ndarray, np.ndarray], np.ndarray]


def rk4_simulate(f: Dynamics, x: np.ndarray, u: np.ndarray, duration_s: float, substeps: int) -> np.ndarray:
    """Integrate x_dot = f(x, u) over duration_s with `substeps` RK4 steps, u held constant."""
    if substeps < 1 or not duration_s > 0:
        raise ValueError("substeps must be >= 1 and duration_s > 0")
    h = duration_s / substeps
    x = np.asarray(x, dtype=float).copy()
    for _ in range(substeps):
        k1 = f(x, u)
        k2 = f(x + 0.5 * h * k1, u)
        k3 = f(x + 0.5 * h * k2, u)
        k4 = f(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x
