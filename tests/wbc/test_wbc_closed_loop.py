"""B1 + Z1 in MuJoCo under the whole-body QP (ground-truth state): standing, push, tracking."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

HEIGHT_BOUND = 0.05   # m, "never falls": base height within +-5 cm of the start


def _hold(ctrl):
    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        return p
    return plan_fn


def test_stands_five_seconds(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    log = loop.run(5.0, _hold(ctrl))
    _, q, _, _ = log.arrays()
    err = q[:, 0:3] - loop.q0[0:3]
    # measured: height error ~2e-4 m max, xy drift ~1e-4 m
    assert np.max(np.abs(err[:, 2])) < 2e-3
    assert np.max(np.linalg.norm(err[:, 0:2], axis=1)) < 5e-3
    assert ctrl.fallback_ticks == 0
    assert all(m == "qp" for m in log.mode)


def test_recovers_from_lateral_push(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    log = loop.run(2.5, _hold(ctrl), push=(0.3, 0.5, (0.0, 300.0, 0.0)))
    t, q, _, _ = log.arrays()
    dy = q[:, 1] - loop.q0[1]
    assert np.max(np.abs(dy)) > 5e-3, "the push must actually move the robot"
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < HEIGHT_BOUND
    assert np.max(np.abs(dy[t > 2.0])) < 0.01          # back near the start
    R = pin.Quaternion(q[-1, 3:7]).toRotationMatrix()
    assert R[2, 2] > np.cos(0.05)                        # upright
    assert ctrl.fallback_ticks == 0


def test_tracks_base_height_change(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    dz = -0.06

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.leg_q = None                       # legs follow the base, not the start posture
        if t >= 0.2:
            p.base_pos_world[2] += dz
        return p

    log = loop.run(2.0, plan_fn)
    t, q, _, _ = log.arrays()
    assert abs(q[-1, 2] - (loop.q0[2] + dz)) < 3e-3
    assert np.max(np.abs(q[:, 0:2] - loop.q0[0:2])) < 0.01
    assert ctrl.fallback_ticks == 0


def test_tracks_arm_joint_target(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    arm = ctrl.arm_task.q_indices
    target = loop.q0[arm] + np.array([0.4, 0.5, -0.5, 0.3, -0.3, 0.4])

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.arm_q = target.copy()
        return p

    log = loop.run(2.0, plan_fn)
    _, q, _, _ = log.arrays()
    assert np.max(np.abs(q[-1, arm] - target)) < 0.01
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < 0.01   # the base barely moves
    assert ctrl.fallback_ticks == 0


def test_tracks_end_effector_target(make_controller, closed_loop):
    ctrl = make_controller("tasks.arm.weight=0.0")          # the EE task alone drives the arm
    loop = closed_loop(ctrl)
    cp = ctrl.cfg_pin
    cp.update(loop.q0, np.zeros(ctrl.model.nv))
    ee0 = cp.pos_point_world[ctrl.ee_frame].copy()
    target = ee0 + np.array([0.08, -0.05, 0.06])

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.ee_pos_world = target
        return p

    loop.run(2.0, plan_fn)
    q = loop.out["ground_truth"]["q_pin"]
    cp.update(q, np.zeros(ctrl.model.nv))
    assert np.linalg.norm(cp.pos_point_world[ctrl.ee_frame] - target) < 5e-3
    assert ctrl.fallback_ticks == 0
