"""The heading frame of a turning walk (heading_frame.py): rotations that round-trip, rotation
vectors kept continuous through pi, and the load's torque rows unchanged by the frame."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from robot_stack.scenarios.b1_z1 import joint_limits as jl
from robot_stack.scenarios.b1_z1.heading_frame import (continuous_rotation_vectors, from_heading, rotate_base_states,
                                                       rotate_vectors, to_heading, yaw_of_quaternion_xyzw)


def test_base_states_round_trip_and_the_rotation_is_the_composed_one():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(5, 12))
    x[:, 3:6] *= 0.3
    psi = 2.7
    there = rotate_base_states(x, to_heading(psi))
    back = rotate_base_states(there, from_heading(psi))
    np.testing.assert_allclose(back, x, atol=1e-12)
    for k in range(5):
        np.testing.assert_allclose(pin.exp3(there[k, 3:6]), to_heading(psi) @ pin.exp3(x[k, 3:6]), atol=1e-12)
        np.testing.assert_allclose(there[k, 0:3], to_heading(psi) @ x[k, 0:3], atol=1e-12)


def test_a_turn_through_pi_keeps_its_rotation_vectors_continuous():
    yaw = np.linspace(2.9, 3.5, 7)
    wrapped = np.array([pin.log3(pin.exp3(np.array([0.0, 0.0, y]))) for y in yaw])
    assert np.max(np.abs(np.diff(wrapped[:, 2]))) > 6.0          # log3 jumps at pi
    fixed = continuous_rotation_vectors(wrapped)
    np.testing.assert_allclose(fixed[:, 2], yaw, atol=1e-12)
    for k in range(7):
        np.testing.assert_allclose(pin.exp3(fixed[k]), pin.exp3(wrapped[k]), atol=1e-12)


def test_yaw_of_a_quaternion():
    for y in (-3.0, -0.4, 0.0, 1.2, 3.1):
        quat = pin.Quaternion(pin.exp3(np.array([0.05, -0.03, 0.0])) @ pin.exp3(np.array([0.0, 0.0, y])))
        R = quat.toRotationMatrix()
        assert math.isclose(yaw_of_quaternion_xyzw(quat.coeffs()), math.atan2(R[1, 0], R[0, 0]), abs_tol=1e-12)


def test_the_loads_torque_rows_are_the_same_in_the_heading_frame():
    """tau = J^T f: the maps turned with rotate_stage_parameters and the forces turned with
    the frame give the world's torques (a closed form: R^T R = I)."""
    from robot_stack.scenarios.b1_z1.standing import standing_configuration
    from robot_stack.scenarios.b1_z1_load.load_object import LoadObject
    from robot_stack.scenarios.b1_z1_load.load_settings import LoadScenarioSettings

    settings, _ = LoadScenarioSettings.load()
    obj = LoadObject(settings)
    model = obj._model
    q = standing_configuration({})
    params = jl.TorqueMap(model).parameters(q)
    params["base_pose0"] = np.r_[0.1, -0.2, 0.5, 0.0, 0.0, 0.4]
    u = np.random.default_rng(1).normal(size=15) * 40.0
    R = to_heading(1.9)
    turned = obj.rotate_stage_parameters(params, R)
    np.testing.assert_allclose(jl.joint_torques_numpy(rotate_vectors(u, R), turned), jl.joint_torques_numpy(u, params),
                               atol=1e-9)
    assert math.isclose(turned["base_pose0"][5], 0.4 - 1.9, abs_tol=1e-12)
    np.testing.assert_allclose(obj.rotate_object_states(np.r_[1.0, 0.0, 0.5, 0.0, 2.0, 0.0], R),
                               np.r_[R @ [1.0, 0.0, 0.5], R @ [0.0, 2.0, 0.0]], atol=1e-15)
