"""`QpData`: the whole-body QP's data as one generated CasADi function, compiled to C.

    (q, v, plan parameters, settings) -> H, g, A, b, C[:n], l[:n], u[:n], tau_offset, model terms

- H = sum_k A_k^T W_k A_k and g = -sum_k A_k^T W_k b_k over the tasks (robot_stack.wbc.tasks);
  H is built from its upper triangle, so it is exactly symmetric.
- A, b: the equality constraints (floating-base dynamics, stance contacts), in order;
  C, l, u: the first n inequality rows (friction pyramids, torque limits), in order; the
  rows after them (self-collision) are filled elsewhere.
- tau_offset = h_j: tau = C_tau x + tau_offset with C_tau the torque-limit rows.
- the model terms (robot_stack.wbc.configuration): M, h, Jacobians, ... at (q, v), into the
  buffers of a `WbcConfiguration`, which the self-collision rows read.

The inputs are that configuration's `q`, `v`, `plan` (N_PARAMETERS,: WholeBodyPlan.pack
writes it) and `settings` (the config's gains, weights and limits, written once): one
compiled function serves every config of a model and its frames. Every output is written
by the call into the given buffers (the QP's H, g, A, b and the first rows of C, l, u), no
copies. The constant tasks' Hessian is a constant diagonal of their weights. Compiled
through robot_stack.codegen (cached on disk; `codegen = false`: CasADi's virtual machine).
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
        to qp's H, g, A, b and the first sum(n_rows of inequalities) rows of its C, l, u."""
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
        n_rows = C_s.shape[0]
        if qp.A.shape != A_s.shape or qp.n_x != n_x or qp.n_in < n_rows:
            raise ValueError(f"QP buffers: A {qp.A.shape}, C {qp.C.shape} do not match the rows {A_s.shape}, "
                             f"{C_s.shape}")
        self.n_inequality_rows = n_rows
        start = 0
        for con in self.inequalities:
            if con is torque_limits:
                self.torque_rows = slice(start, start + con.n_rows)
            start += con.n_rows
        tau_s = torque_limits.torque_offset(sym)
        self.plan = np.zeros(N_PARAMETERS)
        self.settings = sym.settings.values()
        self.tau_offset = np.zeros(tau_s.shape[0])
        d = ca.densify
        terms = cfg.outputs()
        names = ["H", "g", "A_T", "b", "C_T", "l", "u", "tau_offset", *[n for n, _, _ in terms]]
        self.function = ca.Function(
            "wbc_qp_data", [cfg.terms.q, cfg.terms.v, sym.plan_vector, sym.settings.symbol()],
            [d(Hs), d(gs), d(A_s.T), d(b_s), d(C_s.T), d(l_s), d(u_s), d(tau_s), *[e for _, e, _ in terms]],
            ["q", "v", "plan", "settings"], names, {"cse": True})
        self._task_inputs = (cfg.terms.q, cfg.terms.v, sym.plan_vector, sym.settings.symbol())
        options = options if options is not None else cfg.codegen_options
        compiled = codegen.load_function(self.function, options)
        self._call = BoundFunction(compiled, [cfg.q, cfg.v, self.plan, self.settings],
                                   [qp.H, qp.g, qp.A, qp.b, qp.C[:n_rows], qp.l[:n_rows], qp.u[:n_rows],
                                    self.tau_offset, *[buf for _, _, buf in terms]])
        self._task_function: ca.Function | None = None

    def update(self) -> None:
        """Evaluate at the current cfg.q, cfg.v and `plan` vector: every output buffer refilled."""
        self._call()

    def task_values(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Each task's (A (rows, n_x), b (rows,), weight (rows,)) at the current inputs, by task
        name (CasADi's virtual machine: for tests and inspection, not the tick)."""
        if self._task_function is None:
            outs = [e for tt in self.task_terms for e in (ca.densify(tt.A), ca.densify(tt.b), ca.densify(tt.weight))]
            self._task_function = ca.Function("wbc_task_terms", list(self._task_inputs), outs, {"cse": True})
        res = self._task_function(self.cfg.q, self.cfg.v, self.plan, self.settings)
        return {t.name: (np.array(res[3 * k]), np.array(res[3 * k + 1]).reshape(-1),
                         np.array(res[3 * k + 2]).reshape(-1)) for k, t in enumerate(self.tasks)}
