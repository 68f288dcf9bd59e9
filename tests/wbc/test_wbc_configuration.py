"""WbcConfiguration's per-tick terms equal Pinocchio's, compiled and on CasADi's VM."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from robot_stack.codegen import CodegenOptions
from robot_stack.models import robot
from robot_stack.wbc.configuration import WbcConfiguration

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
POINTS = ["FR_foot", "FL_foot", "RR_foot", "RL_foot", "tool_point"]


def _random_state(model, rng):
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    q[0:3] = rng.normal(size=3)
    return q, rng.normal(size=model.nv)


@pytest.mark.parametrize("compiled", [True, False])
def test_frame_terms_match_pinocchio(compiled):
    model = robot("b1_z1")
    cfg = WbcConfiguration(model, "base", POINTS, CodegenOptions(codegen=compiled))
    rng = np.random.default_rng(3)
    d = model.createData()
    for _ in range(5):
        q, v = _random_state(model, rng)
        cfg.update(q, v)
        pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, d, q)
        pin.updateFramePlacements(model, d)
        for name in POINTS + ["base"]:
            fid = model.getFrameId(name)
            J = pin.getFrameJacobian(model, d, fid, LWA)
            acc = pin.getFrameClassicalAcceleration(model, d, fid, LWA)
            vel = pin.getFrameVelocity(model, d, fid, LWA)
            if name == "base":
                np.testing.assert_allclose(cfg.J_base, J, atol=1e-12)
                np.testing.assert_allclose(cfg.Jdot_v_base, np.concatenate([acc.linear, acc.angular]), atol=1e-10)
                np.testing.assert_allclose(cfg.base_vel_world, np.concatenate([vel.linear, vel.angular]), atol=1e-12)
                np.testing.assert_allclose(cfg.base_pos_world, d.oMf[fid].translation, atol=1e-12)
                np.testing.assert_allclose(cfg.R_base, d.oMf[fid].rotation, atol=1e-12)
            else:
                np.testing.assert_allclose(cfg.J_point[name], J[0:3], atol=1e-12)
                np.testing.assert_allclose(cfg.Jdot_v_point[name], acc.linear, atol=1e-10)
                np.testing.assert_allclose(cfg.vel_point_world[name], vel.linear, atol=1e-12)
                np.testing.assert_allclose(cfg.pos_point_world[name], d.oMf[fid].translation, atol=1e-12)
        M = pin.crba(model, d, q)
        np.testing.assert_allclose(cfg.M, np.triu(M) + np.triu(M, 1).T, atol=1e-12)
        np.testing.assert_allclose(cfg.h, pin.rnea(model, d, q, v, np.zeros(model.nv)) + model.damping * v,
                                   atol=1e-10)
    # the stacks and the per-frame views are the same memory
    assert np.shares_memory(cfg.J_points, cfg.J_point["tool_point"])
    assert np.shares_memory(cfg.pos_points, cfg.pos_point_world["FL_foot"])


def test_unknown_frame_is_named():
    with pytest.raises(ValueError, match="no frame 'nose'"):
        WbcConfiguration(robot("b1_z1"), "base", ["nose"])


def test_joint_motions_match_pinocchio_world_convention():
    model = robot("b1_z1")
    cfg = WbcConfiguration(model, "base", POINTS)
    q, v = _random_state(model, np.random.default_rng(8))
    cfg.update(q, v)
    d = model.createData()
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, d, q)
    np.testing.assert_array_equal(cfg.joint_velocity_world[0], 0.0)
    for j in range(1, model.njoints):
        vel = d.oMi[j].act(d.v[j])     # local -> world axes about the world origin
        acc = d.oMi[j].act(d.a[j])
        np.testing.assert_allclose(cfg.joint_velocity_world[j], np.concatenate([vel.linear, vel.angular]),
                                   atol=1e-12)
        np.testing.assert_allclose(cfg.joint_drift_world[j], np.concatenate([acc.linear, acc.angular]), atol=1e-10)
    np.testing.assert_allclose(cfg.J_world, d.J, atol=1e-12)   # the world Jacobian the rows use
    for j in range(1, model.njoints):                            # the placements the distances use
        np.testing.assert_allclose(cfg.data.oMi[j].homogeneous, d.oMi[j].homogeneous, atol=1e-12)


def test_point_acceleration_map_equals_pinocchio_classical_acceleration():
    model = robot("b1_z1")
    cfg = WbcConfiguration(model, "base", POINTS)
    rng = np.random.default_rng(9)
    q, v = _random_state(model, rng)
    cfg.update(q, v)
    d = model.createData()
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    for j in range(1, model.njoints):
        r_local = rng.normal(size=3) * 0.2          # a point fixed to joint j's body
        p = d.oMi[j].act(r_local)
        # Pinocchio: classical acceleration of the point = that of a frame placed there
        local = pin.SE3(np.eye(3), r_local)
        vel, acc = local.actInv(d.v[j]), local.actInv(d.a[j])
        want = d.oMi[j].rotation @ (acc.linear + np.cross(vel.angular, vel.linear))
        got = cfg.joint_point_acc_offset[j] + cfg.joint_point_acc_gain[j] @ p
        np.testing.assert_allclose(got, want, atol=1e-10)
