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
    """Minimise a scalar CasADi expression of x within box bounds with Ipopt.

    `hessian="exact"` (default) differentiates the objective twice by AD: on these
    problems Ipopt then converges in tens of iterations where the L-BFGS
    approximation (`"limited-memory"`, cheaper per iteration) stalls at its
    iteration limit.
    """

    def __init__(self, objective: ca.MX, x: ca.MX, max_iter: int = 300, tol: float = 1e-8,
                 hessian: str = "exact") -> None:
        if hessian not in ("exact", "limited-memory"):
            raise ValueError(f"hessian must be 'exact' or 'limited-memory', got {hessian!r}")
        opts = {"ipopt.print_level": 0, "print_time": 0, "ipopt.sb": "yes",
                "ipopt.hessian_approximation": hessian, "ipopt.max_iter": int(max_iter),
                "ipopt.tol": float(tol), "ipopt.acceptable_tol": max(float(tol), 1e-6),
                "ipopt.acceptable_iter": 10,
                # starts are good guesses (greedy search, previous step): do not push them off the bounds
                "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}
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
        status = str(stats.get("return_status", "unknown"))
        f0 = self.value(x0)
        if not np.isfinite(f) or f > f0:
            # an interior-point run can end above its start; never return worse than the start
            x, f, status = x0, f0, f"{status} (start kept)"
        return SolveResult(x=x, objective=f, status=status, iterations=int(stats.get("iter_count", -1)))
