"""The structured QP of one SQP step: HPIPM (through CasADi or its own binding) or ProxQP (proxsuite).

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
- 'hpipm-ocp': HPIPM's OCP-QP C API called directly (hpipm_ocp.py) on the AVX2/FMA build
  that `robot-stack setup hpipm` installs (hpipm_libraries.py). The CCS nonzeros are
  scattered into HPIPM's per-stage matrices through index maps built once (HpipmOcpQP).
  Without those libraries, or on a CPU without AVX2/FMA, `make_qp` builds 'hpipm' instead
  and says so in one line on stderr (once per process).
"""

from __future__ import annotations

import sys

import casadi as ca
import numpy as np

from robot_stack.mpc.transcription import Layout

QP_SOLVERS = ("hpipm", "proxqp", "proxqp-casadi", "hpipm-ocp")
# HPIPM as wrapped by CasADi fails to converge with its default infinity (1e8);
# bounds beyond this magnitude are treated as absent.
HPIPM_MAX_INF = 1e6


_FALLBACK_REPORTED = False  # the one-line 'hpipm-ocp' fallback notice was printed in this process
# the hpipm options CasADi's plugin takes ('hpipm-ocp' takes more; the fallback drops the others)
CASADI_HPIPM_OPTIONS = ("inf", "mode", "mu0", "alpha_min", "res_g_max", "res_b_max", "res_d_max", "res_m_max",
                        "iter_max", "stat_max", "pred_corr", "cond_pred_corr", "itref_pred_max",
                        "itref_corr_max", "reg_prim", "lq_fact", "lam_min", "t_min", "warm_start",
                        "abs_form", "comp_dual_sol_eq", "comp_res_exit")


def make_qp(layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity, solver: str,
            solver_options: dict | None, bounded: np.ndarray) -> "ConicQP | ProxsuiteQP | HpipmOcpQP":
    """The QP back-end `solver` for this structure; `bounded` marks variables with a finite bound.

    'hpipm-ocp' falls back to 'hpipm' (CasADi's plugin, same options) where its libraries
    are missing or the CPU lacks AVX2/FMA; the returned object's `solver` says which runs.
    """
    if solver not in QP_SOLVERS:
        raise ValueError(f"qp solver {solver!r} unknown; use one of {QP_SOLVERS}")
    if solver == "proxqp":
        return ProxsuiteQP(layout, h_sparsity, a_sparsity, solver_options, bounded)
    if solver == "hpipm-ocp":
        reason, lib = hpipm_ocp_library()
        if lib is not None:
            return HpipmOcpQP(layout, h_sparsity, a_sparsity, solver_options, lib)
        solver_options, dropped = _casadi_hpipm_options(solver_options)
        _report_fallback(reason + (f"; options {dropped} dropped (CasADi's plugin has none such)" if dropped else ""))
        solver = "hpipm"
    return ConicQP(layout, h_sparsity, a_sparsity, "hpipm" if solver == "hpipm" else "proxqp", solver_options)


def hpipm_ocp_library():
    """(None, the loaded HpipmLibrary) if 'hpipm-ocp' can run here, else (the reason, None)."""
    from robot_stack.mpc import hpipm_libraries

    reason = hpipm_libraries.unavailable_reason()
    if reason is not None:
        return reason, None
    from robot_stack.mpc.hpipm_ocp import load_library

    try:
        return None, load_library()
    except OSError as exc:
        return f"its libraries do not load ({exc})", None


def _casadi_hpipm_options(options: dict | None) -> tuple[dict, list[str]]:
    """'hpipm-ocp' options as CasADi's plugin names them (HPIPM's setter names translated), and
    the names it has no option for (dropped)."""
    from robot_stack.mpc.hpipm_ocp import ALIASES

    out, dropped = {}, []
    for key, value in (options or {}).items():
        name = ALIASES.get(key, key)
        if name in CASADI_HPIPM_OPTIONS:
            out[name] = value
        else:
            dropped.append(key)
    return out, dropped


def _report_fallback(reason: str) -> None:
    """One line on stderr, once per process: 'hpipm-ocp' runs as 'hpipm', and why."""
    global _FALLBACK_REPORTED
    if not _FALLBACK_REPORTED:
        _FALLBACK_REPORTED = True
        print(f"robot_stack.mpc: qp_solver 'hpipm-ocp' falls back to 'hpipm' (CasADi's plugin): {reason}",
              file=sys.stderr, flush=True)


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
        from robot_stack.proxsuite_variant import proxsuite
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


class HpipmOcpQP:
    """The same QP solved by HPIPM's OCP-QP interface directly (the AVX2 build; see hpipm_ocp.py).

    Stage k of HPIPM: states x_k (nx), inputs [u_k; s_k] (nu + ns: slacks are plain
    inputs, as `Layout.hpipm_structure` declares them), general rows g_k (ng; g_N: ng_N).
    The mapping, fixed at construction and applied with a few numpy gathers per solve:

    - H: within-stage blocks only. Q_k, R_k from the (state, state) and (input, input)
      entries, S_k (inputs x states) from the lower-left block; halved, and g halved, as
      CasADi's plugin does (HPIPM's objective is then half the QP's: the same minimiser,
      and the same tolerances mean the same as with 'hpipm').
    - Gap rows: A_k dx_k + B_k du_k - dx_{k+1} = lba (= uba), so A_k, B_k are read from A
      and b_k = -lba; a -1 on the x_{k+1} diagonal is checked per solve (any other value
      I scales the row by -1/I, as CasADi's plugin does).
    - General rows: C_k, D_k from A; lg = lba, ug = uba.
    - x_0 is eliminated (HPIPM's stage 0 has no states): lbx = ubx = dx_0 on the x_0
      entries is required, and b_0 += A_0 dx_0, r_0 += S_0 dx_0, lg_0, ug_0 -= C_0 dx_0.
      (CasADi's plugin keeps x_0 as a box with lb = ub; HPIPM's IPM can stall on that
      zero-width box, in 'balance' mode on the cart-pole.)
    - Boxes: every other variable is a box constraint (idxbx, idxbu all). A bound with
      |value| >= inf (option 'inf', default HPIPM_MAX_INF) is absent: masked out with
      HPIPM's constraint masks (the stored value is clipped to +-inf), so bounds may change
      between finite and infinite from one solve to the next. General rows likewise.
      Except in HPIPM's absolute formulation (mode 'speed_abs', or abs_form = 1): its
      complementarity measure averages over all constraints, masked ones included, which
      stalls or ends it early on the cart-pole and door QPs; there the clipped bounds stay
      active, as in CasADi's plugin.

    Options: the [solver.hpipm] table (CasADi's hpipm option names, hpipm_ocp.OPTIONS).
    HPIPM writes the step straight into per-stage views of outputs["x"].
    """

    def __init__(self, layout: Layout, h_sparsity: ca.Sparsity, a_sparsity: ca.Sparsity,
                 solver_options: dict | None, lib) -> None:
        from robot_stack.mpc.hpipm_ocp import STATUS_NAMES, OcpQpSolver

        self.solver = "hpipm-ocp"
        self.layout = L = layout
        N, nx, nvk, ng, ngN = L.N, L.nx, L.nv_stage, L.ng, L.ng_N
        self._nu = nu = L.nu + L.ns
        opts = dict(solver_options or {})
        self.inf = float(opts.pop("inf", HPIPM_MAX_INF))
        if not 0 < self.inf <= HPIPM_MAX_INF:   # as for 'hpipm', which a fallback builds
            raise ValueError(f"hpipm inf must be in (0, {HPIPM_MAX_INF:g}], got {self.inf:g}")
        self._status_names = STATUS_NAMES
        nv, na = L.nv, L.na
        if h_sparsity.shape != (nv, nv) or a_sparsity.shape != (na, nv):
            raise ValueError(f"H {h_sparsity.shape} / A {a_sparsity.shape} do not fit the layout "
                             f"({nv} variables, {na} rows)")
        self.inputs = {"h": np.zeros(max(h_sparsity.nnz(), 1)), "g": np.zeros(nv),
                       "a": np.zeros(max(a_sparsity.nnz(), 1)), "lba": np.zeros(na), "uba": np.zeros(na),
                       "lbx": np.zeros(nv), "ubx": np.zeros(nv)}
        self.outputs = {"x": np.zeros(nv)}

        nxs = [0] + [nx] * N          # x_0 eliminated
        nus = [nu] * N + [0]
        ngs = [ng] * N + [ngN]
        self.hpipm = OcpQpSolver(lib, nxs, nus, nbx=nxs, nbu=nus, ng=ngs, options=opts)
        self.options = self.hpipm.options
        self.masks = self.hpipm.arg_value("abs_form") == 0   # see the class docstring

        # Dense blocks of all stages, one buffer for H's (Q S R), one for A's (A B C D).
        q_size, s_size, r_size = nx * nx, [nu * nx] * N + [0], [nu * nu] * N + [0]
        h_off = _offsets([q_size + s_size[k] + r_size[k] for k in range(N + 1)])
        m_off = _offsets([nx * nx + nx * nu + ng * nx + ng * nu] * N + [ngN * nx])
        self._H, self._M = np.zeros(int(h_off[-1])), np.zeros(int(m_off[-1]))
        self._h_src, self._h_dst = _hessian_map(h_sparsity, h_off, nx, nu, nvk, N)
        (self._m_src, self._m_dst, self._ab_row, self._i_src,
         self._gap_rows, self._gen_rows) = _constraint_map(a_sparsity, m_off, nx, nu, ng, ngN, nvk, N)
        n_gen = self._gen_rows.size
        self._h_tmp, self._m_tmp = np.zeros(self._h_src.size), np.zeros(self._m_src.size)
        self._i_tmp = np.zeros(self._i_src.size)
        self._b = np.zeros(N * nx)
        self._g_half = np.zeros(nv)
        self._lb, self._ub = np.zeros(nv), np.zeros(nv)
        self._lg, self._ug = np.zeros(n_gen), np.zeros(n_gen)
        # masks: finite bounds per variable (Layout order) and per general row, as last told to HPIPM
        self._finite = np.ones(2 * nv + 2 * n_gen, dtype=bool)
        self._finite_now = np.zeros_like(self._finite)
        self._abs = np.zeros(self._finite.size)
        self._box_order = []          # HPIPM's box order per stage: [inputs (u, s); states]
        for k in range(N + 1):
            u = np.arange(L.u_index(k).start, L.u_index(k).start + nu) if k < N else np.arange(0)
            x = np.arange(L.x_index(k).start, L.x_index(k).stop) if k > 0 else np.arange(0)
            self._box_order.append(np.concatenate([u, x]))
        self._masks_set = False

        # x_0 elimination: the stage-0 blocks HPIPM does not see, and where their products go
        self._ix0 = L.x_index(0)
        self._d0 = np.zeros(nx)
        self._A0 = self._M[m_off[0]: m_off[0] + nx * nx].reshape((nx, nx), order="F")
        self._S0 = self._H[h_off[0] + q_size: h_off[0] + q_size + nu * nx].reshape((nu, nx), order="F")
        self._C0 = self._M[m_off[0] + nx * (nx + nu): m_off[0] + nx * (nx + nu) + ng * nx].reshape((ng, nx), order="F")
        self._tmp_x, self._tmp_u, self._tmp_g = np.zeros(nx), np.zeros(nu), np.zeros(ng)
        self._r0 = self._g_half[L.u_index(0).start: L.u_index(0).start + nu]

        M, H = self._M, self._H
        x_view = lambda buf, k: buf[L.x_index(k)] if k > 0 else buf[:0]  # noqa: E731
        u_view = lambda buf, k: buf[L.u_index(k).start: L.u_index(k).start + nu] if k < N else buf[:0]  # noqa: E731
        A = [M[:0]] + [M[m_off[k]: m_off[k] + nx * nx] for k in range(1, N)]
        B = [M[m_off[k] + nx * nx: m_off[k] + nx * (nx + nu)] for k in range(N)]
        C = [M[:0]] + [M[m_off[k] + nx * (nx + nu): m_off[k] + nx * (nx + nu) + ng * nx] for k in range(1, N)]
        C.append(M[m_off[N]: m_off[N + 1]])
        D = [M[m_off[k] + nx * (nx + nu) + ng * nx: m_off[k + 1]] for k in range(N)] + [M[:0]]
        Q = [H[:0]] + [H[h_off[k]: h_off[k] + q_size] for k in range(1, N + 1)]
        S = [H[:0]] + [H[h_off[k] + q_size: h_off[k] + q_size + s_size[k]] for k in range(1, N + 1)]
        R = [H[h_off[k] + q_size + s_size[k]: h_off[k + 1]] for k in range(N + 1)]
        g_off = [k * ng for k in range(N)] + [N * ng]
        self.hpipm.bind(
            A=A, B=B, b=[self._b[k * nx: (k + 1) * nx] for k in range(N)], Q=Q, S=S, R=R,
            q=[x_view(self._g_half, k) for k in range(N + 1)], r=[u_view(self._g_half, k) for k in range(N + 1)],
            idxbx=[np.arange(n, dtype=np.int32) for n in nxs],
            lbx=[x_view(self._lb, k) for k in range(N + 1)], ubx=[x_view(self._ub, k) for k in range(N + 1)],
            idxbu=[np.arange(n, dtype=np.int32) for n in nus],
            lbu=[u_view(self._lb, k) for k in range(N + 1)], ubu=[u_view(self._ub, k) for k in range(N + 1)],
            C=C, D=D, lg=[self._lg[g_off[k]: g_off[k] + ngs[k]] for k in range(N + 1)],
            ug=[self._ug[g_off[k]: g_off[k] + ngs[k]] for k in range(N + 1)])
        out = self.outputs["x"]
        self.hpipm.bind_solution(u=[u_view(out, k) for k in range(N + 1)], x=[x_view(out, k) for k in range(N + 1)])

    def solve(self) -> tuple[bool, str, int]:
        """Solve with the current inputs; (success, HPIPM status name, iterations). Result in outputs['x']."""
        i, inf = self.inputs, self.inf
        lbx, ubx, lba, uba = i["lbx"], i["ubx"], i["lba"], i["uba"]
        if not np.array_equal(lbx[self._ix0], ubx[self._ix0]):
            raise ValueError("hpipm-ocp eliminates x_0: its step needs lbx == ubx on the x_0 entries")
        # H: Q, S, R halved
        np.take(i["h"], self._h_src, out=self._h_tmp)
        self._h_tmp *= 0.5
        self._H[self._h_dst] = self._h_tmp
        # A: A, B, C, D; b = -lba on the gap rows (rows divided by -I if I != -1)
        np.take(i["a"], self._m_src, out=self._m_tmp)
        np.take(i["a"], self._i_src, out=self._i_tmp)
        np.take(lba, self._gap_rows, out=self._b)
        if np.all(self._i_tmp == -1.0):
            np.negative(self._b, out=self._b)
        else:
            scale = -1.0 / self._i_tmp
            gap = self._ab_row >= 0
            self._m_tmp[gap] *= scale[self._ab_row[gap]]
            self._b *= -scale
        self._M[self._m_dst] = self._m_tmp
        np.multiply(i["g"], 0.5, out=self._g_half)
        # bounds clipped to +-inf, masks from the clipped values
        np.clip(lbx, -inf, inf, out=self._lb)
        np.clip(ubx, -inf, inf, out=self._ub)
        np.take(lba, self._gen_rows, out=self._lg)
        np.take(uba, self._gen_rows, out=self._ug)
        np.clip(self._lg, -inf, inf, out=self._lg)
        np.clip(self._ug, -inf, inf, out=self._ug)
        self._update_masks()
        # x_0 eliminated: its step d0 enters stage 0's b, r and row bounds
        d0 = self._d0
        d0[:] = lbx[self._ix0]
        nb0 = self._b[: d0.size]
        nb0 += np.dot(self._A0, d0, out=self._tmp_x)
        self._r0 += np.dot(self._S0, d0, out=self._tmp_u)
        if self._tmp_g.size:
            np.dot(self._C0, d0, out=self._tmp_g)
            ng = self._tmp_g.size
            self._lg[:ng] -= self._tmp_g
            self._ug[:ng] -= self._tmp_g
        self.hpipm.set_all()
        status, iterations = self.hpipm.solve()
        self.hpipm.get_all()
        x = self.outputs["x"]
        x[self._ix0] = d0
        ok = status == 0 and bool(np.all(np.isfinite(x)))
        return ok, self._status_names.get(status, str(status)), iterations

    def _update_masks(self) -> None:
        """Finite bounds active, the clipped ones (|value| >= inf) masked; HPIPM is told only of changes."""
        if not self.masks:
            return
        nv, n_gen = self._lb.size, self._lg.size
        a = self._abs
        np.abs(self._lb, out=a[:nv])
        np.abs(self._ub, out=a[nv: 2 * nv])
        np.abs(self._lg, out=a[2 * nv: 2 * nv + n_gen])
        np.abs(self._ug, out=a[2 * nv + n_gen:])
        np.less(a, self.inf, out=self._finite_now)
        if self._masks_set and np.array_equal(self._finite_now, self._finite):
            return
        self._finite[:] = self._finite_now
        lb, ub = self._finite[:nv], self._finite[nv: 2 * nv]
        lg, ug = self._finite[2 * nv: 2 * nv + n_gen], self._finite[2 * nv + n_gen:]
        L = self.layout
        for k, order in enumerate(self._box_order):
            self.hpipm.set_mask("lb", k, lb[order].astype(float))
            self.hpipm.set_mask("ub", k, ub[order].astype(float))
            rows = slice(k * L.ng, (k + 1) * L.ng) if k < L.N else slice(L.N * L.ng, L.N * L.ng + L.ng_N)
            self.hpipm.set_mask("lg", k, lg[rows].astype(float))
            self.hpipm.set_mask("ug", k, ug[rows].astype(float))
        self._masks_set = True


def _offsets(sizes) -> np.ndarray:
    """Start offsets of consecutive blocks of `sizes`, and the total at the end."""
    return np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)


def _hessian_map(sp: ca.Sparsity, h_off: np.ndarray, nx: int, nu: int, nvk: int, N: int):
    """(indices of H's nonzeros, their positions in the Q/S/R buffer): within-stage entries only."""
    if not sp.is_symmetric():
        raise ValueError("hpipm-ocp needs a Hessian with a symmetric sparsity pattern")
    row, col = (np.asarray(v, dtype=np.int64) for v in sp.get_triplet())
    k = np.minimum(col // nvk, N)
    if np.any(np.minimum(row // nvk, N) != k):
        raise ValueError("hpipm-ocp: the Hessian couples variables of different stages")
    lr, lc = row - k * nvk, col - k * nvk
    nu_k = np.where(k < N, nu, 0)
    qq = (lr < nx) & (lc < nx)
    su = (lr >= nx) & (lc < nx)            # S_k: input row, state column (the lower-left block)
    rr = (lr >= nx) & (lc >= nx)
    dst = np.full(row.size, -1, dtype=np.int64)
    dst[qq] = h_off[k[qq]] + lr[qq] + lc[qq] * nx
    dst[su] = h_off[k[su]] + nx * nx + (lr[su] - nx) + lc[su] * nu_k[su]
    dst[rr] = h_off[k[rr]] + nx * nx + nu_k[rr] * nx + (lr[rr] - nx) + (lc[rr] - nx) * nu_k[rr]
    keep = np.flatnonzero(dst >= 0)        # the upper-right entries mirror S
    return keep.astype(np.intp), dst[keep].astype(np.intp)


def _constraint_map(sp: ca.Sparsity, m_off: np.ndarray, nx: int, nu: int, ng: int, ngN: int, nvk: int, N: int):
    """Index maps of A's nonzeros into the A/B/C/D buffer; the -I entries (sorted by gap row); the
    rows of each entry into b (-1 for general rows); the gap rows and the general rows of A."""
    row, col = (np.asarray(v, dtype=np.int64) for v in sp.get_triplet())
    n_rows = nx + ng
    k = np.where(row < N * n_rows, row // n_rows, N)
    lr = np.where(k < N, row - k * n_rows, row - N * n_rows)
    gap = (k < N) & (lr < nx)
    kc = np.minimum(col // nvk, N)
    lc = col - kc * nvk
    ident = gap & (kc == k + 1) & (lc == lr)
    own = kc == k
    if np.any(~(own | ident)):
        raise ValueError("hpipm-ocp: A has entries outside the OCP pattern (stage blocks and the gaps' -I)")
    gap_row = k * nx + lr                  # index into b
    if ident.sum() != N * nx or np.unique(gap_row[ident]).size != N * nx:
        raise ValueError("hpipm-ocp: every gap row needs its x_{k+1} diagonal entry in A")
    base = m_off[k]
    st, inp = own & (lc < nx), own & (lc >= nx)
    g_r = lr - np.where(k < N, nx, 0)      # row within the general rows of the stage
    ng_k = np.where(k < N, ng, ngN)
    dst = np.full(row.size, -1, dtype=np.int64)
    for sel, pos in (
            (gap & st, base + lr + lc * nx),                                         # A_k
            (gap & inp, base + nx * nx + lr + (lc - nx) * nx),                       # B_k
            (~gap & st, base + nx * (nx + nu) * (k < N) + g_r + lc * ng_k),          # C_k
            (~gap & inp, base + nx * (nx + nu) + ng * nx + g_r + (lc - nx) * ng)):   # D_k
        dst[sel] = pos[sel]
    keep = np.flatnonzero(dst >= 0)
    ab_row = np.where(gap[keep], gap_row[keep], -1)
    ident_idx = np.flatnonzero(ident)
    i_src = ident_idx[np.argsort(gap_row[ident_idx])]
    rows = np.arange(N * n_rows + ngN)
    r_k = np.where(rows < N * n_rows, rows // n_rows, N)
    is_gap = (r_k < N) & (rows - r_k * n_rows < nx)
    return (keep.astype(np.intp), dst[keep].astype(np.intp), ab_row.astype(np.intp), i_src.astype(np.intp),
            np.flatnonzero(is_gap).astype(np.intp), np.flatnonzero(~is_gap).astype(np.intp))
