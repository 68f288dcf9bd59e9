"""Non-finite x0 / parameters, QP failures, an initial state outside a soft bound, bad OCPs."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.problems import load_object as lo
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions


@pytest.fixture()
def solver(load_cfg) -> RTISolver:
    s = RTISolver(lo.load_object_ocp(load_cfg), SolverOptions.from_config(load_cfg.table("solver")))
    ref = np.zeros(6)
    ref[2] = 0.8
    s.set_parameter("x_ref", ref)
    return s


X0 = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])


def _expected_shift(plan):
    x = np.vstack([plan.x[1:], plan.x[-1:]])
    u = np.vstack([plan.u[1:], plan.u[-1:]])
    return x, u


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_x0_returns_previous_plan_shifted_then_recovers(solver, bad):
    good = solver.step(X0)
    assert good.success
    x_bad = X0.copy()
    x_bad[2] = bad
    rejected = solver.step(x_bad)
    assert rejected.status == "invalid_x0" and not rejected.success
    x_exp, u_exp = _expected_shift(good)
    np.testing.assert_array_equal(rejected.x, x_exp)
    np.testing.assert_array_equal(rejected.u, u_exp)
    assert np.all(np.isfinite(rejected.x)) and np.all(np.isfinite(rejected.u))
    again = solver.step(good.x[1])
    assert again.success and np.all(np.isfinite(again.u))
    np.testing.assert_allclose(again.x[0], good.x[1])


def test_non_finite_parameter_returns_previous_plan_shifted_then_recovers(solver):
    good = solver.step(X0)
    solver.set_parameter("K", [np.nan, 0.0])
    rejected = solver.step(good.x[1])
    assert rejected.status == "invalid_parameters"
    x_exp, u_exp = _expected_shift(good)
    np.testing.assert_array_equal(rejected.x, x_exp)
    np.testing.assert_array_equal(rejected.u, u_exp)
    solver.set_parameter("K", [3.0, 0.0])
    assert solver.step(good.x[2]).success


def test_invalid_x0_before_any_solve_gives_zero_plan_not_nan(solver):
    plan = solver.step(np.full(6, np.nan))
    assert plan.status == "invalid_x0"
    assert np.all(np.isfinite(plan.x)) and np.all(np.isfinite(plan.u))


def test_qp_failure_is_reported_and_next_call_recovers(solver, monkeypatch):
    good = solver.step(X0)
    real_solve = solver.qp.solve
    monkeypatch.setattr(solver.qp, "solve", lambda: (False, "forced failure", 3))
    failed = solver.step(good.x[1])
    assert failed.status == "qp_failed" and failed.qp_status == "forced failure"
    assert np.all(np.isfinite(failed.x)) and np.all(np.isfinite(failed.u))
    monkeypatch.setattr(solver.qp, "solve", real_solve)
    recovered = solver.step(good.x[2])
    assert recovered.success
    np.testing.assert_allclose(recovered.x[0], good.x[2])


def test_real_qp_failure_from_iteration_limit_is_reported(load_cfg):
    opts = SolverOptions.from_config(load_cfg.table("solver"))
    opts.hpipm = {"mode": "balance", "iter_max": 1}
    s = RTISolver(lo.load_object_ocp(load_cfg), opts)
    plan = s.step(X0)
    assert plan.status == "qp_failed"
    assert np.all(np.isfinite(plan.x)) and np.all(np.isfinite(plan.u))


def test_initial_state_outside_soft_bound_still_solves(solver):
    x0 = X0.copy()
    x0[2] = 0.05  # below the soft floor of 0.2 m
    plan = solver.step(x0)
    assert plan.success
    assert plan.s[0, 0] > 0.1  # stage-0 slack absorbs the violation (0.15 m)
    conv = solver.solve_to_convergence(x0)
    assert conv.success and np.all(np.isfinite(conv.u))
    assert conv.x[3, 2] > x0[2] and conv.u[0, 2] > 9.81  # it lifts the load back in


def test_ocp_rejects_bad_descriptions():
    ocp = Ocp("bad", ["a"], ["b"])
    with pytest.raises(ValueError, match="f_expl must have shape"):
        ocp.set_dynamics(ca.vertcat(ocp.x, ocp.x))
    foreign = ca.SX.sym("foreign")
    ocp.set_dynamics(ocp.u + foreign)
    ocp.set_stage_cost(ocp.x, [1.0])
    with pytest.raises(ValueError, match="not a state, input or declared parameter"):
        ocp.check()
    with pytest.raises(ValueError, match="not both 0"):
        ocp.add_constraint(ocp.x, -1, 1, soft=True)
    with pytest.raises(ValueError, match="weights may depend on parameters only"):
        ocp.set_stage_cost(ocp.x, ocp.x)
    with pytest.raises(ValueError, match="C identifier"):
        Ocp("not an identifier", ["a"], ["b"])


def test_wrong_x0_shape_is_a_value_error(solver):
    with pytest.raises(ValueError, match="x0 must have 6 entries"):
        solver.step(np.zeros(5))


def test_set_parameter_shapes(solver):
    solver.set_parameter("x_ref", np.arange(6.0))
    np.testing.assert_array_equal(solver.get_parameter("x_ref"), np.tile(np.arange(6.0), (solver.N + 1, 1)))
    per_stage = np.arange(6.0 * (solver.N + 1)).reshape(solver.N + 1, 6)
    solver.set_parameter("x_ref", per_stage)
    np.testing.assert_array_equal(solver.get_parameter("x_ref"), per_stage)
    solver.set_parameter("x_ref", -np.ones(6), stages=2)
    np.testing.assert_array_equal(solver.get_parameter("x_ref")[2], -np.ones(6))
    with pytest.raises(ValueError, match="parameter 'x_ref': value must have shape"):
        solver.set_parameter("x_ref", np.zeros(5))
    with pytest.raises(KeyError, match="no parameter 'nope'"):
        solver.set_parameter("nope", 1.0)


def test_hard_input_bounds_change_without_recompiling(solver):
    solver.set_hard_bounds("inputs", [-40.0, -40.0, 0.0], [40.0, 40.0, 12.0])
    plan = solver.solve_to_convergence(X0)
    assert plan.success and np.max(plan.u[:, 2]) <= 12.0 + 1e-6
    assert np.max(plan.u[:, 2]) > 12.0 - 1e-3  # the new bound is active (the 0.3 m climb wants more)
    with pytest.raises(ValueError, match="lb <= ub"):
        solver.set_hard_bounds("inputs", [1.0, 1.0, 1.0], [0.0, 0.0, 0.0])
