"""A soft constraint block with one shared slack: one QP variable for the block, equal to the
block's largest violation at the solution; RTI-SQP converges to Ipopt's solution of the same NLP."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions


def _ocp(shared: bool) -> Ocp:
    """A 2D double integrator pulled towards (2.0, 1.5) with a soft ceiling 1.0 on both positions."""
    ocp = Ocp("shared_slack" if shared else "own_slacks", ["px", "py", "vx", "vy"], ["ax", "ay"])
    ocp.set_dynamics(ca.vertcat(ocp.x[2], ocp.x[3], ocp.u[0], ocp.u[1]))
    target = ca.DM([2.0, 1.5, 0.0, 0.0])
    ocp.set_stage_cost(ca.vertcat(ocp.x - target, ocp.u), [10.0, 10.0, 1.0, 1.0, 0.1, 0.1])
    ocp.set_terminal_cost(ocp.x - target, [10.0, 10.0, 1.0, 1.0])
    ocp.bound_states(["px", "py"], [-np.inf, -np.inf], [1.0, 1.0], soft=True, l1=1.0, l2=10.0, shared_slack=shared)
    ocp.N, ocp.T = 10, 2.0
    return ocp


def _options() -> SolverOptions:
    opts = SolverOptions(qp_solver="hpipm")
    opts.hpipm = {"mode": "robust", "iter_max": 200, "res_g_max": 1e-9, "res_b_max": 1e-9,
                  "res_d_max": 1e-9, "res_m_max": 1e-9}
    opts.ipopt = {"ipopt.tol": 1e-12, "ipopt.bound_relax_factor": 0.0, "ipopt.max_iter": 1000}
    opts.sqp_tol = 1e-10
    return opts


def test_shared_slack_is_one_variable_equal_to_the_largest_violation():
    own, shared = RTISolver(_ocp(False), _options()), RTISolver(_ocp(True), _options())
    assert own.layout.ns == 2 and shared.layout.ns == 1
    x0 = np.array([0.8, 0.9, 0.0, 0.0])
    plan = shared.solve_to_convergence(x0)
    assert plan.status == "ok"
    px, py, s = plan.x[:-1, 0], plan.x[:-1, 1], plan.s[:, 0]
    violation = np.maximum(np.maximum(px - 1.0, py - 1.0), 0.0)
    assert violation.max() > 0.05, "the test must exercise an active soft constraint"
    np.testing.assert_allclose(s, violation, atol=1e-7)
    ref = shared.ipopt_solve(x0, initial_guess=shared.w.copy())
    assert ref.status == "ok"
    np.testing.assert_allclose(plan.x, ref.x, atol=1e-6)
    np.testing.assert_allclose(plan.s, ref.s, atol=1e-6)
    # a different problem from one slack per row (that one prices each row's violation)
    own_plan = own.solve_to_convergence(x0)
    assert np.abs(own_plan.x - plan.x).max() > 1e-3


def test_shared_slack_needs_a_soft_block_with_one_price():
    ocp = Ocp("bad", ["p"], ["a"])
    with pytest.raises(ValueError, match="needs soft=True"):
        ocp.add_constraint(ocp.x, -1.0, 1.0, shared_slack=True)
    with pytest.raises(ValueError, match="one l1 and one l2"):
        ocp.add_constraint(ca.vertcat(ocp.x, ocp.u), -1.0, 1.0, soft=True, l1=[1.0, 2.0], l2=1.0, shared_slack=True)
