"""The optimal control problem, described declaratively (in the spirit of acados' AcadosOcp).

An `Ocp` holds CasADi SX symbols for the state `x`, the input `u` and named
parameter blocks (`parameter(name, size)`), and the expressions built from them:

- continuous dynamics  x_dot = f_n(x, u, p) + B_e e_hat(z; K), where e_hat is an
  `ErrorModel`'s mean (its CasADi features times the parameter block K) and z a
  selection of state / input entries named after the model's inputs;
- least-squares stage and terminal costs 0.5 * sum_i w_i r_i^2 (residuals r and
  weights w may depend on parameters, so references and weights are parameter
  values, never recompilations); the stage cost is integrated, i.e. multiplied by
  the shooting interval dt;
- box bounds on named states / inputs and general path constraints
  lb <= h(x, u, p) <= ub, each hard or soft; a soft row gets a slack s >= 0
  (lb - s <= h <= ub + s) priced l1 * s + 0.5 * l2 * s^2, so the QP is always
  feasible; hard terminal constraints lb <= h_N(x_N, p) <= ub;
- the horizon: N intervals over T seconds, RK4 with `integrator_steps` sub-steps;
  `expand` chooses scalar (True) or matrix-valued (False) stage functions.

Soft constraints apply on stages 0..N-1 (their slacks are extra inputs of the
stage; the QP back-end HPIPM as shipped in CasADi allows no input at stage N).
Hard state bounds apply on stages 1..N (x_0 is fixed to the measurement).

The solver (`RTISolver`) is built from a finished `Ocp`; the `Ocp` itself holds no
numbers that change at run time except parameter defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import casadi as ca
import numpy as np

from robot_stack.learning.error_model import ErrorModel

INTEGRATORS = ("rk4",)


@dataclass
class ParameterBlock:
    """A named block of the per-stage parameter vector p: p[offset:offset+size]."""

    name: str
    symbol: ca.SX
    offset: int
    default: np.ndarray

    @property
    def size(self) -> int:
        return int(self.symbol.shape[0])


@dataclass
class ConstraintRows:
    """lb <= expr <= ub on every stage 0..N-1 (hard) or with slacks priced l1, l2 (soft):
    one slack per row, or (shared_slack) one slack for the whole block, its largest violation."""

    name: str
    expr: ca.SX
    lb: np.ndarray
    ub: np.ndarray
    soft: bool
    l1: np.ndarray
    l2: np.ndarray
    shared_slack: bool = False

    @property
    def size(self) -> int:
        return int(self.expr.shape[0])


@dataclass
class ErrorModelTerm:
    """B_e e_hat(z; K): the learned part of the dynamics."""

    model: ErrorModel
    B_e: np.ndarray
    z: ca.SX
    parameter: str


class Ocp:
    """A multiple-shooting OCP with a learned error term; see the module docstring."""

    def __init__(self, name: str, state_names: Sequence[str], input_names: Sequence[str]) -> None:
        if not name.isidentifier():
            raise ValueError(f"name must be a C identifier (used for generated code), got {name!r}")
        for what, names in (("state_names", state_names), ("input_names", input_names)):
            if len(names) == 0:
                raise ValueError(f"{what} must not be empty")
            if len(set(names)) != len(names):
                raise ValueError(f"{what} has duplicates: {list(names)}")
        if set(state_names) & set(input_names):
            raise ValueError(f"names used for both a state and an input: {set(state_names) & set(input_names)}")
        self.name = name
        self.state_names = list(state_names)
        self.input_names = list(input_names)
        self.x = ca.SX.sym("x", len(state_names))
        self.u = ca.SX.sym("u", len(input_names))
        self._blocks: list[ParameterBlock] = []
        self.f_expl: ca.SX | None = None
        self.error_terms: list[ErrorModelTerm] = []
        self.stage_residual: ca.SX | None = None
        self.stage_weights: ca.SX | None = None
        self.terminal_residual: ca.SX | None = None
        self.terminal_weights: ca.SX | None = None
        self.constraints: list[ConstraintRows] = []
        self.terminal_constraints: list[ConstraintRows] = []
        self.lbu = np.full(self.nu, -math.inf)
        self.ubu = np.full(self.nu, math.inf)
        self.lbx = np.full(self.nx, -math.inf)
        self.ubx = np.full(self.nx, math.inf)
        self.N = 20
        self.T = 1.0
        self.integrator = "rk4"
        self.integrator_steps = 1
        # True: every stage function is expanded to scalar operations (fastest for small
        # models). False: RK4 and its sensitivities stay matrix operations around a scalar
        # function of the dynamics and its Jacobians (much smaller C for large dense models).
        self.expand = True

    # -- sizes and symbols --------------------------------------------------------
    @property
    def nx(self) -> int:
        return len(self.state_names)

    @property
    def nu(self) -> int:
        return len(self.input_names)

    @property
    def n_parameters(self) -> int:
        return sum(b.size for b in self._blocks)

    @property
    def p(self) -> ca.SX:
        """The per-stage parameter vector (all blocks stacked in declaration order)."""
        return ca.vertcat(*[b.symbol for b in self._blocks]) if self._blocks else ca.SX(0, 1)

    @property
    def parameter_blocks(self) -> list[ParameterBlock]:
        return list(self._blocks)

    def parameter_block(self, name: str) -> ParameterBlock:
        for b in self._blocks:
            if b.name == name:
                return b
        raise KeyError(f"OCP {self.name!r} has no parameter {name!r}; it has {[b.name for b in self._blocks]}")

    def default_parameters(self) -> np.ndarray:
        """The per-stage parameter vector filled with the declared defaults."""
        return np.concatenate([b.default for b in self._blocks]) if self._blocks else np.zeros(0)

    def parameter(self, name: str, size: int, default: Sequence[float] | float | None = None) -> ca.SX:
        """Declare a parameter block (per stage) and return its symbol (size, 1)."""
        if any(b.name == name for b in self._blocks):
            raise ValueError(f"parameter {name!r} is already declared")
        if int(size) < 1:
            raise ValueError(f"parameter {name!r}: size must be >= 1, got {size}")
        d = np.zeros(size) if default is None else np.broadcast_to(np.asarray(default, float), (size,)).copy()
        if not np.all(np.isfinite(d)):
            raise ValueError(f"parameter {name!r}: default must be finite")
        sym = ca.SX.sym(name, int(size))
        self._blocks.append(ParameterBlock(name, sym, self.n_parameters, d))
        return sym

    def state(self, name: str) -> ca.SX:
        return self.x[self._index(name, self.state_names, "state")]

    def input(self, name: str) -> ca.SX:
        return self.u[self._index(name, self.input_names, "input")]

    def variable(self, name: str) -> ca.SX:
        """A state or input entry by name."""
        if name in self.state_names:
            return self.state(name)
        if name in self.input_names:
            return self.input(name)
        raise KeyError(f"{name!r} is neither a state {self.state_names} nor an input {self.input_names}")

    @staticmethod
    def _index(name: str, names: list[str], what: str) -> int:
        if name not in names:
            raise KeyError(f"no {what} named {name!r}; {what}s are {names}")
        return names.index(name)

    # -- model -----------------------------------------------------------------
    def set_dynamics(self, f_expl: ca.SX) -> None:
        """Nominal continuous dynamics x_dot = f_n(x, u, p), a column of nx entries."""
        f_expl = ca.SX(f_expl)
        if f_expl.shape != (self.nx, 1):
            raise ValueError(f"f_expl must have shape ({self.nx}, 1), got {f_expl.shape}")
        self.f_expl = f_expl

    def add_error_model(self, model: ErrorModel, target_states: Sequence[str] | None = None,
                        B_e: np.ndarray | None = None, z_names: Sequence[str] | None = None,
                        parameter: str = "K") -> ca.SX:
        """Add B_e e_hat(z; K) to the dynamics; returns the new parameter block K (n_parameters, 1).

        B_e is either given (nx, n_e) or built from `target_states` (component j of
        the error is added to the derivative of state target_states[j]). z is built
        from `z_names` (default: the model's input names), each a state or input.
        K defaults to the model's stacked prior mean.
        """
        n_e = model.n_outputs
        if (B_e is None) == (target_states is None):
            raise ValueError("give exactly one of target_states and B_e")
        if B_e is None:
            if len(target_states) != n_e:
                raise ValueError(f"target_states needs {n_e} names (one per error component)")
            B_e = np.zeros((self.nx, n_e))
            for j, s in enumerate(target_states):
                B_e[self._index(s, self.state_names, "state"), j] = 1.0
        B_e = np.asarray(B_e, dtype=float)
        if B_e.shape != (self.nx, n_e):
            raise ValueError(f"B_e must have shape ({self.nx}, {n_e}), got {B_e.shape}")
        names = list(model.input_names if z_names is None else z_names)
        if len(names) != model.input_dim:
            raise ValueError(f"z_names needs {model.input_dim} entries, got {names}")
        z = ca.vertcat(*[self.variable(n) for n in names])
        k = self.parameter(parameter, model.n_parameters, model.stacked_prior_mean())
        self.error_terms.append(ErrorModelTerm(model, B_e, z, parameter))
        return k

    def dynamics(self) -> ca.SX:
        """The full continuous dynamics f_n + sum of B_e e_hat (requires set_dynamics)."""
        if self.f_expl is None:
            raise ValueError(f"OCP {self.name!r}: call set_dynamics first")
        f = self.f_expl
        for term in self.error_terms:
            k = self.parameter_block(term.parameter).symbol
            f = f + ca.mtimes(ca.DM(term.B_e), term.model.casadi_mean(term.z, k))
        return f

    # -- costs -------------------------------------------------------------------
    def set_stage_cost(self, residual: ca.SX, weights: ca.SX | Sequence[float]) -> None:
        """Stage cost dt * 0.5 * sum_i w_i r_i(x, u, p)^2; weights (nr,) numbers or an SX of p."""
        self.stage_residual, self.stage_weights = self._check_cost(residual, weights, "stage")

    def set_terminal_cost(self, residual: ca.SX, weights: ca.SX | Sequence[float]) -> None:
        """Terminal cost 0.5 * sum_i w_i r_i(x_N, p)^2 (must not depend on u)."""
        r, w = self._check_cost(residual, weights, "terminal")
        if ca.depends_on(r, self.u):
            raise ValueError("the terminal residual must not depend on the input u")
        self.terminal_residual, self.terminal_weights = r, w

    def _check_cost(self, residual, weights, what: str) -> tuple[ca.SX, ca.SX]:
        r = ca.SX(residual)
        if r.shape[1] != 1 or r.shape[0] < 1:
            raise ValueError(f"{what} residual must be a column, got {r.shape}")
        w = ca.SX(weights) if isinstance(weights, ca.SX) else ca.SX(ca.DM(np.asarray(weights, float)))
        if w.shape != r.shape:
            raise ValueError(f"{what} weights must have shape {r.shape} (one per residual), got {w.shape}")
        if ca.depends_on(w, ca.vertcat(self.x, self.u)):
            raise ValueError(f"{what} weights may depend on parameters only (Gauss-Newton Hessian)")
        return r, w

    # -- constraints -----------------------------------------------------------------
    def bound_inputs(self, names: Sequence[str], lb: Sequence[float], ub: Sequence[float],
                     soft: bool = False, l1: float | Sequence[float] = 0.0,
                     l2: float | Sequence[float] = 0.0, shared_slack: bool = False) -> None:
        """lb <= u[names] <= ub (hard: QP box bounds; soft: slack rows, see add_constraint)."""
        self._bound(names, lb, ub, soft, l1, l2, self.input_names, self.lbu, self.ubu, "input", shared_slack)

    def bound_states(self, names: Sequence[str], lb: Sequence[float], ub: Sequence[float],
                     soft: bool = False, l1: float | Sequence[float] = 0.0,
                     l2: float | Sequence[float] = 0.0, shared_slack: bool = False) -> None:
        """lb <= x[names] <= ub (hard: QP box bounds on stages 1..N; soft: slack rows on 0..N-1)."""
        self._bound(names, lb, ub, soft, l1, l2, self.state_names, self.lbx, self.ubx, "state", shared_slack)

    def _bound(self, names, lb, ub, soft, l1, l2, all_names, lo, hi, what, shared_slack=False) -> None:
        names = list(names)
        lb = np.broadcast_to(np.asarray(lb, float), (len(names),))
        ub = np.broadcast_to(np.asarray(ub, float), (len(names),))
        idx = [self._index(n, all_names, what) for n in names]
        if soft:
            sym = self.x if what == "state" else self.u
            self.add_constraint(ca.vertcat(*[sym[i] for i in idx]), lb, ub, soft=True, l1=l1, l2=l2,
                                name=f"{what}_bounds_{'_'.join(names)}", shared_slack=shared_slack)
            return
        if np.any(lb > ub):
            raise ValueError(f"{what} bounds: lb > ub for {names}")
        lo[idx] = lb
        hi[idx] = ub

    def add_constraint(self, expr: ca.SX, lb: Sequence[float] | float, ub: Sequence[float] | float,
                       soft: bool = False, l1: float | Sequence[float] = 0.0,
                       l2: float | Sequence[float] = 0.0, name: str = "", shared_slack: bool = False) -> None:
        """Path constraint lb <= h(x, u, p) <= ub on stages 0..N-1; soft rows priced l1 s + 0.5 l2 s^2
        with one slack s >= 0 per row, or with `shared_slack` one for the block (then s is the
        block's largest violation, l1 and l2 scalars: one QP variable instead of one per row)."""
        rows = self._rows(expr, lb, ub, soft, l1, l2, name or f"h{len(self.constraints)}")
        if shared_slack:
            if not soft:
                raise ValueError(f"constraint {rows.name!r}: shared_slack needs soft=True")
            if np.ptp(rows.l1) > 0 or np.ptp(rows.l2) > 0:
                raise ValueError(f"constraint {rows.name!r}: a shared slack needs one l1 and one l2 for the block")
            rows.shared_slack = True
        self.constraints.append(rows)

    def add_terminal_constraint(self, expr: ca.SX, lb: Sequence[float] | float,
                                ub: Sequence[float] | float, name: str = "") -> None:
        """Hard terminal constraint lb <= h_N(x_N, p) <= ub."""
        rows = self._rows(expr, lb, ub, False, 0.0, 0.0, name or f"hN{len(self.terminal_constraints)}")
        if ca.depends_on(rows.expr, self.u):
            raise ValueError("a terminal constraint must not depend on the input u")
        self.terminal_constraints.append(rows)

    def _rows(self, expr, lb, ub, soft, l1, l2, name) -> ConstraintRows:
        e = ca.SX(expr)
        if e.shape[1] != 1 or e.shape[0] < 1:
            raise ValueError(f"constraint {name!r} must be a column, got {e.shape}")
        n = e.shape[0]
        lb = np.broadcast_to(np.asarray(lb, float), (n,)).copy()
        ub = np.broadcast_to(np.asarray(ub, float), (n,)).copy()
        l1 = np.broadcast_to(np.asarray(l1, float), (n,)).copy()
        l2 = np.broadcast_to(np.asarray(l2, float), (n,)).copy()
        if np.any(np.isnan(lb)) or np.any(np.isnan(ub)) or np.any(lb > ub):
            raise ValueError(f"constraint {name!r}: bounds must satisfy lb <= ub (no NaN)")
        if soft:
            if np.any(l1 < 0) or np.any(l2 < 0) or np.any(l1 + l2 <= 0):
                raise ValueError(f"soft constraint {name!r}: l1, l2 must be >= 0 and not both 0")
            if not np.all(np.isfinite(lb) | np.isfinite(ub)):
                raise ValueError(f"soft constraint {name!r}: every row needs a finite bound")
        return ConstraintRows(name, e, lb, ub, bool(soft), l1, l2)

    # -- checks ------------------------------------------------------------------------
    def set_horizon(self, cfg, N: int | None = None) -> None:
        """Read the discretisation from a config table: N (stages), T_s (horizon [s]), integrator_steps (RK4 sub-steps).

        An explicit `N` overrides the table's (benchmarks sweep it).
        """
        self.N = int(N) if N else cfg.integer("N", min=1)
        self.T = cfg.positive("T_s")
        self.integrator_steps = cfg.integer("integrator_steps", 1, min=1)

    def check(self) -> None:
        """Raise a ValueError naming what is missing or inconsistent."""
        if self.f_expl is None:
            raise ValueError(f"OCP {self.name!r}: no dynamics (call set_dynamics)")
        if self.stage_residual is None:
            raise ValueError(f"OCP {self.name!r}: no stage cost (call set_stage_cost)")
        if int(self.N) < 1:
            raise ValueError(f"OCP {self.name!r}: N must be >= 1, got {self.N}")
        if not (math.isfinite(self.T) and self.T > 0):
            raise ValueError(f"OCP {self.name!r}: T must be a positive number of seconds, got {self.T}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"OCP {self.name!r}: integrator {self.integrator!r} unknown; use one of {INTEGRATORS}")
        if int(self.integrator_steps) < 1:
            raise ValueError(f"OCP {self.name!r}: integrator_steps must be >= 1")
        if np.any(self.lbu > self.ubu) or np.any(self.lbx > self.ubx):
            raise ValueError(f"OCP {self.name!r}: a box bound has lb > ub")
        exprs = [self.dynamics(), self.stage_residual, self.stage_weights] + [c.expr for c in self.constraints]
        if self.terminal_residual is not None:
            exprs += [self.terminal_residual, self.terminal_weights]
        exprs += [c.expr for c in self.terminal_constraints]
        try:
            ca.Function("check", [self.x, self.u, self.p], exprs)
        except RuntimeError as exc:
            raise ValueError(f"OCP {self.name!r}: an expression uses a symbol that is not a state, input "
                             f"or declared parameter ({str(exc).splitlines()[-1]})") from exc

    @property
    def dt(self) -> float:
        """Shooting interval T / N in seconds."""
        return float(self.T) / int(self.N)

    def __repr__(self) -> str:
        return (f"Ocp({self.name!r}, nx={self.nx}, nu={self.nu}, np={self.n_parameters}, N={self.N}, "
                f"T={self.T}, constraints={sum(c.size for c in self.constraints)})")
