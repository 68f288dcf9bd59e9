"""`WholeBodyQP`: the whole-body QP's buffers and its dense proxsuite solve.

    min_x  1/2 x^T H x + g^T x   s.t.  A x = b,  l <= C x <= u

H, g, A, b, C, l, u are preallocated (fixed sizes) and refilled in place every tick (by the
generated QP-data function, robot_stack.wbc.qp_data). The QP object is built once and
warm-started from the previous solution every tick. proxsuite warm starts can report a
wrong x (PRIMAL_INFEASIBLE at a friction cone's tip; docs/platform-notes.md, "Whole-body
QP"), so every solution is checked here against the constraints (a small generated
function: the largest violation) and, if it fails, solved again from cold with a second
QP object. Without `check_duality_gap`, a warm start after a
change of the bounds alone returns the previous x after 0 iterations with status SOLVED
(primal and dual residuals are zero, complementarity is not): it is switched on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack import codegen
from robot_stack.proxsuite_variant import proxsuite
from robot_stack.wbc.bound_function import BoundFunction

_pq = proxsuite.proxqp
_SOLVED = _pq.QPSolverOutput.PROXQP_SOLVED
_STATUS_NAMES = {s: s.name for s in _pq.QPSolverOutput.__members__.values()}   # (.name costs ~1 us a tick)


@dataclass
class SolveResult:
    """Outcome of one solve: ok, proxsuite status name, iterations, cold restart used, max violation."""

    ok: bool
    status: str
    iterations: int
    cold_restart: bool
    max_violation: float


def violation_function(n_x: int, n_eq: int, n_in: int) -> ca.Function:
    """(x (n_x,), rows = [A; C] (n_eq + n_in, n_x) row-major, b, l, u) -> (largest violation of
    A x = b and l <= C x <= u (0 if none), x . x)."""
    x = ca.SX.sym("x", n_x)
    rows = ca.SX.sym("rows", n_x, n_eq + n_in)          # column-major: the row-major (n_eq + n_in, n_x)
    b, l, u = ca.SX.sym("b", n_eq), ca.SX.sym("l", n_in), ca.SX.sym("u", n_in)
    y = ca.mtimes(rows.T, x)
    parts = [ca.SX(0.0)]
    if n_eq:
        r = y[:n_eq] - b
        parts += [ca.mmax(r), ca.mmax(-r)]
    if n_in:
        parts += [ca.mmax(l - y[n_eq:]), ca.mmax(y[n_eq:] - u)]
    violation = parts[0]
    for p in parts[1:]:
        violation = ca.fmax(violation, p)
    return ca.Function(f"wbc_qp_violation_{n_x}_{n_eq}_{n_in}", [x, rows, b, l, u], [violation, ca.dot(x, x)],
                       ["x", "rows", "b", "l", "u"], ["violation", "x_dot_x"])


class WholeBodyQP:
    """Preallocated H, g, A, b, C, l, u and the two proxsuite QP objects (warm, cold).

    A and C are the two row blocks of one matrix `rows` = [A; C]. Each solution is checked
    by a generated function (violation_function; compiled with `codegen_options`, else on
    CasADi's virtual machine)."""

    def __init__(self, n_x: int, n_eq: int, n_in: int, eps_abs: float, max_iter: int,
                 feasibility_tolerance: float, codegen_options: codegen.CodegenOptions | None = None) -> None:
        self.n_x, self.n_eq, self.n_in = n_x, n_eq, n_in
        self.H = np.zeros((n_x, n_x))
        self.g = np.zeros(n_x)
        self.rows = np.zeros((n_eq + n_in, n_x))
        self.A, self.C = self.rows[:n_eq], self.rows[n_eq:]
        self.b = np.zeros(n_eq)
        self.l = np.zeros(n_in)
        self.u = np.zeros(n_in)
        self.x = np.zeros(n_x)
        self.feasibility_tolerance = feasibility_tolerance
        self.eps_abs, self.max_iter = eps_abs, max_iter
        fn = violation_function(n_x, n_eq, n_in)
        if codegen_options is not None:
            fn = codegen.load_function(fn, codegen_options)
        self._candidate = np.zeros(n_x)                 # the solver's x, checked before it is taken
        self._check = np.zeros(2)                       # (violation, x . x)
        self._violation = BoundFunction(fn, [self._candidate, self.rows, self.b, self.l, self.u],
                                        [self._check[0:1], self._check[1:2]])
        self.reset()

    def reset(self) -> None:
        """Fresh proxsuite QP objects (no warm start from earlier solves) and x = 0: the next
        solve is the one a new WholeBodyQP would make."""
        self._warm = self._new_qp(self.eps_abs, self.max_iter, _pq.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT)
        self._cold = self._new_qp(self.eps_abs, self.max_iter, _pq.InitialGuess.NO_INITIAL_GUESS)
        self._warm_ready = False
        self._cold_ready = False
        self.x[:] = 0.0

    def solve_cold(self) -> SolveResult:
        """One solve of the current problem by the cold QP object alone (x in self.x if ok)."""
        status, iters, viol, ok = self._run(self._cold, not self._cold_ready)
        self._cold_ready = True
        return SolveResult(ok=ok, status=status, iterations=iters, cold_restart=True, max_violation=viol)

    def _new_qp(self, eps_abs: float, max_iter: int, guess):
        qp = _pq.dense.QP(self.n_x, self.n_eq, self.n_in)
        qp.settings.eps_abs = eps_abs
        qp.settings.max_iter = max_iter
        qp.settings.initial_guess = guess  # before init (setting it between init and solve segfaults)
        qp.settings.verbose = False
        qp.settings.check_duality_gap = True  # else a bounds-only change can return the old x after 0 iterations
        return qp

    def configure(self, eps_abs: float, max_iter: int) -> None:
        """Change the solver tolerance / iteration cap of both QP objects."""
        self.eps_abs, self.max_iter = eps_abs, max_iter
        for qp in (self._warm, self._cold):
            qp.settings.eps_abs = eps_abs
            qp.settings.max_iter = max_iter

    def violation(self, x: np.ndarray) -> float:
        """Largest equality or inequality violation of a finite x (n_x,)."""
        self._candidate[:] = x
        self._violation()
        return float(self._check[0])

    def _run(self, qp, first: bool) -> tuple[str, int, float, bool]:
        """(status name, iterations, max violation, ok) of one init-or-update + solve."""
        if first:
            qp.init(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
        else:
            qp.update(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
        qp.solve()
        results = qp.results
        info = results.info
        status = info.status
        x = self._candidate
        x[:] = results.x
        self._violation()
        viol, xx = float(self._check[0]), float(self._check[1])
        if not (math.isfinite(xx) or bool(np.isfinite(x).all())):   # (x . x overflows past 1e154)
            viol = float("inf")
        ok = status == _SOLVED and viol <= self.feasibility_tolerance
        if ok:
            self.x[:] = x
        return _STATUS_NAMES.get(status) or status.name, int(info.iter), viol, ok

    def solve(self) -> SolveResult:
        """Warm solve; on a bad status or a constraint violation, a cold solve. x in self.x."""
        status, iters, viol, ok = self._run(self._warm, not self._warm_ready)
        self._warm_ready = True
        if ok:
            return SolveResult(ok=ok, status=status, iterations=iters, cold_restart=False, max_violation=viol)
        cold = self.solve_cold()
        cold.iterations += iters
        return cold
