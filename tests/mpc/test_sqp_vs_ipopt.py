"""Full Gauss-Newton SQP on the QP back-ends converges to Ipopt's solution of the same NLP."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.mpc.problems import load_object as lo
from robot_stack.mpc.problems.cart_pole import cart_pole_ocp
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions
from robot_stack.config import Config, repo_configs_dir

TIGHT_QP = {
    # HPIPM (CasADi's build, inf = 1e6) stalls below ~1e-9 residuals; 1e-8 in 'robust' mode
    # gives steps accurate to ~1e-10.
    "hpipm": {"mode": "robust", "iter_max": 200, "res_g_max": 1e-8, "res_b_max": 1e-8,
              "res_d_max": 1e-8, "res_m_max": 1e-8},
    "proxqp": {"eps_abs": 1e-12, "max_iter": 10000},
    "proxqp-casadi": {"eps_abs": 1e-12, "max_iter": 10000},
}
EXACT_IPOPT = {"ipopt.tol": 1e-12, "ipopt.bound_relax_factor": 0.0, "ipopt.max_iter": 1000}


def _options(cfg: Config, qp: str) -> SolverOptions:
    opts = SolverOptions.from_config(cfg.table("solver"))
    opts.qp_solver = qp
    opts.hpipm, opts.proxqp, opts.ipopt = TIGHT_QP["hpipm"], TIGHT_QP.get(qp, TIGHT_QP["proxqp"]), EXACT_IPOPT
    opts.sqp_tol = 1e-10
    return opts


@pytest.mark.parametrize("qp", ["hpipm", "proxqp", "proxqp-casadi"])
def test_sqp_converges_to_ipopt_solution_with_active_soft_bound(load_cfg, qp):
    # A weak L1 price, so the optimum violates the soft ceiling (slacks > 0, both penalty terms matter).
    load_cfg = load_cfg.with_overrides(["bounds.soft_l1=1.0", "bounds.soft_l2=10.0"])
    ocp = lo.load_object_ocp(load_cfg)
    solver = RTISolver(ocp, _options(load_cfg, qp))
    solver.set_parameter("K", lo.true_coefficients(load_cfg, lo.load_error_model(load_cfg)))
    ref = np.zeros(6)
    ref[2] = 1.8  # above the soft ceiling (1.5 m): slacks are active at the solution
    solver.set_parameter("x_ref", ref)
    x0 = np.array([0.1, -0.2, 1.2, 0.0, 0.3, 1.0])
    sqp = solver.solve_to_convergence(x0)
    assert sqp.status == "ok", sqp
    assert np.max(sqp.s) > 1e-2, "the test must exercise an active soft constraint"
    ref_plan = solver.ipopt_solve(x0, initial_guess=solver.w.copy())
    assert ref_plan.status == "ok"
    np.testing.assert_allclose(sqp.x, ref_plan.x, atol=1e-6, rtol=0)
    np.testing.assert_allclose(sqp.u, ref_plan.u, atol=1e-6, rtol=0)
    np.testing.assert_allclose(sqp.s, ref_plan.s, atol=1e-6, rtol=0)
    assert sqp.cost == pytest.approx(ref_plan.cost, rel=1e-8)


def test_sqp_matches_ipopt_on_nonlinear_cart_pole():
    cfg = Config.load(repo_configs_dir() / "mpc" / "cart_pole.toml").with_overrides(["ocp.N=15", "ocp.T_s=1.0"])
    solver = RTISolver(cart_pole_ocp(cfg), _options(cfg, "hpipm"))
    x0 = np.array([0.2, 2.6, 0.0, 1.0])  # near upright, strongly nonlinear region
    solver.set_initial_guess(x0)
    sqp = solver.solve_to_convergence(x0)
    assert sqp.status == "ok"
    ip = solver.ipopt_solve(x0, initial_guess=solver.w.copy())
    assert ip.status == "ok"
    np.testing.assert_allclose(sqp.x, ip.x, atol=1e-6, rtol=0)
    np.testing.assert_allclose(sqp.u, ip.u, atol=1e-6, rtol=0)
