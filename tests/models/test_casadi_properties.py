"""Checks of the transcription that do not go through Pinocchio's numbers:
time derivatives by CasADi's own differentiation along q(t) = q (+) v t,
properties of M, and the MX calling path."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from casadi_test_support import assert_close, evaluate, random_states


def _along_motion(robot, expr_of_q, q_num, v_num):
    """d/dt expr(q (+) v t) at t = 0, and expr(q), as numbers."""
    q, v, t = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv), ca.SX.sym("t")
    expr = expr_of_q(robot.integrate(q, v, t), v)
    f = ca.Function("f", [q, v, t], [ca.jacobian(expr, t)])
    return evaluate(f, q_num, v_num, 0.0)[0]


def test_classical_drift_is_time_derivative_of_aligned_jacobian(case):
    """frame_classical_acceleration_drift(LOCAL_WORLD_ALIGNED) = dJ/dt v for
    J = frame_jacobian(LOCAL_WORLD_ALIGNED); the spatial drift in LOCAL and WORLD
    is dJ/dt v for those Jacobians."""
    robot = case.robot
    for q, v, _, _ in random_states(case.model, 21, n=2):
        for fid in case.frames[:2]:
            for reference, name in (("LOCAL_WORLD_ALIGNED", "frame_classical_acceleration_drift"),
                                    ("LOCAL", "frame_acceleration_drift"),
                                    ("WORLD", "frame_acceleration_drift")):
                jdot_v = _along_motion(robot, lambda qq, vv: ca.mtimes(
                    robot.frame_jacobian(qq, fid, reference), vv), q, v)
                drift = evaluate(robot.function(name, frame=fid, reference=reference), q, v)[0]
                assert_close(drift, jdot_v)


def test_aligned_velocity_is_derivative_of_placement(case):
    robot = case.robot
    for q, v, _, _ in random_states(case.model, 22, n=2):
        fid = case.frames[0]
        dp = _along_motion(robot, lambda qq, vv: robot.frame_placement(qq, fid)[0], q, v)
        vel = evaluate(robot.function("frame_velocity", frame=fid, reference="LOCAL_WORLD_ALIGNED"), q, v)[0]
        assert_close(vel[:3], dp)


def test_linear_centroidal_momentum_is_mass_times_com_velocity(case):
    robot = case.robot
    for q, v, _, _ in random_states(case.model, 23, n=2):
        dcom = _along_motion(robot, lambda qq, vv: robot.com(qq), q, v)
        h = evaluate(robot.function("centroidal_momentum"), q, v)[0]
        assert_close(h[:3], robot.total_mass * dcom)


def test_mass_matrix_is_positive_definite(case):
    f = case.robot.function("crba")
    for q, _, _, _ in random_states(case.model, 24):
        assert np.linalg.eigvalsh(evaluate(f, q)[0]).min() > 0


def test_integrate_has_finite_derivatives_at_zero_velocity(case):
    """The exponential's series branch keeps d(q (+) v dt)/dv finite at v = 0,
    equal to central differences of pinocchio.integrate."""
    robot = case.robot
    q, v, dt = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv), ca.SX.sym("dt")
    f = ca.Function("J", [q, v, dt], [ca.jacobian(robot.integrate(q, v, dt), v)])
    q0 = random_states(case.model, 25, n=1)[0][0]
    J = evaluate(f, q0, np.zeros(robot.nv), 0.1)[0]
    assert np.all(np.isfinite(J))
    step = 1e-6
    fd = np.column_stack([(pin.integrate(case.model, q0, 0.1 * step * e) - pin.integrate(case.model, q0, -0.1 * step * e))
                          / (2 * step) for e in np.eye(robot.nv)])
    assert_close(J, fd, tol=1e-7)


def test_mx_inputs_call_the_sx_function(case):
    """With MX arguments, methods return a call of the cached SX Function (no
    inlining into the MX graph) with the same values."""
    robot = case.robot
    q, v, tau = ca.MX.sym("q", robot.nq), ca.MX.sym("v", robot.nv), ca.MX.sym("tau", robot.nv)
    fid = case.frames[0]
    g = ca.Function("g", [q, v, tau], [robot.aba(q, v, tau), robot.frame_placement(q, fid)[0],
                                       robot.frame_jacobian(q, fid, "LOCAL")])
    q0, v0, _, tau0 = random_states(case.model, 26, n=1)[0]
    out = evaluate(g, q0, v0, tau0)
    assert_close(out[0], evaluate(robot.function("aba"), q0, v0, tau0)[0])
    assert_close(out[1], evaluate(robot.function("frame_placement", frame=fid), q0)[0])
    assert_close(out[2], evaluate(robot.function("frame_jacobian", frame=fid, reference="LOCAL"), q0)[0])


def test_pinocchio_reference_frame_enum_is_accepted(case):
    fid = case.frames[0]
    a = case.robot.function("frame_jacobian", frame=fid, reference=pin.ReferenceFrame.WORLD)
    assert a is case.robot.function("frame_jacobian", frame=fid, reference="WORLD")


def _revolute_chain(n: int):
    model = pin.Model()
    parent = 0
    for k in range(n):
        joint = (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)[k % 3]()
        parent = model.addJoint(parent, joint, pin.SE3(np.eye(3), np.array([0.0, 0.1, 0.3])), f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.3), pin.SE3.Identity())
    return model


def test_rnea_graph_grows_linearly_with_the_chain():
    """No per-joint blow-up: the code-generated RNEA of a 24-joint chain has at
    most 2.2x the instructions of a 12-joint chain (RNEA is O(n))."""
    from robot_stack.models.casadi_robot import CasadiRobot

    small = CasadiRobot(_revolute_chain(12)).function("rnea").n_instructions()
    large = CasadiRobot(_revolute_chain(24)).function("rnea").n_instructions()
    assert large <= 2.2 * small, (small, large)


def test_joint_placements(case):
    data = case.model.createData()
    q_sym = ca.SX.sym("q", case.robot.nq)
    outputs = []
    for j in range(case.model.njoints):
        outputs.extend(case.robot.joint_placement(q_sym, j))
    f = ca.Function("placements", [q_sym], outputs)
    for q, _, _, _ in random_states(case.model, 27, n=2):
        pin.forwardKinematics(case.model, data, q)
        values = evaluate(f, q)
        for j in range(case.model.njoints):
            assert_close(values[2 * j], data.oMi[j].translation)
            assert_close(values[2 * j + 1], data.oMi[j].rotation)


def test_difference_has_finite_derivatives_at_equal_configurations(case):
    """d difference(q0, q1) / d q1 at q1 = q0 is finite (series branches), and
    composed with d integrate / d v it is the identity on the tangent space."""
    robot = case.robot
    q0s, q1s, v = ca.SX.sym("q0", robot.nq), ca.SX.sym("q1", robot.nq), ca.SX.sym("v", robot.nv)
    chained = robot.difference(q0s, robot.integrate(q1s, v, 1.0))
    f = ca.Function("J", [q0s, q1s, v], [ca.jacobian(chained, v)])
    q0 = random_states(case.model, 28, n=1)[0][0]
    J = evaluate(f, q0, q0, np.zeros(robot.nv))[0]
    assert np.all(np.isfinite(J))
    assert_close(J, np.eye(robot.nv))
