"""The preparation function's QP against finite differences of the NLP it linearises."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import approx_fprime

from robot_stack.mpc.problems import load_object as lo
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions
from robot_stack.mpc.transcription import build_nlp

FD_STEP = 1e-6


@pytest.fixture()
def solver(load_cfg):
    cfg = load_cfg.with_overrides(["ocp.N=4", "ocp.integrator_steps=2"])
    s = RTISolver(lo.load_object_ocp(cfg), SolverOptions.from_config(cfg.table("solver")))
    s.set_parameter("K", [3.0, -1.0])
    return s


def _prep(solver, w):
    out = solver.tr.prep(w, solver.parameters, solver.lbw, solver.ubw, solver.lbg, solver.ubg,
                         solver.lbg_N, solver.ubg_N)
    return dict(zip(solver.tr.prep.name_out(), out))


def test_layout_split_join_round_trip(solver):
    L = solver.layout
    rng = np.random.default_rng(0)
    X, U, S = rng.normal(size=(L.N + 1, L.nx)), rng.normal(size=(L.N, L.nu)), rng.normal(size=(L.N, L.ns))
    X2, U2, S2 = L.split(L.join(X, U, S))
    np.testing.assert_array_equal(X, X2)
    np.testing.assert_array_equal(U, U2)
    np.testing.assert_array_equal(S, S2)


def test_qp_gradient_and_constraint_jacobian_match_finite_differences(solver):
    L = solver.layout
    rng = np.random.default_rng(3)
    w = rng.normal(size=L.nv)
    w[[L.s_index(k).start for k in range(L.N)]] = 0.3  # positive slacks
    qp = _prep(solver, w)
    nlp, cost = build_nlp(solver.tr)
    g_fun = ca.Function("g", [nlp["x"], nlp["p"]], [nlp["g"]])
    p = solver.parameters.ravel(order="F")
    # Gauss-Newton keeps the exact gradient of the objective.
    grad_fd = approx_fprime(w, lambda v: float(cost(v, p)), FD_STEP)
    np.testing.assert_allclose(np.asarray(qp["g"]).ravel(), grad_fd, rtol=1e-5, atol=1e-5)
    # A dw linearises the constraint rows (gap rows: F(x,u) - x_next, the NLP's g).
    A = np.asarray(ca.densify(qp["a"]))
    jac_fd = np.column_stack([
        (np.asarray(g_fun(w + FD_STEP * e, p)).ravel() - np.asarray(g_fun(w - FD_STEP * e, p)).ravel())
        / (2 * FD_STEP) for e in np.eye(L.nv)])
    np.testing.assert_allclose(A, jac_fd, rtol=1e-6, atol=1e-6)
    # Row bounds are the NLP bounds shifted by the rows' values: gap rows give -g.
    g_val = np.asarray(g_fun(w, p)).ravel()
    lba = np.asarray(qp["lba"]).ravel()
    gap_rows = np.concatenate([np.arange(k * (L.nx + L.ng), k * (L.nx + L.ng) + L.nx) for k in range(L.N)])
    np.testing.assert_allclose(lba[gap_rows], -g_val[gap_rows], atol=1e-12)


def test_gauss_newton_hessian_is_psd_and_matches_residual_jacobian(solver):
    L = solver.layout
    w = np.random.default_rng(5).normal(size=L.nv)
    H = np.asarray(ca.densify(_prep(solver, w)["h"]))
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    assert np.min(np.linalg.eigvalsh(H)) > -1e-10
    # Stage-0 block: dt * J' W J of the residual [x - x_ref; u - u_ref] = dt * diag(q, r), plus l2 on the slack.
    c = solver.ocp
    q = solver.get_parameter("q")[0]
    r = solver.get_parameter("r")[0]
    block = H[: L.nv_stage, : L.nv_stage]
    l2 = solver.ocp.constraints[0].l2[0]
    np.testing.assert_allclose(np.diag(block), np.concatenate([c.dt * q, c.dt * r, [l2]]), atol=1e-12)


def test_matrix_mode_stage_functions_equal_expanded(load_cfg):
    """ocp.expand = False (RK4 sensitivities as matrix products) gives the same QP to rounding."""
    cfg = load_cfg.with_overrides(["ocp.N=3", "ocp.integrator_steps=3"])
    outputs = []
    for expand in (True, False):
        ocp = lo.load_object_ocp(cfg)
        ocp.expand = expand
        s = RTISolver(ocp, SolverOptions.from_config(cfg.table("solver")))
        s.set_parameter("K", [3.0, -1.0])
        w = np.random.default_rng(2).normal(size=s.layout.nv)
        outs = _prep(s, w)
        outputs.append({k: np.asarray(ca.densify(v)) for k, v in outs.items() if k in ("h", "g", "a")})
        outputs[-1]["F"] = np.asarray(s.tr.F(w[:6], w[6:9], s.parameters[:, 0]))
        lba = np.asarray(outs["lba"]).ravel()
        outputs[-1]["lba"] = lba[np.isfinite(lba)]
    for key in outputs[0]:
        np.testing.assert_allclose(outputs[1][key], outputs[0][key], rtol=1e-12, atol=1e-12, err_msg=key)
