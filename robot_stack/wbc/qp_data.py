"""`QpData`: the whole-body QP's data as one generated CasADi function, compiled to C.

    (q, v, plan parameters, settings[, the constraints' own inputs])
        -> H, g, A, b, C, l, u, tau_offset[, the constraints' own outputs], model terms

- H = sum_k A_k^T W_k A_k and g = -sum_k A_k^T W_k b_k over the tasks (robot_stack.wbc.tasks);
  H is built from its upper triangle, so it is exactly symmetric.
- A, b: the equality constraints (floating-base dynamics, stance contacts), C, l, u: the
  inequality rows (friction pyramids, torque limits, self-collision), in order.
- tau_offset = h_j: tau = C_tau x + tau_offset with C_tau the torque-limit rows.
- the model terms (robot_stack.wbc.configuration): M, h, Jacobians, ... at (q, v), into the
  buffers of a `WbcConfiguration`, which the self-collision rows read.

The inputs are that configuration's `q`, `v`, `plan` (N_PARAMETERS,: WholeBodyPlan.pack
writes it), `settings` (the config's gains, weights and limits, written once: one compiled
function serves every config of a model, its frames and its collision pairs) and the
arrays a constraint declared (QpSymbols.add_input: the self-collision rows' witness points
of the tick). Every output is written by the call into the given buffers (the QP's H, g,
A, b, C, l, u), no copies. The constant tasks' Hessian is a constant diagonal of their
weights. Compiled through robot_stack.codegen (cached on disk; `codegen = false`: CasADi's
virtual machine).
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from robot_stack import codegen
from robot_stack.wbc.bound_function import BoundFunction
from robot_stack.wbc.configuration import WbcConfiguration
from robot_stack.wbc.plan import N_PARAMETERS
from robot_stack.wbc.qp_layout import QpLayout
from robot_stack.wbc.qp_solver import WholeBodyQP
from robot_stack.wbc.qp_symbols import QpSymbols


class QpData:
    """The generated QP-data function bound to the QP's and the configuration's buffers."""

    def __init__(self, cfg: WbcConfiguration, layout: QpLayout, tasks: Sequence, equalities: Sequence,
                 inequalities: Sequence, torque_limits, qp: WholeBodyQP,
                 options: codegen.CodegenOptions | None = None) -> None:
        """`torque_limits` is the one of `inequalities` whose rows map x to tau; the outputs go
        to qp's H, g, A, b, C, l, u (all their rows)."""
        self.cfg, self.layout = cfg, layout
        self.tasks, self.equalities, self.inequalities = list(tasks), list(equalities), list(inequalities)
        sym = QpSymbols.create(layout, cfg.terms)
        n_x = layout.n_x
        self.task_terms = [t.terms(sym) for t in self.tasks]
        Hs, gs = ca.SX(n_x, n_x), ca.SX(n_x, 1)
        for tt in self.task_terms:
            AtW = ca.mtimes(tt.A.T, ca.diag(tt.weight))
            Hs += ca.mtimes(AtW, tt.A)
            gs -= ca.mtimes(AtW, tt.b)
        Hs = ca.triu(Hs) + ca.triu(Hs, False).T         # the lower triangle is the upper's entries
        eq = [c.terms(sym) for c in self.equalities]
        ineq = [c.terms(sym) for c in self.inequalities]
        A_s, b_s = ca.vertcat(*[e.A for e in eq]), ca.vertcat(*[e.b for e in eq])
        C_s, l_s, u_s = (ca.vertcat(*[i.C for i in ineq]), ca.vertcat(*[i.l for i in ineq]),
                         ca.vertcat(*[i.u for i in ineq]))
        if qp.A.shape != A_s.shape or qp.C.shape != C_s.shape:
            raise ValueError(f"QP buffers: A {qp.A.shape}, C {qp.C.shape} do not match the rows {A_s.shape}, "
                             f"{C_s.shape}")
        start = 0
        for con in self.inequalities:
            if con is torque_limits:
                self.torque_rows = slice(start, start + con.n_rows)   #: the rows of C that map x to tau
            start += con.n_rows
        tau_s = torque_limits.torque_offset(sym)
        self.plan = np.zeros(N_PARAMETERS)
        self.settings = sym.settings.values()
        self.tau_offset = np.zeros(tau_s.shape[0])
        d = ca.densify
        outputs = [("H", d(Hs), qp.H), ("g", d(gs), qp.g), ("A_T", d(A_s.T), qp.A), ("b", d(b_s), qp.b),
                   ("C_T", d(C_s.T), qp.C), ("l", d(l_s), qp.l), ("u", d(u_s), qp.u),
                   ("tau_offset", d(tau_s), self.tau_offset), *sym.outputs, *cfg.outputs()]
        inputs = [("q", cfg.terms.q, cfg.q), ("v", cfg.terms.v, cfg.v), ("plan", sym.plan_vector, self.plan),
                  ("settings", sym.settings.symbol(), self.settings), *sym.inputs]
        self.function = ca.Function("wbc_qp_data", [e for _, e, _ in inputs], [e for _, e, _ in outputs],
                                    [n for n, _, _ in inputs], [n for n, _, _ in outputs], {"cse": True})
        self._inputs = inputs
        options = options if options is not None else cfg.codegen_options
        compiled = codegen.load_function(self.function, options)
        self._call = BoundFunction(compiled, [a for _, _, a in inputs], [a for _, _, a in outputs])
        self._task_function: ca.Function | None = None

    def update(self) -> None:
        """Evaluate at the current cfg.q, cfg.v and `plan` vector: every output buffer refilled."""
        self._call()

    def task_values(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Each task's (A (rows, n_x), b (rows,), weight (rows,)) at the current inputs, by task
        name (CasADi's virtual machine: for tests and inspection, not the tick)."""
        if self._task_function is None:
            outs = [e for tt in self.task_terms for e in (ca.densify(tt.A), ca.densify(tt.b), ca.densify(tt.weight))]
            self._task_function = ca.Function("wbc_task_terms", [e for _, e, _ in self._inputs], outs, {"cse": True})
        res = self._task_function(*[a if a.ndim == 1 else a.T for _, _, a in self._inputs])
        return {t.name: (np.array(res[3 * k]), np.array(res[3 * k + 1]).reshape(-1),
                         np.array(res[3 * k + 2]).reshape(-1)) for k, t in enumerate(self.tasks)}
