"""`WholeBodyQP`: assemble the tasks and constraints into one dense proxsuite QP and solve it.

    min_x  1/2 x^T H x + g^T x   s.t.  A x = b,  l <= C x <= u

H = sum_k A_k^T W_k A_k, g = -sum_k A_k^T W_k b_k over the tasks. The QP object is built
once (fixed sizes) and warm-started from the previous solution every tick. proxsuite
warm starts can report a wrong x (PRIMAL_INFEASIBLE at a friction cone's tip;
docs/platform-notes.md, "Whole-body QP"), so
every solution is checked here against the constraints and, if it fails, solved again
from cold with a second QP object. Without `check_duality_gap`, a warm start after a
change of the bounds alone returns the previous x after 0 iterations with status SOLVED
(primal and dual residuals are zero, complementarity is not): it is switched on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

from robot_stack.wbc.tasks import Task

_pq = proxsuite.proxqp
_SOLVED = (_pq.QPSolverOutput.PROXQP_SOLVED,)


@dataclass
class SolveResult:
    """Outcome of one solve: ok, proxsuite status name, iterations, cold restart used, max violation."""

    ok: bool
    status: str
    iterations: int
    cold_restart: bool
    max_violation: float


class WholeBodyQP:
    """Preallocated H, g, A, b, C, l, u and the two proxsuite QP objects (warm, cold)."""

    def __init__(self, n_x: int, n_eq: int, n_in: int, eps_abs: float, max_iter: int,
                 feasibility_tolerance: float) -> None:
        self.n_x, self.n_eq, self.n_in = n_x, n_eq, n_in
        self.H = np.zeros((n_x, n_x))
        self.g = np.zeros(n_x)
        self.A = np.zeros((n_eq, n_x))
        self.b = np.zeros(n_eq)
        self.C = np.zeros((n_in, n_x))
        self.l = np.zeros(n_in)
        self.u = np.zeros(n_in)
        self.x = np.zeros(n_x)
        self.feasibility_tolerance = feasibility_tolerance
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self._constant_H: np.ndarray | None = None
        self._constant_ids: list[int] = []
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

    def assemble_cost(self, tasks: list[Task]) -> None:
        """H and g from the tasks' current A, b, weight. The constant tasks' part is cached:
        their A^T W A in H, and their A^T W stacked side by side, so that their share of g
        is one product with their stacked b."""
        ids = [id(t) for t in tasks if t.constant]
        if self._constant_H is None or self._constant_ids != ids:
            self._constant_ids = ids
            constant = [t for t in tasks if t.constant]
            AtW = [(t.A * t.weight[:, None]).T for t in constant]
            self._constant_H = sum((a @ t.A for a, t in zip(AtW, constant)), np.zeros((self.n_x, self.n_x)))
            self._constant_AtW = np.hstack(AtW) if AtW else np.zeros((self.n_x, 0))
        self.H[:] = self._constant_H
        self.g[:] = -(self._constant_AtW @ np.concatenate([t.b for t in tasks if t.constant] or [np.zeros(0)]))
        for t in tasks:
            if not t.constant and t.weight.any():
                AtW = (t.A * t.weight[:, None]).T
                self.H += AtW @ t.A
                self.g -= AtW @ t.b

    def violation(self, x: np.ndarray) -> float:
        """Largest equality or inequality violation of x."""
        v = 0.0
        if self.n_eq:
            r = self.A @ x
            r -= self.b
            v = max(v, float(r.max()), -float(r.min()))
        if self.n_in:
            Cx = self.C @ x
            v = max(v, float((self.l - Cx).max()), float((Cx - self.u).max()))
        return v

    def _run(self, qp, first: bool) -> tuple[str, int, float, bool]:
        """(status name, iterations, max violation, ok) of one init-or-update + solve."""
        if first:
            qp.init(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
        else:
            qp.update(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
        qp.solve()
        status = qp.results.info.status
        x = qp.results.x
        finite = bool(np.isfinite(x).all())
        viol = self.violation(x) if finite else float("inf")
        ok = status in _SOLVED and viol <= self.feasibility_tolerance
        if ok:
            self.x[:] = x
        return status.name, int(qp.results.info.iter), viol, ok

    def solve(self) -> SolveResult:
        """Warm solve; on a bad status or a constraint violation, a cold solve. x in self.x."""
        status, iters, viol, ok = self._run(self._warm, not self._warm_ready)
        self._warm_ready = True
        if ok:
            return SolveResult(ok=ok, status=status, iterations=iters, cold_restart=False, max_violation=viol)
        cold = self.solve_cold()
        cold.iterations += iters
        return cold
