"""The structured QP of one SQP step: HPIPM (through CasADi) or ProxQP (proxsuite, called directly).

Every back-end exposes the same persistent numpy arrays: the preparation function
writes the QP data (nonzeros of H and A in CasADi's column-compressed order, g,
lba, uba, lbx, ubx) straight into `inputs[...]`; `solve()` leaves the step in
`outputs["x"]`.

- 'hpipm': CasADi's conic plugin with the OCP structure (N, nx, nu, ng), called
  through `conic.wrap().buffer()`; no array is allocated per call.
- 'proxqp': proxsuite's sparse ProxQP, called directly with warm start from the
  previous result (CasADi's plugin re-initialises each call, 10-40x slower here).
  Gap rows and the fixed x_0 are its equality constraints; general rows and the
  finitely bounded variables its inequalities (which variables are bounded is
  fixed when the back-end is built; the bound values may change).
- 'proxqp-casadi': CasADi's proxqp conic plugin, for comparison.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack.mpc.transcription import Layout

QP_SOLVERS = ("hpipm", "proxqp", "proxqp-casadi")
# HPIPM as wrapped by CasADi fails to converge with its default infinity (1e8);
# bounds beyond this magnitude are treated as absent.
HPIPM_MAX_INF = 1e6


def make_qp(layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity, solver: str,
            solver_options: dict | None, bounded: np.ndarray) -> "ConicQP | ProxsuiteQP":
    """The QP back-end `solver` for this structure; `bounded` marks variables with a finite bound."""
    if solver not in QP_SOLVERS:
        raise ValueError(f"qp solver {solver!r} unknown; use one of {QP_SOLVERS}")
    if solver == "proxqp":
        return ProxsuiteQP(layout, h_sparsity, a_sparsity, solver_options, bounded)
    return ConicQP(layout, h_sparsity, a_sparsity, "hpipm" if solver == "hpipm" else "proxqp", solver_options)


class ConicQP:
    """min 0.5 dw'H dw + g'dw  s.t. lba <= A dw <= uba, lbx <= dw <= ubx through casadi.conic."""

    def __init__(self, layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity,
                 solver: str = "hpipm", solver_options: dict | None = None) -> None:
        opts: dict = {"error_on_fail": False}
        solver_options = dict(solver_options or {})
        if solver == "hpipm":
            inf = float(solver_options.pop("inf", HPIPM_MAX_INF))
            if inf > HPIPM_MAX_INF:
                raise ValueError(f"hpipm inf must be <= {HPIPM_MAX_INF:g} (larger values stall HPIPM)")
            opts.update(layout.hpipm_structure())
            opts["inf"] = inf
            opts["hpipm"] = solver_options
        else:
            opts["proxqp"] = solver_options
        self.solver = solver
        self.layout = layout
        conic = ca.conic(f"qp_{solver}", solver, {"h": h_sparsity, "a": a_sparsity}, opts)
        self._fun = conic.wrap()
        self._buffer, self._trigger = self._fun.buffer()
        self.inputs: dict[str, np.ndarray] = {}
        self.outputs: dict[str, np.ndarray] = {}
        for i, name in enumerate(self._fun.name_in()):
            # Every input gets memory, also the empty ones (a NULL pointer crashes HPIPM).
            self.inputs[name] = np.zeros(max(self._fun.nnz_in(i), 1))
            self._buffer.set_arg(i, memoryview(self.inputs[name]))
        for i, name in enumerate(self._fun.name_out()):
            self.outputs[name] = np.zeros(max(self._fun.nnz_out(i), 1))
            self._buffer.set_res(i, memoryview(self.outputs[name]))

    def solve(self) -> tuple[bool, str, int]:
        """Solve with the current inputs; (success, solver status, iterations). Result in outputs['x']."""
        self._trigger()
        stats = self._buffer.stats()
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(self.outputs["x"])))
        return ok, str(stats.get("return_status", "")), int(stats.get("iter_count", -1))


class ProxsuiteQP:
    """The same QP solved by proxsuite's sparse ProxQP, warm-started from the previous result."""

    def __init__(self, layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity,
                 solver_options: dict | None, bounded: np.ndarray) -> None:
        import proxsuite
        import scipy.sparse as sp

        self.solver = "proxqp"
        self.layout = L = layout
        nv, na = L.nv, L.na
        self.inputs = {"h": np.zeros(h_sparsity.nnz()), "g": np.zeros(nv), "a": np.zeros(a_sparsity.nnz()),
                       "lba": np.zeros(na), "uba": np.zeros(na), "lbx": np.zeros(nv), "ubx": np.zeros(nv)}
        self.outputs = {"x": np.zeros(nv)}
        self._H = sp.csc_matrix((self.inputs["h"], np.array(h_sparsity.row()), np.array(h_sparsity.colind())),
                                shape=(nv, nv))
        if not np.shares_memory(self._H.data, self.inputs["h"]):
            raise RuntimeError("scipy copied the Hessian buffer; the proxqp back-end needs a view")
        # Rows of A: gap rows are equalities, the rest inequalities.
        gap = np.zeros(na, dtype=bool)
        for k in range(L.N):
            gap[k * (L.nx + L.ng): k * (L.nx + L.ng) + L.nx] = True
        self._gap_rows = np.flatnonzero(gap)
        self._in_rows = np.flatnonzero(~gap)
        self._x0 = np.arange(L.x_index(0).start, L.x_index(0).stop)
        bounded = np.asarray(bounded, dtype=bool).copy()
        bounded[self._x0] = False
        self._box = np.flatnonzero(bounded)
        a_row = np.array(a_sparsity.row())
        a_col = np.repeat(np.arange(nv), np.diff(np.array(a_sparsity.colind())))
        code = np.arange(a_row.size)
        self._A_eq, self._eq_pos, self._eq_src = _selection(sp, a_row, a_col, code, self._gap_rows,
                                                            self._x0, nv)
        self._C, self._in_pos, self._in_src = _selection(sp, a_row, a_col, code, self._in_rows, self._box, nv)
        n_eq, n_in = self._A_eq.shape[0], self._C.shape[0]
        self._b = np.zeros(n_eq)
        self._l = np.zeros(n_in)
        self._u = np.zeros(n_in)
        self._qp = proxsuite.proxqp.sparse.QP(nv, n_eq, n_in)
        opts = dict(solver_options or {})
        for key, value in opts.items():
            if not hasattr(self._qp.settings, key):
                raise ValueError(f"proxqp has no setting {key!r}")
            setattr(self._qp.settings, key, value)
        self._qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        # 'Automatic' switches to the matrix-free backend on large horizons (N = 80 of the
        # 32-state problem: minutes per solve); the sparse Cholesky stays fast.
        self._qp.settings.sparse_backend = proxsuite.proxqp.SparseBackend.SparseCholesky
        self._solved_status = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        self._initialised = False

    def solve(self) -> tuple[bool, str, int]:
        a, i = self.inputs["a"], self.inputs
        self._A_eq.data[self._eq_pos] = a[self._eq_src]
        self._C.data[self._in_pos] = a[self._in_src]
        n_gap, n_row = self._gap_rows.size, self._in_rows.size
        self._b[:n_gap] = i["lba"][self._gap_rows]
        self._b[n_gap:] = i["lbx"][self._x0]
        self._l[:n_row] = i["lba"][self._in_rows]
        self._u[:n_row] = i["uba"][self._in_rows]
        self._l[n_row:] = i["lbx"][self._box]
        self._u[n_row:] = i["ubx"][self._box]
        if self._initialised:
            self._qp.update(self._H, i["g"], self._A_eq, self._b, self._C, self._l, self._u)
        else:
            self._qp.init(self._H, i["g"], self._A_eq, self._b, self._C, self._l, self._u)
            self._initialised = True
        self._qp.solve()
        res = self._qp.results
        self.outputs["x"][:] = res.x
        ok = res.info.status == self._solved_status and bool(np.all(np.isfinite(self.outputs["x"])))
        return ok, str(res.info.status).split(".")[-1], int(res.info.iter)


def _selection(sp, a_row, a_col, code, rows, identity_cols, nv):
    """A CSC matrix [A[rows, :]; I[identity_cols, :]] and where its values come from in A's nonzeros.

    Returns (matrix, positions in matrix.data fed from A, indices into A's nonzeros); the
    identity entries are set to 1 once.
    """
    new_row = np.full(int(a_row.max(initial=-1)) + 1 if a_row.size else 0, -1)
    new_row[rows] = np.arange(rows.size)
    keep = np.isin(a_row, rows)
    r = np.concatenate([new_row[a_row[keep]], rows.size + np.arange(identity_cols.size)])
    c = np.concatenate([a_col[keep], identity_cols])
    src = np.concatenate([code[keep], np.full(identity_cols.size, -1)]).astype(float)
    m = sp.coo_matrix((src + 2.0, (r, c)), shape=(rows.size + identity_cols.size, nv)).tocsc()
    m.sort_indices()
    origin = np.rint(m.data).astype(np.int64) - 2  # +2 so no stored code is 0 (dropped) ...
    pos = np.flatnonzero(origin >= 0)
    m.data[:] = 1.0                                 # identity entries keep 1
    return m, pos, origin[pos]
