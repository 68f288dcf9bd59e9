"""Per-stage constraint back-off of an RTI MPC from the error model's coefficient covariance.

A soft row c(x_k) + b_k <= c_max of an `Ocp` whose b_k is a per-stage parameter block is made
cautious by setting b_k = min(beta * std(c(x_k)), b_max) before each preparation: std from the zero-order
propagation of Cov(K) = P along the solver's current iterate (`HorizonPropagation`, with the
stage parameters as they are set for this tick), beta = Phi^-1(level). P is an input of the
propagation's CasADi Function and b_k a parameter value, so a new P recompiles nothing. The
std is the open-loop one (no feedback over the horizon): through an integrator it grows with
the stage, so `max_backoff` b_max (default none) keeps a broad prior P from moving the bound
arbitrarily far.

    backoff = StageBackoff(ocp, ocp.x[12], "stop_backoff", level=0.95, covariance=lambda: adapter.cov)
    ...set the tick's parameters...
    backoff.update(solver)        # writes b_k (N+1 stages) into the solver's parameter block
    plan = solver.step(x0)
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

import casadi as ca

from robot_stack.models.numeric_function import NumericFunction
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.uncertainty_propagation import (JOINT, HorizonPropagation, backoff, beta_from_chance,
                                                     pack_covariance, unpack_covariance)


class StageBackoff:
    """beta * std of one constrained quantity per stage, written into an OCP parameter block of size 1."""

    def __init__(self, ocp: Ocp, constrained: Any, parameter: str, level: float, mode: str = JOINT,
                 covariance: Callable[[], Sequence[np.ndarray]] | None = None, max_backoff: float = np.inf) -> None:
        """constrained: c(x, p), a scalar expression of the OCP's x (and parameters); parameter: the
        name of its back-off block (size 1, per stage); level in (0, 1); covariance: a function
        giving the per-component blocks P^j of Cov(K) (default: the error models' prior variances);
        max_backoff: the largest back-off (units of c; inf: none)."""
        block = ocp.parameter_block(parameter)
        if block.size != 1:
            raise ValueError(f"the back-off parameter {parameter!r} must have size 1, got {block.size}")
        self.propagation = HorizonPropagation(ocp, constrained, mode=mode)
        if self.propagation.n_c != 1:
            raise ValueError("StageBackoff takes one constrained quantity")
        F = self.propagation.function
        # std only, expanded to scalar operations, on numpy buffers (X, U, p, P; Sigma_0 = 0)
        inputs = F.mx_in()
        self._std = NumericFunction(ca.Function(f"{ocp.name}_backoff_std", inputs[:4],
                                                [F(*inputs[:4], ca.MX.zeros(ocp.nx, ocp.nx))[2]]).expand())
        # Var(e) at stage 0, phi(z_0)' P phi(z_0) per error component (for the record)
        x, u, p = ocp.x, ocp.u, ocp.p
        P_sym = ca.SX.sym("P", sum(n * n for n in self.propagation.cov_sizes))
        feats = [f for t in ocp.error_terms for f in t.model.casadi_features(t.z)]
        blocks = ca.diagsplit(unpack_covariance(P_sym, self.propagation.cov_sizes),
                              np.cumsum([0] + self.propagation.cov_sizes).tolist())
        var = ca.vertcat(*[ca.mtimes([f.T, B, f]) for f, B in zip(feats, blocks, strict=True)])
        self._var_e = NumericFunction(ca.Function(f"{ocp.name}_error_var", [x, u, p, P_sym], [var]))
        self.error_var = np.zeros(len(feats))   # of the last update, squared units of e
        if not float(max_backoff) >= 0:
            raise ValueError(f"max_backoff must be >= 0 (inf: none), got {max_backoff}")
        self.max_backoff = float(max_backoff)
        self.parameter = parameter
        self.level = float(level)
        self.beta = beta_from_chance(level)
        prior = [np.diag(c.prior_var).astype(float) for t in ocp.error_terms for c in t.model.components]
        self.covariance: Callable[[], Sequence[np.ndarray]] = covariance or (lambda: prior)
        self.std = np.zeros(self.propagation.N + 1)   # of the last update, units of c

    def compute(self, solver) -> np.ndarray:
        """(N+1,) back-off min(beta * std_k, max_backoff) at the solver's iterate and stage parameters (units of c)."""
        X, U, _ = solver.layout.split(solver.w)
        # column-major (n_x, N+1), (n_u, N), (n_p, N+1): the row-major X, U and the flat parameters
        P = pack_covariance(self.covariance())
        (std,) = self._std(X.ravel(), U.ravel(), solver.parameters.ravel(order="F"), P)
        self.std = np.maximum(std, 0.0)
        (self.error_var,) = self._var_e(X[0], U[0], solver.parameters[:, 0], P)
        return np.minimum(backoff(self.beta, self.std), self.max_backoff)

    def update(self, solver) -> np.ndarray:
        """compute, then set it as the solver's back-off parameter on every stage; returns it."""
        b = self.compute(solver)
        solver.set_parameter(self.parameter, b.reshape(-1, 1))
        return b


def constant_covariance(ocp: Ocp, variance: float) -> list[np.ndarray]:
    """variance * I per component of every error term: for a model of one constant feature
    (the nominal model), Var(e) = variance at every stage (squared units of e)."""
    v = float(variance)
    if not np.isfinite(v) or v < 0:
        raise ValueError(f"variance must be finite and >= 0, got {variance}")
    return [v * np.eye(s) for t in ocp.error_terms for s in t.model.feature_sizes]
