"""Bad input gets a clear error naming what is wrong."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from casadi_test_support import get_case
from robot_stack.models.casadi_robot import CasadiRobot


@pytest.mark.parametrize("joint, shortname", [
    (pin.JointModelPlanar(), "JointModelPlanar"),
    (pin.JointModelRUBZ(), "JointModelRUBZ"),
    (pin.JointModelSpherical(), "JointModelSpherical"),
])
def test_unsupported_joint_is_named(joint, shortname):
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "fine_joint")
    model.addJoint(j, joint, pin.SE3.Identity(), "odd_joint")
    with pytest.raises(ValueError, match=f"odd_joint.*{shortname}"):
        CasadiRobot(model)


@pytest.fixture(scope="module")
def b1():
    return get_case("b1_z1").robot


def test_wrong_shapes_name_the_argument(b1):
    with pytest.raises(ValueError, match=r"q must have shape \(26, 1\)"):
        b1.crba(ca.SX.sym("q", 25))
    with pytest.raises(ValueError, match=r"v must have shape \(25, 1\)"):
        b1.nle(ca.SX.sym("q", 26), ca.SX.sym("v", 26))
    with pytest.raises(ValueError, match="tau"):
        b1.aba(ca.SX.sym("q", 26), ca.SX.sym("v", 25), ca.SX.sym("tau", 1))
    with pytest.raises(ValueError, match="dt"):
        b1.integrate(ca.SX.sym("q", 26), ca.SX.sym("v", 25), ca.SX.sym("dt", 2))


def test_frames_unknown_ambiguous_and_by_type(b1):
    with pytest.raises(ValueError, match="unknown frame 'no_such_frame'"):
        b1.frame_placement(ca.SX.sym("q", 26), "no_such_frame")
    with pytest.raises(ValueError, match="gripperStator.*ambiguous"):
        b1.frame_id("gripperStator")
    fid = b1.frame_id("gripperStator", pin.FrameType.BODY)
    assert b1.model.frames[fid].type == pin.FrameType.BODY
    with pytest.raises(ValueError, match="out of range"):
        b1.frame_id(10_000)


def test_reference_and_function_names(b1):
    with pytest.raises(ValueError, match="reference must be one of"):
        b1.frame_jacobian(ca.SX.sym("q", 26), "FL_foot", "BODY")
    with pytest.raises(ValueError, match="unknown function 'mass_matrix'"):
        b1.function("mass_matrix")
    with pytest.raises(ValueError, match="needs a frame"):
        b1.function("frame_jacobian")


def test_zero_mass_model_has_no_com():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "massless")
    robot = CasadiRobot(model)
    with pytest.raises(ValueError, match="zero total mass"):
        robot.com(np.zeros(1))


def test_numeric_inputs_are_accepted():
    """Plain numbers work too (the result is a constant SX)."""
    case = get_case("sample_manipulator")
    q = np.linspace(-1, 1, case.model.nq)
    M = np.array(ca.evalf(case.robot.crba(q)))
    expected = pin.crba(case.model, case.model.createData(), q)
    np.testing.assert_allclose(M, np.triu(expected) + np.triu(expected, 1).T, atol=1e-12)


def test_nan_numeric_input_is_rejected():
    robot = get_case("sample_manipulator").robot
    q = np.zeros(robot.nq)
    q[2] = np.nan
    with pytest.raises(ValueError, match="q contains NaN"):
        robot.crba(q)


def test_later_model_edits_are_not_seen():
    """The transcription keeps its own copy of the model."""
    model = pin.buildSampleModelManipulator()
    robot = CasadiRobot(model)
    mass_before = robot.total_mass
    model.inertias[1] = pin.Inertia(model.inertias[1].mass + 5.0, model.inertias[1].lever, model.inertias[1].inertia)
    assert CasadiRobot(model).total_mass == pytest.approx(mass_before + 5.0)
    assert robot.total_mass == mass_before
    q = np.linspace(-1, 1, robot.nq)
    expected = pin.crba(robot.model, robot.model.createData(), q)
    np.testing.assert_allclose(np.array(ca.evalf(robot.crba(q))), np.triu(expected) + np.triu(expected, 1).T,
                               atol=1e-12)
