"""Pieces of the QP without simulation: the solver guard, the layout, the plan, the rows."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robot_stack.wbc.plan import FOOT_NAMES, WholeBodyPlan
from robot_stack.wbc.qp_layout import QP_INFINITY, QpLayout
from robot_stack.wbc.qp_solver import WholeBodyQP


def _small_qp(u_bound: float) -> WholeBodyQP:
    qp = WholeBodyQP(2, 0, 1, eps_abs=1e-9, max_iter=100, feasibility_tolerance=1e-6)
    qp.H[:] = np.eye(2)
    qp.g[:] = [-1.0, -1.0]
    qp.C[:] = [[1.0, 0.0]]
    qp.l[:] = -QP_INFINITY
    qp.u[:] = u_bound
    return qp


def test_warm_start_after_a_bounds_only_change_gives_the_new_optimum():
    qp = _small_qp(0.5)
    r = qp.solve()
    assert r.ok and np.allclose(qp.x, [0.5, 1.0], atol=1e-5)
    qp.u[:] = 2.0                              # only the bound changes: the optimum is now (1, 1)
    r = qp.solve()
    assert r.ok and np.allclose(qp.x, [1.0, 1.0], atol=1e-5)


def test_failed_solve_is_reported_and_retried_cold():
    qp = _small_qp(0.5)
    qp.C[:] = [[1.0, 0.0]]
    qp.l[:] = 1.0                               # l > u: infeasible
    r = qp.solve()
    assert not r.ok and r.cold_restart
    assert r.status != "PROXQP_SOLVED" or r.max_violation > qp.feasibility_tolerance


def test_layout_slices_partition_x():
    L = QpLayout(nv=25, n_feet=4)
    idx = np.concatenate([np.arange(40)[L.a], np.arange(40)[L.forces], np.arange(40)[L.ee_force]])
    assert L.n_x == 40 and np.array_equal(idx, np.arange(40))
    assert L.foot(3) == slice(34, 37)
    with pytest.raises(ValueError):
        L.foot(4)


def test_plan_converts_and_flags_problems():
    p = WholeBodyPlan(stamp=1, base_pos_world=[0, 0, 0.5], base_quat_xyzw=[0, 0, 0, 1], stance=[1, 1, 0, 1])
    assert p.base_pos_world.dtype == float and p.stance.dtype == bool and p.problem() is None
    assert p.contact_forces_world.shape == (len(FOOT_NAMES), 3)
    p.ee_force_on_robot_world[0] = np.inf
    assert "ee_force_on_robot_world" in p.problem()
    with pytest.raises(ValueError, match="ee_pos_world"):
        WholeBodyPlan(stamp=0, base_pos_world=[0, 0, 0.5], base_quat_xyzw=[0, 0, 0, 1], ee_vel_world=[0, 0, 0])
    with pytest.raises(ValueError, match="stance"):
        WholeBodyPlan(stamp=0, base_pos_world=[0, 0, 0.5], base_quat_xyzw=[0, 0, 0, 1], stance=[1, 1, 1])


def test_swing_foot_rows_are_zero_and_force_is_pinned(make_controller, home_q):
    """A foot out of stance: no contact rows, its force bounded to zero; the QP still balances on three."""
    ctrl = make_controller()
    plan = ctrl.hold_plan(0.0, home_q, stance=np.array([True, True, True, False]))
    ctrl.step(0.0, home_q, np.zeros(ctrl.model.nv), plan)
    assert ctrl.status.mode == "qp", ctrl.status
    assert np.allclose(ctrl.contact_forces_world[3], 0.0, atol=1e-6)
    n_base = 6
    rows = ctrl.qp.A[n_base + 9:n_base + 12]
    assert np.all(rows == 0.0)
    # the three stance feet carry the weight (base accelerations aside)
    total_fz = ctrl.contact_forces_world[:, 2].sum()
    assert total_fz > 0.5 * ctrl.total_mass * ctrl.gravity


def test_base_task_target_is_pd_of_pose_error(make_controller, home_q):
    """At rest with a reference 1 cm above and a yaw of 0.1 rad: b = kp * error (J̇v = 0 at v = 0)."""
    ctrl = make_controller()
    plan = ctrl.hold_plan(0.0, home_q)
    plan.base_pos_world = plan.base_pos_world + np.array([0.0, 0.0, 0.01])
    R = pin.rpy.rpyToMatrix(0.0, 0.0, 0.1)
    plan.base_quat_xyzw = pin.Quaternion(R).coeffs()
    ctrl.step(0.0, home_q, np.zeros(ctrl.model.nv), plan)
    t = ctrl.base_task
    _, b, weight = ctrl.qp_data.task_values()["base"]
    assert np.allclose(b[0:3], t.kp_position * np.array([0.0, 0.0, 0.01]), atol=1e-9)
    assert np.allclose(b[3:6], t.kp_orientation * np.array([0.0, 0.0, 0.1]), atol=1e-9)
    assert np.array_equal(weight, t.weight)


def test_hessian_and_gradient_are_the_sum_over_tasks(make_controller, home_q):
    """The generated H and g (upper triangle mirrored, constant tasks folded in) equal
    sum_k A_k^T W_k A_k and -sum_k A_k^T W_k b_k of the tasks' own rows."""
    ctrl = make_controller()
    rng = np.random.default_rng(2)
    for k in range(3):
        v = rng.normal(scale=0.2, size=ctrl.model.nv)
        plan = ctrl.hold_plan(0.0025 * k, home_q)
        plan.ee_pos_world = np.array([0.5, 0.0, 0.8]) if k == 1 else None
        ctrl.step(0.0025 * k, home_q, v, plan)
        terms = ctrl.qp_data.task_values()
        assert list(terms) == [t.name for t in ctrl.tasks]
        assert terms["end_effector"][2].any() == (k == 1)      # no ee_pos_world: weight 0
        H = sum(A.T @ (A * w[:, None]) for A, _, w in terms.values())
        g = -sum(A.T @ (w * b) for A, b, w in terms.values())
        assert np.allclose(ctrl.qp.H, H, rtol=1e-12, atol=1e-9)
        assert np.allclose(ctrl.qp.g, g, rtol=1e-12, atol=1e-9)
        assert np.array_equal(ctrl.qp.H, ctrl.qp.H.T)


def test_contact_force_reference_is_tracked_in_the_internal_force_directions(make_controller, home_q):
    """Adding an internal force (zero net wrench: equal and opposite along the line FR-RR foot)
    to the plan's foot forces moves the solution's forces by exactly that, accelerations unchanged."""
    ctrl = make_controller("self_collision.enabled=false")
    v = np.zeros(ctrl.model.nv)
    plan = ctrl.hold_plan(0.0, home_q)
    for k in range(3):                                   # let the warm start settle
        ctrl.step(0.0, home_q, v, plan)
    f0, a0 = ctrl.contact_forces_world.copy(), ctrl.a.copy()
    cp = ctrl.cfg_pin
    fr, rr = FOOT_NAMES.index("FR_foot"), FOOT_NAMES.index("RR_foot")
    line = cp.pos_point_world["FR_foot"] - cp.pos_point_world["RR_foot"]
    delta = 20.0 * line / np.linalg.norm(line)            # N, squeezes FR and RR apart
    plan.contact_forces_world = plan.contact_forces_world.copy()
    plan.contact_forces_world[fr] += delta
    plan.contact_forces_world[rr] -= delta
    ctrl.step(0.0, home_q, v, plan)
    shift = ctrl.contact_forces_world - f0
    expected = np.zeros_like(shift)
    expected[fr], expected[rr] = delta, -delta
    assert np.allclose(shift, expected, atol=1e-3)
    assert np.allclose(ctrl.a, a0, atol=1e-4)
