"""MuJoCo's mass matrix and bias forces equal Pinocchio's after the state conversion."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from robot_stack.models import robot
from robot_stack.models.b1_z1_description import b1_z1_mjcf_path, example_robot_data_dir
from robot_stack.models.state_conversion import (BallbotMap, FreeFlyerMap, quat_wxyz_to_xyzw,
                                                  quat_xyzw_to_wxyz, rotation_from_zyx, zyx_from_rotation)
from sim_bridge import scenes

RTOL = 1e-6


def _full_mass_matrix(m, d):
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("scene", ["b1_z1", "b1_z1_load", "b1_z1_door"])
def test_b1_z1_mass_matrix_and_bias_match_pinocchio(scene):
    m = scenes.build(scene)
    d = mujoco.MjData(m)
    pm = robot("b1_z1")
    pd = pm.createData()
    fmap = FreeFlyerMap.from_models(m, pm)
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq))
        v = rng.normal(size=pm.nv) * 2.0
        d.qvel[:] = 0.0
        fmap.write_mj(q, v, d.qpos, d.qvel)
        mujoco.mj_forward(m, d)
        M_mj = _full_mass_matrix(m, d)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        h_pin = pin.nle(pm, pd, q, v)
        if scene == "b1_z1_load":
            # The load rides on the gripper: compare against Pinocchio with the load appended.
            pm_load = pm.copy()
            tp = pm_load.frames[pm_load.getFrameId("tool_point")]  # placement in its joint's frame
            load = scenes.scene_config("b1_z1_load").table("load")
            mass, r = load.positive("mass"), load.positive("radius")
            pm_load.appendBodyToJoint(tp.parentJoint, pin.Inertia(mass, np.zeros(3), np.eye(3) * 0.4 * mass * r**2),
                                      tp.placement)
            pdl = pm_load.createData()
            M_pin = pin.crba(pm_load, pdl, q)
            M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
            h_pin = pin.nle(pm_load, pdl, q, v)
        assert _rel(fmap.mass_matrix_from_mj(M_mj, d.qpos), M_pin) < RTOL
        assert _rel(fmap.bias_from_mj(d.qfrc_bias, M_mj, d.qpos, d.qvel), h_pin) < RTOL
        # and the conversion round-trips
        np.testing.assert_allclose(fmap.q_from_mj(d.qpos), q, atol=1e-12)
        np.testing.assert_allclose(fmap.v_from_mj(d.qpos, d.qvel), v, atol=1e-12)


def test_bias_without_the_frame_term_is_wrong():
    """The -omega x v term matters: dropping it breaks the agreement (guards the conversion)."""
    m = scenes.build("b1_z1")
    d = mujoco.MjData(m)
    pm = robot("b1_z1")
    fmap = FreeFlyerMap.from_models(m, pm)
    q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq))
    v = np.random.default_rng(2).normal(size=pm.nv) * 2.0
    fmap.write_mj(q, v, d.qpos, d.qvel)
    mujoco.mj_forward(m, d)
    T = fmap.velocity_map(d.qpos)
    naive = T.T @ d.qfrc_bias
    assert _rel(naive, pin.nle(pm, pm.createData(), q, v)) > 1e-3


def test_joints_are_mapped_by_name_against_a_urdf_model_with_another_order():
    """A URDF-built model orders legs FL, FR, RL, RR; the scene FR, FL, RR, RL."""
    m = scenes.build("b1_z1")
    d = mujoco.MjData(m)
    urdf = example_robot_data_dir() / "b1_description/urdf/b1-z1.urdf"
    pm = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    pm.names[1] = "root_joint"
    assert list(pm.names[2:5]) != [m.joint(i).name for i in range(1, 4)]
    fmap = FreeFlyerMap.from_models(m, pm, free_joint="root_joint")
    pd = pm.createData()
    rng = np.random.default_rng(3)
    q = pin.randomConfiguration(pm, -np.ones(pm.nq), np.ones(pm.nq))
    v = rng.normal(size=pm.nv)
    fmap.write_mj(q, v, d.qpos, d.qvel)
    mujoco.mj_forward(m, d)
    M_mj = _full_mass_matrix(m, d)
    M_pin = pin.crba(pm, pd, q)
    M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
    # The MJCF stores 6 significant digits; the URDF is full precision.
    assert _rel(fmap.mass_matrix_from_mj(M_mj, d.qpos), M_pin) < 1e-4
    assert _rel(fmap.bias_from_mj(d.qfrc_bias, M_mj, d.qpos, d.qvel), pin.nle(pm, pd, q, v)) < 1e-4


def test_pinocchio_and_mujoco_load_the_same_robot_file():
    pm = robot("b1_z1")
    assert (pm.nq, pm.nv) == (26, 25)
    assert abs(sum(i.mass for i in pm.inertias) - 60.90997) < 1e-4
    assert pm.existFrame("tool_point") and pm.existFrame("FL_foot")
    m = mujoco.MjModel.from_xml_path(str(b1_z1_mjcf_path()))
    assert m.nv == pm.nv and m.nu == pm.nv - 6


def test_quaternion_orders():
    q_wxyz = np.array([0.9, 0.1, -0.3, 0.2])
    np.testing.assert_array_equal(quat_wxyz_to_xyzw(q_wxyz), [0.1, -0.3, 0.2, 0.9])
    np.testing.assert_array_equal(quat_xyzw_to_wxyz(quat_wxyz_to_xyzw(q_wxyz)), q_wxyz)
    angles = np.array([0.4, -0.3, 1.1])
    np.testing.assert_allclose(zyx_from_rotation(rotation_from_zyx(angles)), angles, atol=1e-12)


def _ballbot_setup(**overrides):
    cfg = scenes.scene_config("ballbot", **overrides)
    m = scenes.build_from_config(cfg)
    p = scenes.ballbot_parameters(cfg)
    bmap = BallbotMap.from_model(m, p.ball_radius, "ball_joint", "base_joint", list(p.arm_joint_names))
    return m, p, bmap


@pytest.mark.parametrize("perturbed", [False, True])
def test_ballbot_reduced_dynamics_match_pinocchio(perturbed):
    from sim_bridge.tasks import load_task

    pert = load_task("ballbot_perturbed").robot_perturbation() if perturbed else None
    m, p, bmap = _ballbot_setup(**({"perturbation": pert} if pert is not None else {}))
    d = mujoco.MjData(m)
    pm = robot("ballbot", perturbation=pert)
    pd = pm.createData()
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, pm.nq)
        v = rng.normal(size=pm.nv)
        bmap.write_mj(q, v, d.qpos, d.qvel, ball_quat_wxyz=rng.normal(size=4))
        np.testing.assert_allclose(bmap.q_from_mj(d.qpos), q, atol=1e-12)
        np.testing.assert_allclose(bmap.v_from_mj(d.qpos, d.qvel), v, atol=1e-10)
        mujoco.mj_forward(m, d)
        M_mj = _full_mass_matrix(m, d)
        M_pin = pin.crba(pm, pd, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert _rel(bmap.mass_matrix_from_mj(M_mj, d.qpos), M_pin) < RTOL
        assert _rel(bmap.bias_from_mj(d.qfrc_bias, M_mj, d.qpos, v), pin.nle(pm, pd, q, v)) < RTOL


def test_ballbot_input_map_matches_mujoco_actuation():
    from robot_stack.models.robots import ballbot_input_map

    m, p, bmap = _ballbot_setup()
    d = mujoco.MjData(m)
    pm = robot("ballbot")
    pd = pm.createData()
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.0, 1.0, pm.nq)
    bmap.write_mj(q, np.zeros(pm.nv), d.qpos, d.qvel)
    u = rng.uniform(-10.0, 10.0, 6)
    d.ctrl[:] = u
    mujoco.mj_forward(m, d)
    G = bmap.rolling_jacobian(d.qpos)
    np.testing.assert_allclose(G.T @ d.qfrc_actuator, ballbot_input_map(pm, pd, q, p.ball_radius) @ u, atol=1e-10)


def test_ballbot_perturbation_changes_only_what_the_paper_says():
    from sim_bridge.tasks import load_task

    nominal = robot("ballbot")
    pert = robot("ballbot", perturbation=load_task("ballbot_perturbed").robot_perturbation())
    dm = [pert.inertias[i].mass - nominal.inertias[i].mass for i in range(nominal.njoints)]
    np.testing.assert_allclose(dm, [0, 0, 0, 0, 0, 0, 0.355], atol=1e-12)
    dc = [pert.inertias[i].lever - nominal.inertias[i].lever for i in range(nominal.njoints)]
    np.testing.assert_allclose(dc[3], [0, 0.01, 0], atol=1e-12)      # base
    np.testing.assert_allclose(dc[4], [0, 0, 0], atol=1e-12)         # arm link 1
    np.testing.assert_allclose(dc[5], [0.001] * 3, atol=1e-12)       # arm link 2
    np.testing.assert_allclose(dc[6], [0.001] * 3, atol=1e-12)       # arm link 3
