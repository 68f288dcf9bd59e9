"""Our `Ocp` as plain data that acados' own environment rebuilds it from (see acados_runner.py).

The acados wheel vendors an older CasADi (3.6) than ours, and CasADi's serialisation is
not readable across those versions, so expressions cross as *programs*: the instruction
list of an SX Function (operation name, work-vector slots, constants), which the runner
replays with its own CasADi's `SX.unary` / `SX.binary`. The replay rebuilds the same
expression graph (shared sub-expressions included) from our single description; nothing
is written a second time.

What is exported (all in acados' own terms, see acados_runner.py):

- dynamics: the continuous f(x, u, p) with the learned error term; acados integrates it
  with its ERK, 4 stages (classic RK4), `integrator_steps` steps per interval: our F;
- stage cost: acados NONLINEAR_LS with W = I on y = sqrt(w) * r (the same Gauss-Newton
  Hessian J' diag(w) J; acados scales stage costs by the interval dt, as ours does);
  terminal y_e = sqrt(w_N) * r_N (not scaled);
- path rows h(x, u, p) on stages 0..N-1 (acados applies con_h_expr there, stage 0
  included) and terminal rows; a soft row is an acados soft h row (idxsh) with
  zl = zu = l1 / dt and Zl = Zu = l2 / dt (acados scales slack prices by dt too): one
  slack per side where ours has one per row, the same optimum since at most one side is
  violated; a shared-slack block (one slack for the block) has no acados counterpart in
  this version, so its slack becomes an extra input s >= 0 with hard rows
  h + s >= lb, h - s <= ub and the price as the residual sqrt(l2 / dt) (s + l1 / l2)
  (needs l2 > 0);
- box bounds: hard input bounds on 0..N-1, hard state bounds on 1..N; infinite sides
  become +-ACADOS_INFINITY (this acados build has no constraint masks). That is the
  magnitude beyond which our own back-ends drop a bound (qp_backend.HPIPM_MAX_INF):
  with acados' own 1e9 instead, HPIPM ran into its iteration limit (50) on every QP of
  the scenario OCPs (their one-sided friction rows and slack bounds), with 1e6 it takes 5.
"""

from __future__ import annotations

import hashlib
import json
import math

import casadi as ca
import numpy as np

from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.qp_backend import HPIPM_MAX_INF

EXPORT_FORMAT = 1
# an infinite side of a bound is given to acados as this magnitude (see the module docstring)
ACADOS_INFINITY = HPIPM_MAX_INF
_OP_NAMES = {getattr(ca, name): name for name in dir(ca) if name.startswith("OP_")}


def sx_program(fun: ca.Function) -> dict:
    """The instruction list of an SX Function with dense column inputs, as JSON-ready data.

    {'inputs': [sizes], 'outputs': [[n_rows, n_cols, rows, cols]], 'n_work': int,
     'code': [[op name, [input slots], [output slots], constant or None]]}.
    """
    if not fun.is_a("SXFunction"):
        raise TypeError(f"{fun.name()}: an SX Function is needed (got {fun.class_name()})")
    for i in range(fun.n_in()):
        sp = fun.sparsity_in(i)
        if not (sp.is_dense() and sp.is_column()):
            raise ValueError(f"{fun.name()}: input {i} must be a dense column")
    code = []
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        name = _OP_NAMES.get(op)
        if name is None or name == "OP_CALL":
            raise ValueError(f"{fun.name()}: instruction {k} ({name or op}) cannot be exported")
        const = float(fun.instruction_constant(k)) if name == "OP_CONST" else None
        code.append([name, [int(i) for i in fun.instruction_input(k)],
                     [int(o) for o in fun.instruction_output(k)], const])
    outputs = []
    for i in range(fun.n_out()):
        sp = fun.sparsity_out(i)
        rows, cols = sp.get_triplet()
        outputs.append([int(sp.size1()), int(sp.size2()), [int(r) for r in rows], [int(c) for c in cols]])
    return {"inputs": [int(fun.sparsity_in(i).size1()) for i in range(fun.n_in())], "outputs": outputs,
            "n_work": int(fun.sz_w()), "code": code}


def _finite(values: np.ndarray) -> list[float]:
    """Bounds with +-inf replaced by +-ACADOS_INFINITY (acados reads no inf); a finite bound
    at or beyond that magnitude is refused (it would silently become a different one)."""
    values = np.asarray(values, float)
    big = np.isfinite(values) & (np.abs(values) >= ACADOS_INFINITY)
    if np.any(big):
        raise ValueError(f"finite bounds {values[big].tolist()} reach acados' stand-in for infinity {ACADOS_INFINITY:g}")
    return [float(np.clip(v, -ACADOS_INFINITY, ACADOS_INFINITY)) for v in values]


def shared_slack_columns(ocp: Ocp) -> list[int]:
    """For each shared-slack block of `ocp`, the column of its slack in our transcription's S (N, ns)."""
    columns, at = [], 0
    for c in ocp.constraints:
        if not c.soft:
            continue
        if c.shared_slack:
            columns.append(at)
            at += 1
        else:
            at += c.size
    return columns


def export_ocp(ocp: Ocp) -> dict:
    """The build-time description of `ocp` for acados_runner.py (JSON-ready; see the module docstring)."""
    ocp.check()
    x, u, p = ocp.x, ocp.u, ocp.p
    dt = ocp.dt
    shared = [c for c in ocp.constraints if c.soft and c.shared_slack]
    s = ca.SX.sym("s_shared", len(shared))
    u_all = ca.vertcat(u, s)
    rows, lh, uh, idxsh, zl, Zl = [], [], [], [], [], []
    slack_residuals = []
    n_rows = 0
    for c in ocp.constraints:
        if c.soft and c.shared_slack:
            j = shared.index(c)
            if not c.l2[0] > 0:
                raise ValueError(f"constraint {c.name!r}: a shared slack needs l2 > 0 for acados' least-squares cost")
            lo, hi = np.isfinite(c.lb), np.isfinite(c.ub)
            for mask, sign, bound in ((lo, 1.0, c.lb), (hi, -1.0, c.ub)):
                idx = np.flatnonzero(mask).tolist()
                if idx:
                    rows.append(c.expr[idx] + sign * s[j])
                    lh += _finite(bound[idx] if sign > 0 else np.full(len(idx), -np.inf))
                    uh += _finite(np.full(len(idx), np.inf) if sign > 0 else bound[idx])
                    n_rows += len(idx)
            slack_residuals.append(math.sqrt(c.l2[0] / dt) * (s[j] + c.l1[0] / c.l2[0]))
            continue
        rows.append(c.expr)
        lh += _finite(c.lb)
        uh += _finite(c.ub)
        if c.soft:
            idxsh += list(range(n_rows, n_rows + c.size))
            zl += (c.l1 / dt).tolist()
            Zl += (c.l2 / dt).tolist()
        n_rows += c.size
    y = ca.vertcat(ca.sqrt(ocp.stage_weights) * ocp.stage_residual, *slack_residuals)
    functions = {
        "f": sx_program(ca.Function("f", [x, u_all, p], [ocp.dynamics()])),
        "y": sx_program(ca.Function("y", [x, u_all, p], [y])),
        "y_e": None, "h": None, "h_e": None,
    }
    if ocp.terminal_residual is not None:
        y_e = ca.sqrt(ocp.terminal_weights) * ocp.terminal_residual
        functions["y_e"] = sx_program(ca.Function("y_e", [x, p], [y_e]))
    if rows:
        functions["h"] = sx_program(ca.Function("h", [x, u_all, p], [ca.vertcat(*rows)]))
    lh_e, uh_e = [], []
    if ocp.terminal_constraints:
        functions["h_e"] = sx_program(ca.Function("h_e", [x, p], [ca.vertcat(*[c.expr for c in ocp.terminal_constraints])]))
        for c in ocp.terminal_constraints:
            lh_e += _finite(c.lb)
            uh_e += _finite(c.ub)
    lbu = np.concatenate([ocp.lbu, np.zeros(len(shared))])
    ubu = np.concatenate([ocp.ubu, np.full(len(shared), np.inf)])
    idxbu = np.flatnonzero(np.isfinite(lbu) | np.isfinite(ubu))
    idxbx = np.flatnonzero(np.isfinite(ocp.lbx) | np.isfinite(ocp.ubx))
    return {
        "format": EXPORT_FORMAT, "name": ocp.name, "nx": ocp.nx, "nu": ocp.nu + len(shared), "nu_ocp": ocp.nu,
        "np": ocp.n_parameters, "N": int(ocp.N), "T": float(ocp.T), "integrator_steps": int(ocp.integrator_steps),
        "functions": functions,
        "idxbu": idxbu.tolist(), "lbu": _finite(lbu[idxbu]), "ubu": _finite(ubu[idxbu]),
        "idxbx": idxbx.tolist(), "lbx": _finite(ocp.lbx[idxbx]), "ubx": _finite(ocp.ubx[idxbx]),
        "lh": lh, "uh": uh, "lh_e": lh_e, "uh_e": uh_e,
        "idxsh": idxsh, "zl": zl, "zu": zl, "Zl": Zl, "Zu": Zl,
        "parameter_defaults": ocp.default_parameters().tolist(),
    }


def problem_key(problem: dict, *salt: str) -> str:
    """A short hash of an exported problem (and `salt`, e.g. the runner's source): names its build folder."""
    h = hashlib.sha256(json.dumps(problem, sort_keys=True).encode())
    for part in salt:
        h.update(part.encode())
    return h.hexdigest()[:16]


def initial_guess(ocp: Ocp, X: np.ndarray, U: np.ndarray, S: np.ndarray) -> dict:
    """Our iterate (X (N+1, nx), U (N, nu), S (N, ns)) as acados' x (N+1, nx) and u (N, nu + shared slacks)."""
    cols = shared_slack_columns(ocp)
    U_all = np.hstack([U, S[:, cols]]) if cols else U
    return {"x": np.asarray(X, float).tolist(), "u": np.asarray(U_all, float).tolist()}
