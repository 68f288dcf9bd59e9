"""Self-collision rows: distances and rates against finite differences, and the closed loop."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_stack.wbc.qp_layout import QP_INFINITY

FOLD_INTO_TRUNK = np.array([0.0, 2.49, 0.0, 0.0, 0.0, 0.0])   # rad added to joint1..6: drives the gripper into the trunk


def _near_pose(ctrl, home_q):
    q = home_q.copy()
    q[ctrl.arm_task.q_indices] += np.array([0.0, 1.4, 0.0, 0.0, 0.0, 0.0])   # gripper box 6.7 cm above the trunk
    return q


def test_pair_selection_respects_config_and_srdf(make_controller):
    ctrl = make_controller()
    sc = ctrl.self_collision
    arm = set(ctrl.config.table("self_collision").get("arm_links"))
    body = set(ctrl.config.table("self_collision").get("body_links"))
    assert sc.pairs
    assert all(p.link_arm in arm and p.link_body in body for p in sc.pairs)
    # friction 20, torque 19, joint position 19, then the self-collision rows
    assert ctrl.qp.n_in == 20 + 19 + 19 + ctrl.config.table("self_collision").integer("max_rows")
    assert make_controller("self_collision.enabled=false").qp.n_in == 20 + 19 + 19


def test_distance_rate_and_witness_acceleration_match_finite_differences(make_controller, home_q):
    ctrl = make_controller()
    sc, cp, m = ctrl.self_collision, ctrl.cfg_pin, ctrl.model
    q = _near_pose(ctrl, home_q)
    rng = np.random.default_rng(3)
    v = np.zeros(m.nv)
    v[ctrl.arm_task.v_indices] = rng.normal(scale=0.5, size=6)
    cp.update(q, v)
    d0 = sc.compute_distances(cp).copy()
    k = int(np.argmin(d0))
    pair = sc.pairs[k]
    p1, p2, n = sc.witness(k)
    assert d0[k] > 0.0
    assert abs(n @ (p2 - p1) - d0[k]) < 1e-9 and abs(np.linalg.norm(n) - 1.0) < 1e-9
    J1, Jd1 = sc.point_jacobian(cp, pair.joint_arm, p1)
    J2, Jd2 = sc.point_jacobian(cp, pair.joint_body, p2)
    rate = float(n @ (J2 - J1) @ v)
    dt = 1e-3   # central difference; coal's GJK tolerance (~1e-6 m) rules out tiny steps
    cp.update(pin.integrate(m, q, v * dt), v)
    d_plus = sc.compute_distances(cp)[k]
    cp.update(pin.integrate(m, q, -v * dt), v)
    d_minus = sc.compute_distances(cp)[k]
    assert abs((d_plus - d_minus) / (2 * dt) - rate) < 1e-3 * max(0.1, abs(rate))
    # J̇ v of a body-fixed point = d/dt (J v) along the motion
    cp.update(q, v)
    r_local = cp.data.oMi[pair.joint_arm].actInv(p1)
    vel0 = J1 @ v
    dt = 1e-6
    cp.update(pin.integrate(m, q, v * dt), v)
    p1_moved = cp.data.oMi[pair.joint_arm].act(r_local)
    J1b, _ = sc.point_jacobian(cp, pair.joint_arm, p1_moved)
    assert np.allclose((J1b @ v - vel0) / dt, Jd1, atol=1e-4)


def test_rows_inactive_far_and_active_near(make_controller, home_q):
    ctrl = make_controller()
    sc, cp = ctrl.self_collision, ctrl.cfg_pin
    v = np.zeros(ctrl.model.nv)
    cp.update(home_q, v)
    sc.update(cp)
    d_i = sc.d_influence
    assert np.all(sc.active_pairs == -1) == bool(sc.minimum_distance() >= d_i)
    cp.update(_near_pose(ctrl, home_q), v)
    sc.update(cp)
    ctrl.qp_data.update()                       # the rows are outputs of the QP's generated function
    active = sc.active_pairs >= 0
    assert active.any()
    assert np.all(sc.row_distance[active] < d_i) and np.all(sc.row_distance[~active] >= d_i)
    # the active rows' lower bound: at rest, the allowed approach d_ddot = -xi (d - d_s)/(d_i - d_s) / T
    rows = np.flatnonzero(active)
    xi, T, d_s = sc.max_approach_speed, sc.horizon, sc.d_safe
    expected = -xi * (sc.row_distance[rows] - d_s) / (d_i - d_s) / T
    assert np.allclose(sc.l[rows], expected, atol=1e-9)


def _fold_run(ctrl, closed_loop, meter):
    loop = closed_loop(ctrl)
    arm = ctrl.arm_task.q_indices
    dmin = []

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.arm_q = q0[arm] + FOLD_INTO_TRUNK * min(t / 1.0, 1.0)
        return p

    def on_tick(t, q, v, tau, c):
        meter.cfg_pin.update(q, v)
        dmin.append(meter.self_collision.compute_distances(meter.cfg_pin).min())

    log = loop.run(2.0, plan_fn, on_tick=on_tick)
    return np.array(dmin), log, loop


def test_rows_keep_gripper_off_trunk(make_controller, closed_loop):
    meter = make_controller()
    ctrl = make_controller()
    dmin, log, loop = _fold_run(ctrl, closed_loop, meter)
    d_s = ctrl.self_collision.d_safe
    # measured: 0.047 m with rows (d_safe 0.05), -0.002 m (touching) without
    assert dmin.min() > d_s - 0.01
    assert ctrl.fallback_ticks == 0
    assert np.max(np.abs(np.array(log.q)[:, 2] - loop.q0[2])) < 0.01

    free = make_controller("self_collision.enabled=false")
    dmin_free, _, _ = _fold_run(free, closed_loop, meter)
    assert dmin_free.min() < d_s - 0.03, "without rows the target drives the gripper into the trunk"


def test_rows_equal_full_point_jacobian(make_controller, home_q):
    """The generated rows of pairs on many joints: C = n^T (J_p2 - J_p1), l = (bound - d_dot) / T
    - n^T (J̇_p2 v - J̇_p1 v), d_dot = C v, with Pinocchio's point Jacobians and accelerations."""
    ctrl = make_controller()
    sc, cp, m = ctrl.self_collision, ctrl.cfg_pin, ctrl.model
    rng = np.random.default_rng(5)
    q = _near_pose(ctrl, home_q)
    v = rng.normal(scale=0.4, size=m.nv)
    cp.update(q, v)
    d = sc.compute_distances(cp)
    chosen = np.linspace(0, len(sc.pairs) - 1, sc.n_rows).astype(int)
    sc.set_rows(chosen)
    ctrl.qp_data.update()
    xi, T, d_s, d_i = sc.max_approach_speed, sc.horizon, sc.d_safe, sc.d_influence
    joints = set()
    for r, k in enumerate(chosen):
        p1, p2, n = sc.witness(k)
        pair = sc.pairs[k]
        J1, Jd1 = sc.point_jacobian(cp, pair.joint_arm, p1)   # Pinocchio's joint Jacobian, local motions
        J2, Jd2 = sc.point_jacobian(cp, pair.joint_body, p2)
        joints |= {pair.joint_arm, pair.joint_body}
        row = n @ (J2 - J1)
        d_dot = row @ v
        np.testing.assert_allclose(sc.C[r, :m.nv], row, atol=1e-12)
        assert np.all(sc.C[r, m.nv:] == 0.0) and sc.u[r] == QP_INFINITY
        np.testing.assert_allclose(sc.row_distance_rate[r], d_dot, atol=1e-12)
        bound = -xi * (d[k] - d_s) / (d_i - d_s)
        np.testing.assert_allclose(sc.l[r], (bound - d_dot) / T - n @ (Jd2 - Jd1), rtol=1e-12, atol=1e-9)
    assert len(joints) >= 6
    sc.set_rows(chosen[:2])                                     # fewer rows: the others inactive
    ctrl.qp_data.update()
    assert np.all(sc.C[2:] == 0.0) and np.all(sc.l[2:] == -QP_INFINITY) and np.all(sc.active_pairs[2:] == -1)


def test_cached_result_references_follow_new_states(make_controller, home_q):
    ctrl = make_controller()
    sc, cp = ctrl.self_collision, ctrl.cfg_pin
    seen = []
    for q in (home_q, _near_pose(ctrl, home_q)):
        cp.update(q, np.zeros(ctrl.model.nv))
        d = sc.compute_distances(cp).copy()
        fresh = np.array([r.min_distance for r in sc.geometry_data.distanceResults])
        assert np.array_equal(d, fresh)
        seen.append(d)
    assert not np.allclose(seen[0], seen[1])
