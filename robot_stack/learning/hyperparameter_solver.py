"""Ipopt on a hyperparameter objective: built once, solved from many starts."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass
class SolveResult:
    x: np.ndarray
    objective: float
    status: str
    iterations: int


class HyperparameterSolver:
    """Minimise a scalar CasADi expression of x within box bounds (Ipopt, L-BFGS Hessian).

    The limited-memory Hessian keeps each iteration at one objective + gradient
    evaluation, whatever the number of data points (the objective's exact
    Hessian through a linear solve is expensive and not needed here).
    """

    def __init__(self, objective: ca.MX, x: ca.MX, max_iter: int = 300, tol: float = 1e-8) -> None:
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                "ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iter),
                "ipopt.tol": float(tol), "ipopt.acceptable_tol": max(float(tol), 1e-6),
                "ipopt.acceptable_iter": 10}
        self._solver = ca.nlpsol("hyperparameters", "ipopt", {"x": x, "f": objective}, opts)
        self._value = ca.Function("objective", [x], [objective])
        self.size = x.shape[0]

    def value(self, x: np.ndarray) -> float:
        """The objective at x."""
        return float(self._value(x))

    def values(self, xs: np.ndarray) -> np.ndarray:
        """The objective at each column of xs (size, C), in one mapped call."""
        xs = np.asarray(xs, dtype=float)
        out = self._value.map(xs.shape[1])(xs)
        return np.asarray(out, dtype=float).ravel()

    def solve(self, x0: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> SolveResult:
        x0 = np.clip(np.asarray(x0, dtype=float), lbx, ubx)
        sol = self._solver(x0=x0, lbx=lbx, ubx=ubx)
        stats = self._solver.stats()
        x = np.asarray(sol["x"], dtype=float).ravel()
        f = float(sol["f"])
        if not np.isfinite(f):
            # keep the start when Ipopt ends on a non-finite objective
            x, f = x0, self.value(x0)
        return SolveResult(x=x, objective=f, status=str(stats.get("return_status", "unknown")),
                           iterations=int(stats.get("iter_count", -1)))
