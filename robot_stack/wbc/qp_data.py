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


FUNCTION_NAME = "wbc_qp_data"


class QpData:
    """The generated QP-data function bound to the QP's and the configuration's buffers."""

    def __init__(self, cfg: WbcConfiguration, layout: QpLayout, tasks: Sequence, equalities: Sequence,
                 inequalities: Sequence, torque_limits, qp: WholeBodyQP,
                 options: codegen.CodegenOptions | None = None, key: str | None = None) -> None:
        """`torque_limits` is the one of `inequalities` whose rows map x to tau; the outputs go
        to qp's H, g, A, b, C, l, u (all their rows). `key` (optional): a digest of everything
        the function is built from (the caller's sources, model and config,
        `codegen.library_key`); a library filed under it is loaded without building the graph."""
        self.cfg, self.layout = cfg, layout
        self.tasks, self.equalities, self.inequalities = list(tasks), list(equalities), list(inequalities)
        if qp.A.shape[0] != sum(c.n_rows for c in self.equalities) or \
                qp.C.shape[0] != sum(c.n_rows for c in self.inequalities):
            raise ValueError(f"QP buffers: A {qp.A.shape}, C {qp.C.shape} do not match the constraints' rows")
        start = 0
        for con in self.inequalities:
            if con is torque_limits:
                self.torque_rows = slice(start, start + con.n_rows)   #: the rows of C that map x to tau
            start += con.n_rows
        self.plan = np.zeros(N_PARAMETERS)
        self.tau_offset = np.zeros(torque_limits.n_rows)
        self._task_function: ca.Function | None = None
        self._symbols: tuple | None = None             # (inputs, task terms) once the graph is built
        self._qp, self._torque_limits = qp, torque_limits
        options = options if options is not None else cfg.codegen_options
        found = codegen.keyed_library(key, options) if key is not None else None
        if found is not None:
            functions, meta = found
            compiled = functions[FUNCTION_NAME]
            self.settings = np.array(meta["settings"], dtype=float)
        else:
            function, self.settings = self._build(qp, torque_limits)
            if options.codegen:
                library = codegen.compile_functions([function], options)
                compiled = library.functions[FUNCTION_NAME]
                if key is not None:
                    codegen.remember_library(key, library, {"settings": self.settings.tolist()}, options)
            else:
                compiled = function
        arrays_in = {"q": cfg.q, "v": cfg.v, "plan": self.plan, "settings": self.settings}
        arrays_out = {"H": qp.H, "g": qp.g, "A_T": qp.A, "b": qp.b, "C_T": qp.C, "l": qp.l, "u": qp.u,
                      "tau_offset": self.tau_offset, **cfg.buffers}
        for con in (*self.tasks, *self.equalities, *self.inequalities):
            arrays_in.update(getattr(con, "function_inputs", dict)())
            arrays_out.update(getattr(con, "function_outputs", dict)())
        try:
            self._call = BoundFunction(compiled, [arrays_in[compiled.name_in(i)] for i in range(compiled.n_in())],
                                       [arrays_out[compiled.name_out(i)] for i in range(compiled.n_out())])
        except KeyError as exc:
            raise ValueError(f"{FUNCTION_NAME}: no array for its slot {exc}") from None

    def _build(self, qp: WholeBodyQP, torque_limits) -> tuple[ca.Function, np.ndarray]:
        """The function from the tasks' and constraints' symbolic terms, and the settings vector."""
        cfg, layout = self.cfg, self.layout
        sym = QpSymbols.create(layout, cfg.terms)
        n_x = layout.n_x
        task_terms = [t.terms(sym) for t in self.tasks]
        Hs, gs = ca.SX(n_x, n_x), ca.SX(n_x, 1)
        for tt in task_terms:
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
        tau_s = torque_limits.torque_offset(sym)
        if tau_s.shape[0] != self.tau_offset.size:
            raise ValueError(f"tau_offset has {tau_s.shape[0]} rows, the torque limits {self.tau_offset.size}")
        d = ca.densify
        outputs = [("H", d(Hs)), ("g", d(gs)), ("A_T", d(A_s.T)), ("b", d(b_s)), ("C_T", d(C_s.T)), ("l", d(l_s)),
                   ("u", d(u_s)), ("tau_offset", d(tau_s)), *[(n, e) for n, e, _ in sym.outputs],
                   *[(n, e) for n, e, _ in cfg.outputs()]]
        inputs = [("q", cfg.terms.q), ("v", cfg.terms.v), ("plan", sym.plan_vector),
                  ("settings", sym.settings.symbol()), *[(n, e) for n, e, _ in sym.inputs]]
        self._symbols = (inputs, task_terms)
        function = ca.Function(FUNCTION_NAME, [e for _, e in inputs], [e for _, e in outputs],
                               [n for n, _ in inputs], [n for n, _ in outputs], {"cse": True})
        return function, sym.settings.values()

    def update(self) -> None:
        """Evaluate at the current cfg.q, cfg.v and `plan` vector: every output buffer refilled."""
        self._call()

    def task_values(self) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Each task's (A (rows, n_x), b (rows,), weight (rows,)) at the current inputs, by task
        name (CasADi's virtual machine: for tests and inspection, not the tick; builds the
        symbolic graph if the compiled function came from its key)."""
        if self._task_function is None:
            if self._symbols is None:
                self._build(self._qp, self._torque_limits)
            inputs, task_terms = self._symbols
            outs = [e for tt in task_terms for e in (ca.densify(tt.A), ca.densify(tt.b), ca.densify(tt.weight))]
            self._task_function = ca.Function("wbc_task_terms", [e for _, e in inputs], outs, {"cse": True})
        res = self._task_function(*[a if a.ndim == 1 else a.T for a in self._call.inputs])
        return {t.name: (np.array(res[3 * k]), np.array(res[3 * k + 1]).reshape(-1),
                         np.array(res[3 * k + 2]).reshape(-1)) for k, t in enumerate(self.tasks)}
