"""Joint-torque and leg-joint limits of the manipulation core (joint_limits.py) against Pinocchio,
as rows of the load's OCP, and in the load's closed loop."""

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robot_stack.models import robot
from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1 import joint_limits as jl
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.loop import Controller, ManipulationLoop
from robot_stack.scenarios.b1_z1.rigid_body import RigidBody
from robot_stack.scenarios.b1_z1_load import load_object as lo

STEP = ["closed_loop.height_reference=[[0.0, 0.0], [0.3, 0.10]]"]


def _settings(overrides=()):
    return scenario("b1_z1_load").settings(list(overrides))


def _nominal_error_model():
    return nominal_model(lo.INPUT_NAMES, lo.OUTPUT_NAMES)[0]


def _run_nominal(settings, task: str, duration_s: float):
    controller = Controller("nominal", *nominal_model(lo.INPUT_NAMES, lo.OUTPUT_NAMES), adapt=False)
    return ManipulationLoop(settings, lo.LoadObject, task, controller).run(duration_s)


@pytest.fixture(scope="module")
def b1_z1():
    return robot("b1_z1")


def _random_configuration(model, rng) -> np.ndarray:
    q = pin.neutral(model)
    q[0:3] = rng.normal(size=3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    q[7:] = rng.uniform(lo, hi)
    return q


def _pinocchio_torques(model, q, f_feet, f_ee) -> np.ndarray:
    """Actuated rows of rnea(q, 0, 0, fext) with the foot forces (ground on robot, world) at the
    feet and -f_ee (the load on the robot) at tool_point: g - J_c^T f + J_ee^T f_ee."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    pushes = [(f"{foot}_foot", f_feet[i]) for i, foot in enumerate(jl.FEET)] + [("tool_point", -f_ee)]
    for frame, f in pushes:
        fid = model.getFrameId(frame)
        p = data.oMf[fid].translation
        jid = model.frames[fid].parentJoint
        fext[jid] += data.oMi[jid].actInv(pin.Force(f, np.cross(p, f)))
    tau = pin.rnea(model, data, q, np.zeros(model.nv), np.zeros(model.nv), fext)
    return np.asarray(tau)[jl.velocity_indices(model)]


def _limit_rows_function(ocp):
    rows = next(c for c in ocp.constraints if c.name == "limits_upper")
    return ca.Function("rows", [ocp.x, ocp.u, ocp.p], [rows.expr])


def test_ocp_torque_rows_equal_pinocchio_rnea_with_external_forces(b1_z1):
    rng = np.random.default_rng(7)
    q = _random_configuration(b1_z1, rng)
    f_feet = rng.normal(scale=80.0, size=(4, 3))
    f_ee = rng.normal(scale=20.0, size=3)
    tau_max = jl.torque_limits(b1_z1, 1.0)
    limits = jl.JointLimits(tau_max, -0.1 * np.ones(6), 0.1 * np.ones(6))
    ocp = lo.build_ocp(_settings(), RigidBody(60.0, np.eye(3)), _nominal_error_model(), limits)
    p = ocp.default_parameters().copy()
    for name, value in jl.TorqueMap(b1_z1).parameters(q).items():
        b = ocp.parameter_block(name)
        p[b.offset: b.offset + b.size] = value
    u = np.concatenate([f_feet.reshape(-1), f_ee, [0.0, 0.0]])      # slacks zero
    rows = np.array(_limit_rows_function(ocp)(np.zeros(lo.NX), u, p)).reshape(-1)
    got = rows[3: 3 + jl.N_TAU] * tau_max                             # after the 3 reach rows
    want = _pinocchio_torques(b1_z1, q, f_feet, f_ee)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(jl.joint_torques_numpy(u[:15], jl.TorqueMap(b1_z1).parameters(q)), want,
                               rtol=1e-9, atol=1e-9)


def test_base_pose_box_keeps_the_leg_joints_inside_their_limits(b1_z1):
    """Random base poses inside the box: the legs' IK (feet fixed) stays within the URDF ranges."""
    from sim_bridge.plant import Plant

    q0 = Plant("load_sin_w2").step(0.0, {})["ground_truth"]["q_pin"]
    margin = 0.05
    lo, hi = jl.base_pose_box(b1_z1, q0, margin, np.array([0.3, 0.3, 0.3, 0.6, 0.6, 0.6]))
    assert np.all(lo < 0) and np.all(hi > 0)
    assert hi[2] - lo[2] > 0.05                    # not degenerate: several cm of height
    data = b1_z1.createData()
    tm = jl.TorqueMap(b1_z1)
    pin.framesForwardKinematics(b1_z1, data, q0)
    feet = np.array([data.oMf[f].translation.copy() for f in tm.foot_ids])
    qi = jl.configuration_indices(b1_z1, jl.LEG_JOINTS)
    rng = np.random.default_rng(2)
    for _ in range(20):
        delta = rng.uniform(lo, hi)
        q = jl.leg_inverse_kinematics(b1_z1, data, jl._pose_q(q0, delta), tm.foot_ids, feet)
        assert q is not None
        pin.framesForwardKinematics(b1_z1, data, q)
        np.testing.assert_allclose([data.oMf[f].translation for f in tm.foot_ids], feet, atol=1e-6)
        assert np.all(q[qi] >= b1_z1.lowerPositionLimit[qi]) and np.all(q[qi] <= b1_z1.upperPositionLimit[qi])
    # far outside the box along z (base 0.3 m up) the legs cannot reach: no IK solution or a limit hit
    q = jl.leg_inverse_kinematics(b1_z1, data, jl._pose_q(q0, np.array([0, 0, 0.3, 0, 0, 0])), tm.foot_ids, feet)
    assert q is None or np.any(q[qi] > b1_z1.upperPositionLimit[qi] - margin) or \
        np.any(q[qi] < b1_z1.lowerPositionLimit[qi] + margin)


def test_base_box_disk_cache_returns_the_search_and_keys_on_its_inputs(b1_z1, tmp_path, monkeypatch):
    """The box read back from the disk cache equals a fresh search bit for bit; another margin,
    q0 or model limit is another key (so never a stale box)."""
    from sim_bridge.plant import Plant

    monkeypatch.setenv("ROBOT_STACK_CACHE", str(tmp_path))
    monkeypatch.setattr(jl, "_BOX_CACHE", {})
    q0 = Plant("load_sin_w2").step(0.0, {})["ground_truth"]["q_pin"]
    search = (0.05, 0.05, 0.05, 0.1, 0.1, 0.1)
    first = jl.joint_limits_at(b1_z1, q0, 1.0, 0.05, search)
    assert len(list((tmp_path / "joint_limits").glob("*.npz"))) == 1
    monkeypatch.setattr(jl, "_BOX_CACHE", {})         # a new process: only the disk remains
    monkeypatch.setattr(jl, "base_pose_box", lambda *a, **k: pytest.fail("searched despite the disk cache"))
    again = jl.joint_limits_at(b1_z1, q0, 1.0, 0.05, search)
    monkeypatch.undo()
    fresh_lo, fresh_hi = jl.base_pose_box(b1_z1, q0, 0.05, np.array(search))
    for limits in (first, again):
        assert np.array_equal(limits.base_box_lo, fresh_lo) and np.array_equal(limits.base_box_hi, fresh_hi)
    key = jl.box_cache_key(b1_z1, q0, 0.05, search)
    assert jl.box_cache_key(b1_z1, q0, 0.06, search) != key
    q1 = q0.copy()
    q1[2] += 1e-3
    assert jl.box_cache_key(b1_z1, q1, 0.05, search) != key
    other = b1_z1.copy()
    other.upperPositionLimit[9] -= 0.01
    assert jl.box_cache_key(other, q0, 0.05, search) != key


def test_joint_limit_arguments_are_checked(b1_z1):
    with pytest.raises(ValueError, match="scale"):
        jl.torque_limits(b1_z1, 0.0)
    with pytest.raises(ValueError, match="q must be"):
        jl.TorqueMap(b1_z1).parameters(np.full(b1_z1.nq, np.nan))
    bad = jl.JointLimits(np.ones(3), -np.ones(6), np.ones(6))
    with pytest.raises(ValueError, match="tau_max"):
        lo.build_ocp(_settings(), RigidBody(60.0, np.eye(3)), _nominal_error_model(), bad)


def test_closed_loop_keeps_a_torque_limit_the_unconstrained_plan_violates():
    """Half the URDF effort: joint3 (the arm's elbow) needs ~0.45 of its 30 N m to hold the load and
    ~0.57 to lift it 10 cm quickly. With the rows priced at zero the plan exceeds the halved limit;
    with the configured price it keeps it (the shared slack stays ~0)."""
    free = _settings(STEP + ["bounds.torque_limit_scale=0.5", "bounds.limits_l1=0.0", "bounds.limits_l2=1e-9"])
    priced = _settings(STEP + ["bounds.torque_limit_scale=0.5"])
    j3 = jl.LIMITED_JOINTS.index("joint3")
    r_free = _run_nominal(free, "load_sin_w2", 1.2)
    r_priced = _run_nominal(priced, "load_sin_w2", 1.2)
    frac_free = np.abs(r_free.tau_plan[:, j3]) / r_free.tau_max[j3]
    frac_priced = np.abs(r_priced.tau_plan[:, j3]) / r_priced.tau_max[j3]
    assert frac_free.max() > 1.05
    assert frac_priced.max() < 1.01
    assert np.all(np.abs(r_priced.tau_plan) <= 1.01 * r_priced.tau_max)
    # the load still rises toward its reference (more slowly)
    assert r_priced.object_q[-1, 2] - r_priced.object_q[0, 2] > 0.03
