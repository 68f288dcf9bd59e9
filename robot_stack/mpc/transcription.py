"""Multiple-shooting transcription of an `Ocp`: stage functions, the QP-preparation function, the NLP.

Decision vector w (the QP's variable order, as HPIPM wants it):

    w = [x_0, u_0, s_0, x_1, u_1, s_1, ..., x_{N-1}, u_{N-1}, s_{N-1}, x_N]

with s_k the slacks of stage k's soft rows (nx + nu + ns entries per stage, nx at
the end). Constraint rows per stage k < N: [gap_k (nx); g_k (ng)], then g_N (ngN):

    gap_k:  F(x_k, u_k, p_k) - x_{k+1} = 0
    g_k:    hard rows   lb <= h(x_k, u_k, p_k) <= ub
            soft lower  h + s >= lb        soft upper  h - s <= ub
    g_N:    lb_N <= h_N(x_N, p_N) <= ub_N

The preparation function maps one code-generated stage function over the horizon
(`map(N, "serial")`, a loop in C) and assembles, in one call, the Gauss-Newton QP
in the step dw:  min 0.5 dw' H dw + g' dw  s.t.  lba <= A dw <= uba,
lbx <= dw <= ubx; its outputs are the nonzeros of H and A in the sparsity the QP
solver is built with, so they are written straight into the solver's buffers.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.mpc.ocp import Ocp

PREP_INPUTS = ("w", "p", "lbw", "ubw", "lbg", "ubg", "lbg_N", "ubg_N")
PREP_OUTPUTS = ("h", "g", "a", "lba", "uba", "lbx", "ubx")


@dataclass(frozen=True)
class Layout:
    """Sizes and index maps of the discretised problem."""

    N: int
    nx: int
    nu: int
    ns: int        # slacks per stage (one per soft row)
    ng: int        # general rows per stage k < N
    ng_N: int      # terminal rows
    n_p: int       # parameters per stage

    @property
    def nv_stage(self) -> int:
        return self.nx + self.nu + self.ns

    @property
    def nv(self) -> int:
        return self.N * self.nv_stage + self.nx

    @property
    def na(self) -> int:
        return self.N * (self.nx + self.ng) + self.ng_N

    def x_index(self, k: int) -> slice:
        o = k * self.nv_stage
        return slice(o, o + self.nx)

    def u_index(self, k: int) -> slice:
        o = k * self.nv_stage + self.nx
        return slice(o, o + self.nu)

    def s_index(self, k: int) -> slice:
        o = k * self.nv_stage + self.nx + self.nu
        return slice(o, o + self.ns)

    def split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (X (N+1, nx), U (N, nu), S (N, ns)) from a decision vector."""
        stages = w[: self.N * self.nv_stage].reshape(self.N, self.nv_stage)
        X = np.vstack([stages[:, : self.nx], w[self.N * self.nv_stage:].reshape(1, -1)])
        return X.copy(), stages[:, self.nx: self.nx + self.nu].copy(), stages[:, self.nx + self.nu:].copy()

    def join(self, X: np.ndarray, U: np.ndarray, S: np.ndarray | None = None) -> np.ndarray:
        """The decision vector of trajectories X (N+1, nx), U (N, nu), S (N, ns) (default zeros)."""
        S = np.zeros((self.N, self.ns)) if S is None else S
        stages = np.hstack([X[: self.N], U, S])
        return np.concatenate([stages.ravel(), X[self.N]])

    def hpipm_structure(self) -> dict:
        """The N / nx / nu / ng options of CasADi's hpipm plugin (slacks count as inputs)."""
        return {"N": self.N, "nx": [self.nx] * (self.N + 1),
                "nu": [self.nu + self.ns] * self.N + [0], "ng": [self.ng] * self.N + [self.ng_N]}


@dataclass
class Transcription:
    """Everything built from an Ocp: numeric bounds, stage functions, prep function, NLP."""

    ocp: Ocp
    layout: Layout
    F: ca.Function              # F(x, u, p) -> x_next (RK4)
    stage_cost: ca.Function     # (x, u, s, p) -> scalar
    stage_rows: ca.Function     # (x, u, s, p) -> g (ng)
    terminal_cost: ca.Function  # (x, p) -> scalar
    terminal_rows: ca.Function  # (x, p) -> g_N (ng_N)
    prep: ca.Function           # PREP_INPUTS -> PREP_OUTPUTS
    lbw: np.ndarray
    ubw: np.ndarray
    lbg: np.ndarray             # (ng,) row bounds of one stage (hard + soft sides)
    ubg: np.ndarray
    lbg_N: np.ndarray
    ubg_N: np.ndarray


def rk4(f: ca.Function, x: ca.SX, u: ca.SX, p: ca.SX, h: float, steps: int) -> ca.SX:
    """`steps` classic Runge-Kutta-4 steps of length h (s) of x_dot = f(x, u, p), u held."""
    for _ in range(steps):
        k1 = f(x, u, p)
        k2 = f(x + 0.5 * h * k1, u, p)
        k3 = f(x + 0.5 * h * k2, u, p)
        k4 = f(x + h * k3, u, p)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def rk4_with_sensitivities(f_jac: ca.Function, x: ca.MX, u: ca.MX, p: ca.MX, h: float,
                           steps: int) -> tuple[ca.MX, ca.MX, ca.MX]:
    """RK4 as `rk4` and its exact derivatives d x_end / d x, d x_end / d u (matrix operations).

    f_jac(x, u, p) -> (f, df/dx, df/du) of the continuous dynamics.
    """
    nx, nu = x.shape[0], u.shape[0]
    Sx, Su = ca.MX(ca.DM.eye(nx)), ca.MX(nx, nu)
    for _ in range(steps):
        k1, A1, B1 = f_jac(x, u, p)
        d1x, d1u = ca.mtimes(A1, Sx), ca.mtimes(A1, Su) + B1
        k2, A2, B2 = f_jac(x + 0.5 * h * k1, u, p)
        d2x, d2u = ca.mtimes(A2, Sx + 0.5 * h * d1x), ca.mtimes(A2, Su + 0.5 * h * d1u) + B2
        k3, A3, B3 = f_jac(x + 0.5 * h * k2, u, p)
        d3x, d3u = ca.mtimes(A3, Sx + 0.5 * h * d2x), ca.mtimes(A3, Su + 0.5 * h * d2u) + B3
        k4, A4, B4 = f_jac(x + h * k3, u, p)
        d4x, d4u = ca.mtimes(A4, Sx + h * d3x), ca.mtimes(A4, Su + h * d3u) + B4
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        Sx = Sx + (h / 6.0) * (d1x + 2 * d2x + 2 * d3x + d4x)
        Su = Su + (h / 6.0) * (d1u + 2 * d2u + 2 * d3u + d4u)
    return x, Sx, Su


def transcribe(ocp: Ocp) -> Transcription:
    """Build the stage functions, the mapped preparation function and the bounds of `ocp`."""
    ocp.check()
    x, u, p = ocp.x, ocp.u, ocp.p
    nx, nu, N, dt = ocp.nx, ocp.nu, int(ocp.N), ocp.dt

    # Rows: hard first, then soft sides; one slack per soft row, or one per shared-slack block
    # (slack_of[i]: the slack of soft row i).
    hard = [c for c in ocp.constraints if not c.soft]
    soft = [c for c in ocp.constraints if c.soft]
    h_soft = ca.vertcat(*[c.expr for c in soft]) if soft else ca.SX(0, 1)
    lb_soft = np.concatenate([c.lb for c in soft]) if soft else np.zeros(0)
    ub_soft = np.concatenate([c.ub for c in soft]) if soft else np.zeros(0)
    slack_of, l1, l2 = [], [], []
    for c in soft:
        if c.shared_slack:
            slack_of += [len(l1)] * c.size
            l1.append(c.l1[0])
            l2.append(c.l2[0])
        else:
            slack_of += list(range(len(l1), len(l1) + c.size))
            l1 += c.l1.tolist()
            l2 += c.l2.tolist()
    l1, l2, slack_of = np.array(l1, float), np.array(l2, float), np.array(slack_of, int)
    ns = int(l1.size)
    s = ca.SX.sym("s", ns)
    rows, lbg, ubg = [], [], []
    for c in hard:
        rows.append(c.expr)
        lbg.append(c.lb)
        ubg.append(c.ub)
    lo = np.flatnonzero(np.isfinite(lb_soft))
    hi = np.flatnonzero(np.isfinite(ub_soft))
    if lo.size:
        rows.append(h_soft[lo.tolist()] + ca.vertcat(*[s[int(i)] for i in slack_of[lo]]))
        lbg.append(lb_soft[lo])
        ubg.append(np.full(lo.size, np.inf))
    if hi.size:
        rows.append(h_soft[hi.tolist()] - ca.vertcat(*[s[int(i)] for i in slack_of[hi]]))
        lbg.append(np.full(hi.size, -np.inf))
        ubg.append(ub_soft[hi])
    g_expr = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    lbg_a = np.concatenate(lbg) if lbg else np.zeros(0)
    ubg_a = np.concatenate(ubg) if ubg else np.zeros(0)
    gN_expr = ca.vertcat(*[c.expr for c in ocp.terminal_constraints]) if ocp.terminal_constraints else ca.SX(0, 1)
    lbgN = np.concatenate([c.lb for c in ocp.terminal_constraints]) if ocp.terminal_constraints else np.zeros(0)
    ubgN = np.concatenate([c.ub for c in ocp.terminal_constraints]) if ocp.terminal_constraints else np.zeros(0)
    layout = Layout(N=N, nx=nx, nu=nu, ns=ns, ng=int(g_expr.shape[0]), ng_N=int(gN_expr.shape[0]),
                    n_p=ocp.n_parameters)

    # Dynamics, costs, rows as stage functions (the single source for the QP and the NLP).
    f_cont = ca.Function(f"{ocp.name}_f", [x, u, p], [ocp.dynamics()])
    h_int, n_int = dt / ocp.integrator_steps, int(ocp.integrator_steps)
    if ocp.expand:
        x_next = rk4(f_cont, x, u, p, h_int, n_int)
        F = ca.Function(f"{ocp.name}_F", [x, u, p], [x_next], ["x", "u", "p"], ["x_next"])
    else:
        xm, um, pm = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("p", ocp.n_parameters)
        F = ca.Function(f"{ocp.name}_F", [xm, um, pm], [rk4(f_cont, xm, um, pm, h_int, n_int)],
                        ["x", "u", "p"], ["x_next"])
    r, wr = ocp.stage_residual, ocp.stage_weights
    slack_cost = ca.dot(ca.DM(l1), s) + 0.5 * ca.dot(ca.DM(l2), s * s) if ns else ca.SX(0)
    cost = dt * 0.5 * ca.dot(wr, r * r) + slack_cost
    stage_cost = ca.Function(f"{ocp.name}_l", [x, u, s, p], [cost], ["x", "u", "s", "p"], ["l"])
    stage_rows = ca.Function(f"{ocp.name}_g", [x, u, s, p], [g_expr], ["x", "u", "s", "p"], ["g"])
    if ocp.terminal_residual is not None:
        rN, wN = ocp.terminal_residual, ocp.terminal_weights
    else:
        rN, wN = ca.SX(0, 1), ca.SX(0, 1)
    terminal_cost = ca.Function(f"{ocp.name}_lN", [x, p], [0.5 * ca.dot(wN, rN * rN) if rN.shape[0] else ca.SX(0)],
                                ["x", "p"], ["l"])
    terminal_rows = ca.Function(f"{ocp.name}_gN", [x, p], [gN_expr], ["x", "p"], ["g"])

    # Gauss-Newton QP data of one stage.
    v = ca.vertcat(x, u, s)
    xn = ca.SX.sym("x_next", nx)
    lbg_s = ca.SX.sym("lbg", layout.ng)
    ubg_s = ca.SX.sym("ubg", layout.ng)
    J = ca.jacobian(r, ca.vertcat(x, u))
    H_xu = dt * ca.mtimes(J.T, ca.mtimes(ca.diag(wr), J))
    H_k = ca.diagcat(H_xu, ca.diag(ca.DM(l2))) if ns else H_xu
    g_k = ca.vertcat(dt * ca.mtimes(J.T, wr * r), ca.DM(l1) + ca.DM(l2) * s) if ns else dt * ca.mtimes(J.T, wr * r)
    if ocp.expand:
        A_k = ca.vertcat(ca.jacobian(x_next, v), ca.jacobian(g_expr, v))
        gap = xn - x_next
        lba_k = ca.vertcat(gap, lbg_s - g_expr)
        uba_k = ca.vertcat(gap, ubg_s - g_expr)
        qp_stage = ca.Function(f"{ocp.name}_qp_stage", [x, u, s, xn, p, lbg_s, ubg_s],
                               [H_k, g_k, A_k, lba_k, uba_k])
    else:
        # Matrix mode: the scalar (SX) parts are the continuous dynamics with its Jacobians,
        # the cost and the rows; RK4 and its sensitivities are matrix operations (MX), which
        # keep the generated code small for large dense models.
        f_jac = ca.Function(f"{ocp.name}_f_jac", [x, u, p],
                            [ocp.dynamics(), ca.jacobian(ocp.dynamics(), x), ca.jacobian(ocp.dynamics(), u)])
        stage_sx = ca.Function(f"{ocp.name}_qp_cost_rows", [x, u, s, p, lbg_s, ubg_s],
                               [H_k, g_k, ca.jacobian(g_expr, v), lbg_s - g_expr, ubg_s - g_expr])
        X, U, Sm, Xn = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("s", ns), ca.MX.sym("x_next", nx)
        Pm, LB, UB = ca.MX.sym("p", ocp.n_parameters), ca.MX.sym("lbg", layout.ng), ca.MX.sym("ubg", layout.ng)
        x_end, Sx, Su = rk4_with_sensitivities(f_jac, X, U, Pm, h_int, n_int)
        Hm, gm, Jg, lbr, ubr = stage_sx(X, U, Sm, Pm, LB, UB)
        A_dyn = ca.horzcat(Sx, Su, ca.MX(nx, ns))
        qp_stage = ca.Function(f"{ocp.name}_qp_stage", [X, U, Sm, Xn, Pm, LB, UB],
                               [Hm, gm, ca.vertcat(A_dyn, Jg), ca.vertcat(Xn - x_end, lbr),
                                ca.vertcat(Xn - x_end, ubr)])
    JN = ca.jacobian(rN, x) if rN.shape[0] else ca.SX(0, nx)
    H_N = ca.mtimes(JN.T, ca.mtimes(ca.diag(wN), JN)) if rN.shape[0] else ca.SX(nx, nx)
    g_N = ca.mtimes(JN.T, wN * rN) if rN.shape[0] else ca.SX(nx, 1)
    lbgN_s = ca.SX.sym("lbg_N", layout.ng_N)
    ubgN_s = ca.SX.sym("ubg_N", layout.ng_N)
    qp_terminal = ca.Function(f"{ocp.name}_qp_terminal", [x, p, lbgN_s, ubgN_s],
                              [H_N, g_N, ca.jacobian(gN_expr, x), lbgN_s - gN_expr, ubgN_s - gN_expr])

    prep = _preparation_function(ocp.name, layout, qp_stage, qp_terminal)

    # Variable bounds: stage 0 state is set by the feedback phase; hard state bounds on 1..N.
    lbw = np.empty(layout.nv)
    ubw = np.empty(layout.nv)
    for k in range(N):
        lbw[layout.x_index(k)] = ocp.lbx if k > 0 else -np.inf
        ubw[layout.x_index(k)] = ocp.ubx if k > 0 else np.inf
        lbw[layout.u_index(k)] = ocp.lbu
        ubw[layout.u_index(k)] = ocp.ubu
        lbw[layout.s_index(k)] = 0.0
        ubw[layout.s_index(k)] = np.inf
    lbw[layout.x_index(N)] = ocp.lbx
    ubw[layout.x_index(N)] = ocp.ubx
    return Transcription(ocp, layout, F, stage_cost, stage_rows, terminal_cost, terminal_rows, prep,
                         lbw, ubw, lbg_a, ubg_a, lbgN, ubgN)


def _preparation_function(name: str, L: Layout, qp_stage: ca.Function, qp_terminal: ca.Function) -> ca.Function:
    """One MX function: the whole horizon's QP from (w, p, bounds); the stage function mapped over N."""
    nvk, nx, nu, N = L.nv_stage, L.nx, L.nu, L.N
    w = ca.MX.sym("w", L.nv)
    P = ca.MX.sym("p", L.n_p, N + 1)
    lbw = ca.MX.sym("lbw", L.nv)
    ubw = ca.MX.sym("ubw", L.nv)
    lbg = ca.MX.sym("lbg", L.ng, N)
    ubg = ca.MX.sym("ubg", L.ng, N)
    lbgN = ca.MX.sym("lbg_N", L.ng_N)
    ubgN = ca.MX.sym("ubg_N", L.ng_N)
    stages = ca.reshape(w[: N * nvk], nvk, N)
    X = stages[:nx, :]
    U = stages[nx: nx + nu, :]
    S = stages[nx + nu:, :]
    xN = w[N * nvk:]
    X_next = ca.horzcat(X[:, 1:], xN) if N > 1 else xN
    Hs, gs, As, lbas, ubas = qp_stage.map(N, "serial")(X, U, S, X_next, P[:, :N], lbg, ubg)
    HN, gN, CN, lbaN, ubaN = qp_terminal(xN, P[:, N], lbgN, ubgN)
    H = ca.diagcat(*ca.horzsplit(Hs, nvk), HN)
    blocks = ca.horzsplit(As, nvk)
    A = ca.diagcat(*blocks, CN) if L.ng_N else ca.horzcat(ca.diagcat(*blocks), ca.MX(N * (nx + L.ng), nx))
    rows, cols = [], []
    for k in range(N):
        r0 = k * (nx + L.ng)
        c0 = (k + 1) * nvk
        rows += list(range(r0, r0 + nx))
        cols += list(range(c0, c0 + nx))
    minus_I = ca.DM.triplet(rows, cols, ca.DM(-np.ones(len(rows))), L.na, L.nv)
    A = A + minus_I
    g = ca.vertcat(ca.vec(gs), gN)
    lba = ca.vertcat(ca.vec(lbas), lbaN)
    uba = ca.vertcat(ca.vec(ubas), ubaN)
    return ca.Function(f"{name}_prep", [w, P, lbw, ubw, lbg, ubg, lbgN, ubgN],
                       [H, g, A, lba, uba, lbw - w, ubw - w], list(PREP_INPUTS), list(PREP_OUTPUTS))


def build_nlp(tr: Transcription) -> tuple[dict, ca.Function]:
    """The discretised NLP for `nlpsol` and a function (w, p) -> cost.

    Decision variables w (Layout order); parameter vector vec(P), P (n_p, N+1) column-major
    (column k = stage k). Constraints: [gap_k; g_k] per stage, then g_N, with the bounds
    from `nlp_bounds`. Built from the same stage functions as the QP.
    """
    L = tr.layout
    nvk, nx, nu, N = L.nv_stage, L.nx, L.nu, L.N
    w = ca.MX.sym("w", L.nv)
    pv = ca.MX.sym("p", L.n_p * (N + 1))
    P = ca.reshape(pv, L.n_p, N + 1)
    stages = ca.reshape(w[: N * nvk], nvk, N)
    X, U, S = stages[:nx, :], stages[nx: nx + nu, :], stages[nx + nu:, :]
    xN = w[N * nvk:]
    X_next = ca.horzcat(X[:, 1:], xN) if N > 1 else xN
    Fk = tr.F.map(N, "serial")(X, U, P[:, :N])
    Gk = tr.stage_rows.map(N, "serial")(X, U, S, P[:, :N])
    cost = ca.sum2(tr.stage_cost.map(N, "serial")(X, U, S, P[:, :N])) + tr.terminal_cost(xN, P[:, N])
    g = ca.vertcat(ca.vec(ca.vertcat(Fk - X_next, Gk)), tr.terminal_rows(xN, P[:, N]))
    return {"x": w, "p": pv, "f": cost, "g": g}, ca.Function("cost", [w, pv], [cost])


def nlp_bounds(tr: Transcription, x0: np.ndarray, lbw: np.ndarray, ubw: np.ndarray, lbg: np.ndarray,
               ubg: np.ndarray, lbg_N: np.ndarray, ubg_N: np.ndarray) -> dict:
    """lbx/ubx/lbg/ubg of `build_nlp`'s problem: variable bounds (nv), row bounds (ng, N) and (ng_N,),
    with the initial state fixed to x0."""
    L = tr.layout
    lbx, ubx = np.array(lbw, float), np.array(ubw, float)
    lbx[L.x_index(0)] = x0
    ubx[L.x_index(0)] = x0
    zeros = np.zeros((L.nx, L.N))
    lo = np.concatenate([np.vstack([zeros, np.reshape(lbg, (L.ng, L.N))]).ravel(order="F"), lbg_N])
    hi = np.concatenate([np.vstack([zeros, np.reshape(ubg, (L.ng, L.N))]).ravel(order="F"), ubg_N])
    return {"lbx": lbx, "ubx": ubx, "lbg": lo, "ubg": hi}
