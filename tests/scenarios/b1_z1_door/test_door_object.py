"""The door object (door_object.py): its OCP against DoorHinge and the load's rigid body; the
error measurement's formula; the ground-truth model against the plant's hinge; the config's
door against the scene's; the reference."""

import casadi as ca
import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.models.object_models import DoorHinge
from robot_stack.scenarios import scenario
from robot_stack.scenarios.b1_z1.controllers import nominal_model
from robot_stack.scenarios.b1_z1.rigid_body import RigidBody
from robot_stack.scenarios.b1_z1_door import door_object as dm
from robot_stack.scenarios.b1_z1_door.door_object import (DoorObject, DoorPassiveFeatures, door_reference,
                                                          reference_points, task_passive_coefficients)
from robot_stack.scenarios.b1_z1_load import load_object
from ..ocp_support import parameter_vector

HANDLE0 = np.array([0.74, 0.0, 1.10])


def _settings(overrides=()):
    return scenario("b1_z1_door").settings(list(overrides))


def _body(rng) -> RigidBody:
    a = rng.normal(size=(3, 3))
    return RigidBody(mass=60.0, inertia=a @ a.T + np.eye(3))


def _ocp_dynamics(ocp):
    return ca.Function("f", [ocp.x, ocp.u, ocp.p], [ocp.dynamics()])


def test_door_rows_equal_the_nominal_door_hinge_and_robot_rows_equal_the_load_model():
    rng = np.random.default_rng(5)
    settings = _settings()
    body = _body(rng)
    door = dm.door_model(settings.door, HANDLE0)
    model, k = nominal_model(dm.INPUT_NAMES, dm.OUTPUT_NAMES)
    ocp = dm.build_ocp(settings, body, door, model)
    f = _ocp_dynamics(ocp)
    # the nominal door of the paper: zero stiffness, damping (and friction)
    ref_door = DoorHinge(settings.door.inertia_kg_m2, door.hinge_position, door.hinge_axis, HANDLE0)
    assert ref_door.damping == door.damping == 0.0 and door.stiffness == 0.0 and door.coulomb_torque == 0.0
    door_f = ref_door.function("dynamics")
    feet, c = rng.normal(size=12), 0.1 * rng.normal(size=3)
    p = parameter_vector(ocp, {"feet": feet, "com_offset": c, "K": [0.0]})
    for _ in range(5):
        x, u = rng.normal(size=dm.NX), 20.0 * rng.normal(size=dm.NU)
        got = np.array(f(x, u, p)).reshape(-1)
        want_door = np.array(door_f(x[12:14], u[12:15], 0.0)).reshape(-1)
        np.testing.assert_allclose(got[12:14], want_door, rtol=1e-12, atol=1e-12)
        # hand check of the hinge torque: axis . ((p_h - o) x f) / I
        alpha = x[12]
        side = 1.0  # hinge_side = left: axis -z
        arm0 = HANDLE0 - door.hinge_position
        c_, s_ = np.cos(alpha), np.sin(alpha)
        rot = np.array([[c_, s_, 0.0], [-s_, c_, 0.0], [0.0, 0.0, 1.0]])  # rotation about -z by alpha
        arm = rot @ arm0
        tau = np.array([0.0, 0.0, -side]) @ np.cross(arm, u[12:15])
        assert got[13] == pytest.approx(tau / 2.81808, rel=1e-10, abs=1e-10)
        # robot rows: b1_z1_load's single rigid body with the load sitting at the handle
        x_load = np.concatenate([x[0:12], door.hinge_position + arm, np.zeros(3)])
        want_robot = ca.evalf(load_object.nominal_dynamics(x_load, u, ca.SX(ca.DM(feet)), ca.SX(ca.DM(c)), body, 1.0, 9.81))
        want_robot = np.array(want_robot).reshape(-1)[0:12]
        np.testing.assert_allclose(got[0:12], want_robot, rtol=1e-10, atol=1e-10)


def test_error_model_enters_the_alpha_ddot_row_only():
    rng = np.random.default_rng(2)
    settings = _settings()
    door = dm.door_model(settings.door, HANDLE0)
    # e = -(k alpha + d alpha_dot + tau_c tanh(alpha_dot / 0.05)) / I
    model, k_true = DoorObject(settings).ground_truth_model("door_spring")
    ocp = dm.build_ocp(settings, _body(rng), door, model)
    f = _ocp_dynamics(ocp)
    x, u = rng.normal(size=dm.NX), 10.0 * rng.normal(size=dm.NU)
    p0 = parameter_vector(ocp, {"K": np.zeros(3)})
    p1 = parameter_vector(ocp, {"K": k_true})
    diff = np.array(f(x, u, p1) - f(x, u, p0)).reshape(-1)
    stiffness, damping, tau_c = task_passive_coefficients("door_spring")
    want = (-stiffness * x[12] - damping * x[13] - tau_c * np.tanh(x[13] / 0.05)) / 2.81808
    assert stiffness == 20.0 and damping == 1.0 and tau_c == 1.5   # the hinge's own friction (door_free)
    np.testing.assert_allclose(diff[:13], 0.0, atol=1e-12)
    assert diff[13] == pytest.approx(want, rel=1e-10)


def test_ground_truth_friction_torque_is_the_box_on_the_floor():
    _, _, tau_c = task_passive_coefficients("door_friction_5p35kg")
    assert tau_c == pytest.approx(0.4 * 5.35 * 9.81 * 0.60 + 1.5, rel=1e-12)   # box + the hinge's own
    feats = DoorPassiveFeatures(0.05).numpy(np.array([[0.3, 1.0], [0.1, -1.0]]))
    np.testing.assert_allclose(feats, [[0.3, 1.0, np.tanh(20.0)], [0.1, -1.0, -np.tanh(20.0)]])


def test_config_door_matches_the_scene():
    """The MPC's nominal inertia and geometry are the plant scene's door without a box."""
    from sim_bridge import scenes

    d = _settings().door
    scene = scenes.scene_config("b1_z1_door")
    door_scene = scene.table("door")
    assert door_scene.number("box_mass") == 0.0
    assert d.inertia_kg_m2 == pytest.approx(scenes.door_hinge_inertia(door_scene), rel=1e-9)
    assert d.handle_lever_m == door_scene.positive("handle_lever")
    assert d.handle_standoff_m == door_scene.positive("handle_standoff")
    geo = scenes.door_geometry(scene, HANDLE0)
    door = dm.door_model(d, HANDLE0)
    np.testing.assert_allclose(door.hinge_position, geo["hinge_pos"], atol=1e-12)
    np.testing.assert_allclose(door.hinge_axis, geo["axis"], atol=1e-12)


def test_error_measurement_is_filtered_acceleration_minus_nominal_door():
    obj = DoorObject(_settings())   # its door's handle at the tool point of the start posture
    door = obj.door
    meas = obj.measurement(dm.INPUT_NAMES)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x_o, f, a_hat = rng.normal(size=2), 20.0 * rng.normal(size=3), rng.normal()
        s = meas.measure(1.0, [a_hat], x_o, f)
        p_h = np.array(door.function("handle_position")(x_o[0])).reshape(-1)
        tau = door.hinge_axis @ np.cross(p_h - door.hinge_position, f)
        assert s.y[0] == pytest.approx(a_hat - tau / door.inertia, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(s.z, x_o)
    with pytest.raises(ValueError):
        meas.measure(1.0, [np.nan], np.zeros(2), np.zeros(3))


def test_reference_is_piecewise_linear_and_held():
    pts = np.array([[0.0, 0.0], [0.5, 0.0], [3.1, 0.52]])
    a, ad = door_reference(pts, np.array([-1.0, 0.25, 1.8, 3.1, 10.0]))
    np.testing.assert_allclose(a, [0.0, 0.0, 0.26, 0.52, 0.52], atol=1e-12)
    np.testing.assert_allclose(ad, [0.0, 0.0, 0.2, 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="increasing"):
        reference_points([[1.0, 0.0], [0.5, 0.2]])
    # and the config's reference is refused when it is read
    with pytest.raises(ConfigError, match="increasing"):
        _settings(["reference.points=[[1.0, 0.0], [0.5, 0.2]]"])
