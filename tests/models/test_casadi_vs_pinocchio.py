"""The CasADi transcription equals Pinocchio's numeric algorithms to 1e-9
(relative to the quantity's magnitude, at least 1e-9 absolute), at random
states, for B1 + Z1, a ballbot-shaped chain, Pinocchio's sample manipulator and
a tree with every other supported joint kind."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from casadi_test_support import assert_close, evaluate, get_case, random_states

REFERENCES = ["LOCAL", "WORLD", "LOCAL_WORLD_ALIGNED"]


def _mass_matrix(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def test_rnea(case):
    f = case.robot.function("rnea")
    data = case.model.createData()
    for q, v, a, _ in random_states(case.model, 1):
        assert_close(evaluate(f, q, v, a)[0], pin.rnea(case.model, data, q, v, a))


def test_mass_matrix(case):
    f = case.robot.function("crba")
    data = case.model.createData()
    for q, _, _, _ in random_states(case.model, 2):
        M = evaluate(f, q)[0]
        assert_close(M, _mass_matrix(case.model, data, q))
        assert np.array_equal(M, M.T)


def test_nonlinear_effects_and_gravity(case):
    f_nle, f_g = case.robot.function("nle"), case.robot.function("generalized_gravity")
    data = case.model.createData()
    for q, v, _, _ in random_states(case.model, 3):
        assert_close(evaluate(f_nle, q, v)[0], pin.nonLinearEffects(case.model, data, q, v))
        assert_close(evaluate(f_g, q)[0], pin.computeGeneralizedGravity(case.model, data, q))


def test_forward_dynamics(case):
    f = case.robot.function("aba")
    data = case.model.createData()
    for q, v, _, tau in random_states(case.model, 4):
        assert_close(evaluate(f, q, v, tau)[0], pin.aba(case.model, data, q, v, tau))


def test_forward_dynamics_inverts_rnea(case):
    f_aba, f_rnea = case.robot.function("aba"), case.robot.function("rnea")
    for q, v, a, _ in random_states(case.model, 5):
        tau = evaluate(f_rnea, q, v, a)[0]
        assert_close(evaluate(f_aba, q, v, tau)[0], a)


def test_mass_matrix_solve_matrix_rhs(case):
    """M^{-1} B for a matrix right-hand side, through the tree-sparse LDL^T."""
    import casadi as ca

    q_sym = ca.SX.sym("q", case.robot.nq)
    rhs = np.arange(case.robot.nv * 2, dtype=float).reshape(case.robot.nv, 2) - case.robot.nv
    X = case.robot.mass_matrix_solve(case.robot.crba(q_sym), rhs)
    f = ca.Function("solve", [q_sym], [X])
    data = case.model.createData()
    for q, _, _, _ in random_states(case.model, 6, n=1):
        assert_close(evaluate(f, q)[0], np.linalg.solve(_mass_matrix(case.model, data, q), rhs))


def test_center_of_mass(case):
    f = case.robot.function("com")
    data = case.model.createData()
    for q, _, _, _ in random_states(case.model, 7):
        assert_close(evaluate(f, q)[0], pin.centerOfMass(case.model, data, q))


def test_centroidal_momentum_and_matrix(case):
    f_h, f_A = case.robot.function("centroidal_momentum"), case.robot.function("centroidal_momentum_matrix")
    data = case.model.createData()
    for q, v, _, _ in random_states(case.model, 8):
        assert_close(evaluate(f_h, q, v)[0], pin.computeCentroidalMomentum(case.model, data, q, v).vector)
        assert_close(evaluate(f_A, q)[0], pin.computeCentroidalMap(case.model, data, q))


def test_integrate(case):
    f = case.robot.function("integrate")
    for q, v, _, _ in random_states(case.model, 9):
        for dt in (0.01, 0.5):
            assert_close(evaluate(f, q, v, dt)[0], pin.integrate(case.model, q, v * dt))


def test_integrate_small_and_zero_rotation(case):
    """The series branch of the exponential (|w dt|^2 below the threshold) and
    exactly zero rotation agree with Pinocchio too."""
    f = case.robot.function("integrate")
    for q, v, _, _ in random_states(case.model, 10, n=1):
        for scale in (0.0, 1e-3, 1e-7):
            v_small = v.copy()
            for j in case.model.joints[1:]:
                if j.shortname() == "JointModelFreeFlyer":
                    v_small[j.idx_v + 3:j.idx_v + 6] *= scale
            assert_close(evaluate(f, q, v_small, 0.1)[0], pin.integrate(case.model, q, 0.1 * v_small))


def test_frame_placements(case):
    f_by_frame = {fid: case.robot.function("frame_placement", frame=fid) for fid in case.frames}
    data = case.model.createData()
    for q, _, _, _ in random_states(case.model, 11):
        pin.framesForwardKinematics(case.model, data, q)
        for fid, f in f_by_frame.items():
            translation, rotation = evaluate(f, q)
            assert_close(translation, data.oMf[fid].translation)
            assert_close(rotation, data.oMf[fid].rotation)


@pytest.mark.parametrize("reference", REFERENCES)
def test_frame_jacobians(case, reference):
    ref = getattr(pin.ReferenceFrame, reference)
    fs = {fid: case.robot.function("frame_jacobian", frame=fid, reference=reference) for fid in case.frames}
    data = case.model.createData()
    for q, _, _, _ in random_states(case.model, 12):
        pin.computeJointJacobians(case.model, data, q)
        pin.updateFramePlacements(case.model, data)
        for fid, f in fs.items():
            assert_close(evaluate(f, q)[0], pin.getFrameJacobian(case.model, data, fid, ref))


@pytest.mark.parametrize("reference", REFERENCES)
def test_frame_velocity_and_acceleration_drifts(case, reference):
    """Frame velocity, spatial and classical acceleration at a = 0 equal
    Pinocchio's getFrameVelocity / getFrameAcceleration /
    getFrameClassicalAcceleration after forwardKinematics(q, v, 0)."""
    ref = getattr(pin.ReferenceFrame, reference)
    robot = case.robot
    data = case.model.createData()
    for q, v, _, _ in random_states(case.model, 13):
        pin.forwardKinematics(case.model, data, q, v, np.zeros(case.model.nv))
        pin.updateFramePlacements(case.model, data)
        for fid in case.frames:
            vel = evaluate(robot.function("frame_velocity", frame=fid, reference=reference), q, v)[0]
            spatial = evaluate(robot.function("frame_acceleration_drift", frame=fid, reference=reference), q, v)[0]
            classical = evaluate(robot.function("frame_classical_acceleration_drift", frame=fid,
                                                reference=reference), q, v)[0]
            assert_close(vel, pin.getFrameVelocity(case.model, data, fid, ref).vector)
            assert_close(spatial, pin.getFrameAcceleration(case.model, data, fid, ref).vector)
            assert_close(classical, pin.getFrameClassicalAcceleration(case.model, data, fid, ref).vector)


def _coordinates_per_tangent(robot, q):
    """d (q (+) delta) / d delta at delta = 0 (nq, nv): maps our d/dq (in
    coordinates) to Pinocchio's tangent-space derivatives."""
    import casadi as ca

    qs, delta = ca.SX.sym("q", robot.nq), ca.SX.sym("delta", robot.nv)
    f = ca.Function("J", [qs, delta], [ca.jacobian(robot.integrate(qs, delta, 1.0), delta)])
    return evaluate(f, q, np.zeros(robot.nv))[0]


def _has_spherical_zyx(model) -> bool:
    return any(j.shortname() == "JointModelSphericalZYX" for j in model.joints)


def _tangent_central_difference(model, fun, q, step: float = 1e-6) -> np.ndarray:
    """d fun(q (+) delta) / d delta at 0 by central differences (nv columns)."""
    return np.column_stack([(fun(pin.integrate(model, q, step * e)) - fun(pin.integrate(model, q, -step * e)))
                            / (2 * step) for e in np.eye(model.nv)])


def _central_difference(fun, x, step: float = 1e-6) -> np.ndarray:
    return np.column_stack([(fun(x + step * e) - fun(x - step * e)) / (2 * step) for e in np.eye(x.size)])


def _check_rnea_derivatives(case):
    """Against computeRNEADerivatives and against central differences of
    Pinocchio's rnea. Pinocchio's analytical d tau/d q and d tau/d v are wrong
    for SphericalZYX (they miss the q-dependence of its S and c: off by tens of
    N m on the ballbot chain, while ours agrees with finite differences), so
    there only the finite differences judge them."""
    f = case.robot.function("rnea_derivatives")
    data = case.model.createData()
    for q, v, a, _ in random_states(case.model, 14, n=2):
        dq, dv, da = evaluate(f, q, v, a)
        dq_tangent = dq @ _coordinates_per_tangent(case.robot, q)
        ref_dq, ref_dv, ref_da = pin.computeRNEADerivatives(case.model, data, q, v, a)
        if not _has_spherical_zyx(case.model):
            assert_close(dq_tangent, ref_dq)
            assert_close(dv, ref_dv)
        fd = _tangent_central_difference(case.model, lambda qq: pin.rnea(case.model, data, qq, v, a), q)
        assert_close(dq_tangent, fd, tol=1e-6)
        assert_close(dv, _central_difference(lambda vv: pin.rnea(case.model, data, q, vv, a), v), tol=1e-6)
        assert_close(da, np.triu(ref_da) + np.triu(ref_da, 1).T)


def _check_aba_derivatives(case):
    f = case.robot.function("aba_derivatives")
    data = case.model.createData()
    for q, v, _, tau in random_states(case.model, 15, n=2):
        a, dq, dv, dtau = evaluate(f, q, v, tau)
        dq_tangent = dq @ _coordinates_per_tangent(case.robot, q)
        pin.computeABADerivatives(case.model, data, q, v, tau)
        assert_close(a, data.ddq)
        if not _has_spherical_zyx(case.model):
            assert_close(dq_tangent, data.ddq_dq)
            assert_close(dv, data.ddq_dv)
        scratch = case.model.createData()
        fd = _tangent_central_difference(case.model, lambda qq: pin.aba(case.model, scratch, qq, v, tau), q)
        assert_close(dq_tangent, fd, tol=1e-6)
        assert_close(dv, _central_difference(lambda vv: pin.aba(case.model, scratch, q, vv, tau), v), tol=1e-6)
        assert_close(dtau, np.triu(data.Minv) + np.triu(data.Minv, 1).T)


def test_rnea_derivatives(small_case):
    _check_rnea_derivatives(small_case)


def test_aba_derivatives(small_case):
    _check_aba_derivatives(small_case)


@pytest.mark.slow
def test_rnea_derivatives_b1_z1():
    _check_rnea_derivatives(get_case("b1_z1"))


@pytest.mark.slow
def test_aba_derivatives_b1_z1():
    _check_aba_derivatives(get_case("b1_z1"))


def _same_quaternion_sign(model, q, reference):
    """q with each free-flyer quaternion negated where it is the opposite sign of
    reference's (q and -q are the same rotation)."""
    q = q.copy()
    for j in model.joints[1:]:
        if j.shortname() == "JointModelFreeFlyer":
            s = slice(j.idx_q + 3, j.idx_q + 7)
            if q[s] @ reference[s] < 0:
                q[s] = -q[s]
    return q


def test_difference(case):
    """difference(q0, q1) equals pinocchio.difference and inverts integrate, for
    far-apart configurations, nearby ones (the series branches) and q0 = q1."""
    f_diff, f_int = case.robot.function("difference"), case.robot.function("integrate")
    states = random_states(case.model, 16, n=4)
    for (q0, v, _, _), (q1, _, _, _) in zip(states[:2], states[2:]):
        for target in (q1, pin.integrate(case.model, q0, 1e-4 * v), pin.integrate(case.model, q0, 1e-9 * v), q0):
            d = evaluate(f_diff, q0, target)[0]
            assert_close(d, pin.difference(case.model, q0, target))
            assert_close(_same_quaternion_sign(case.model, evaluate(f_int, q0, d, 1.0)[0].ravel(), target), target)


@pytest.mark.parametrize("reference", REFERENCES)
def test_frame_motions_one_pass_equals_pinocchio(case, reference):
    """frame_motions (all frames from one forward pass) equals Pinocchio's placements,
    Jacobians, velocities and acceleration drifts."""
    import casadi as ca

    ref = getattr(pin.ReferenceFrame, reference)
    model = case.model
    qs, vs = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv)
    motions = case.robot.frame_motions(qs, vs, case.frames, reference)
    f = ca.Function("motions", [qs, vs], [e for m in motions for e in (m.translation, m.rotation, m.jacobian,
                                                                       m.velocity, m.drift, m.classical_drift)])
    data = model.createData()
    for q, v, _, _ in random_states(model, 14, 4):
        pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        out = evaluate(f, q, v)
        for i, fid in enumerate(case.frames):
            p, R, J, vel, drift, classical = out[6 * i:6 * i + 6]
            assert_close(p.reshape(-1), data.oMf[fid].translation)
            assert_close(R, data.oMf[fid].rotation)
            assert_close(J, pin.getFrameJacobian(model, data, fid, ref))
            assert_close(vel.reshape(-1), pin.getFrameVelocity(model, data, fid, ref).vector)
            assert_close(drift.reshape(-1), pin.getFrameAcceleration(model, data, fid, ref).vector)
            assert_close(classical.reshape(-1), pin.getFrameClassicalAcceleration(model, data, fid, ref).vector)
