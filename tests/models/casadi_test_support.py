"""Shared test support: the Pinocchio models the transcription is compared on,
random states, and the comparison helper."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot_stack.models.casadi_reference_models import (
    ArmLink,
    SphericalChainParameters,
    b1_z1_model,
    spherical_chain_model,
)
from robot_stack.models.casadi_robot import CasadiRobot

N_SAMPLES = 3  # random (q, v, a, tau) per model and quantity


def _random_spherical_chain(rng: np.random.Generator):
    def vec(scale: float) -> tuple[float, float, float]:
        return tuple(float(x) for x in rng.uniform(-scale, scale, 3))

    def diag() -> tuple[float, float, float]:
        return tuple(float(x) for x in rng.uniform(0.01, 0.1, 3))

    unaligned = rng.standard_normal(3)
    arm = (
        ArmLink((0.0, 0.0, 1.0), vec(0.2), float(rng.uniform(0.5, 2)), vec(0.1), diag()),
        ArmLink(tuple(unaligned / np.linalg.norm(unaligned)), vec(0.3), float(rng.uniform(0.5, 2)), vec(0.1), diag()),
        ArmLink((0.0, 1.0, 0.0), vec(0.3), float(rng.uniform(0.5, 2)), vec(0.1), diag()),
    )
    params = SphericalChainParameters(
        ball_radius=0.125, ball_mass=float(rng.uniform(1, 4)), ball_inertia=float(rng.uniform(0.01, 0.03)),
        base_mass=float(rng.uniform(10, 20)), base_com=vec(0.2), base_inertia_diagonal=diag(),
        arm=arm, tool_offset=vec(0.2),
    )
    return spherical_chain_model(params)


def _mixed_joints_model(rng: np.random.Generator):
    """A branching tree with a free-flyer root and every other 1-DoF kind:
    PrismaticUnaligned, PZ, RevoluteUnaligned, RX, off-identity placements,
    and a non-default gravity."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0.3, -0.2, -9.7]), np.zeros(3))

    def placement() -> pin.SE3:
        return pin.SE3(pin.exp3(rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.3, 0.3, 3))

    def body(joint: int) -> None:
        model.appendBodyToJoint(joint, pin.Inertia.FromEllipsoid(float(rng.uniform(0.5, 2)), *rng.uniform(0.05, 0.3, 3)),
                                pin.SE3(np.eye(3), rng.uniform(-0.1, 0.1, 3)))

    def unit() -> np.ndarray:
        a = rng.standard_normal(3)
        return a / np.linalg.norm(a)

    root = model.addJoint(0, pin.JointModelFreeFlyer(), placement(), "root")
    body(root)
    a = model.addJoint(root, pin.JointModelPrismaticUnaligned(unit()), placement(), "slide_unaligned")
    body(a)
    b = model.addJoint(a, pin.JointModelRevoluteUnaligned(unit()), placement(), "hinge_unaligned")
    body(b)
    c = model.addJoint(root, pin.JointModelPZ(), placement(), "slide_z")
    body(c)
    d = model.addJoint(c, pin.JointModelRX(), placement(), "hinge_x")
    body(d)
    model.addFrame(pin.Frame("tip_b", b, placement(), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("tip_d", d, placement(), pin.FrameType.OP_FRAME))
    model.armature = rng.uniform(0.0, 0.1, model.nv)
    return model


@dataclass
class Case:
    name: str
    model: object
    robot: CasadiRobot
    frames: list[int]  # frame indices to check


def _frame_ids(model, names_types) -> list[int]:
    return [model.getFrameId(n, t) if t is not None else model.getFrameId(n) for n, t in names_types]


def _build_case(name: str) -> Case:
    rng = np.random.default_rng(7)
    if name == "b1_z1":
        model = b1_z1_model()
        frames = _frame_ids(model, [("FL_foot", None), ("RR_foot", None), ("gripperMover", None),
                                    ("gripperStator", pin.FrameType.BODY), ("trunk", None), ("universe", None)])
    elif name in ("scene_b1_z1", "scene_ballbot"):
        # the controller models built from the scenes' own sources (robot_stack.models.robot)
        from robot_stack.models import robot
        model = robot(name.removeprefix("scene_"))
        names = ([("FL_foot", None), ("RR_foot", None), ("tool_point", None), ("imu", None)]
                 if name == "scene_b1_z1" else [("ball", None), ("base", None), ("end_effector", None)])
        frames = _frame_ids(model, names)
    elif name == "spherical_chain":
        model = _random_spherical_chain(rng)
        frames = _frame_ids(model, [("ball", None), ("base", None), ("arm_2", None), ("tool", None)])
    elif name == "sample_manipulator":
        model = pin.buildSampleModelManipulator()
        model.armature = np.linspace(0.01, 0.06, model.nv)
        frames = _frame_ids(model, [("effector_body", None), ("upperarm_body", None)])
    elif name == "mixed_joints":
        model = _mixed_joints_model(rng)
        frames = _frame_ids(model, [("tip_b", None), ("tip_d", None)])
    else:
        raise KeyError(name)
    return Case(name, model, CasadiRobot(model), frames)


CASE_NAMES = ["b1_z1", "spherical_chain", "sample_manipulator", "mixed_joints", "scene_b1_z1", "scene_ballbot"]
_CASES: dict[str, Case] = {}


def get_case(name: str) -> Case:
    """The Case of a model, built once per session."""
    if name not in _CASES:
        _CASES[name] = _build_case(name)
    return _CASES[name]


def random_configuration(model, rng: np.random.Generator) -> np.ndarray:
    """Angles in [-pi, pi], displacements in [-1, 1] m, free-flyer position in
    [-1, 1]^3 m and a uniformly random unit quaternion (x, y, z, w)."""
    q = np.zeros(model.nq)
    for j in model.joints[1:]:
        s = slice(j.idx_q, j.idx_q + j.nq)
        kind = j.shortname()
        if kind == "JointModelFreeFlyer":
            quat_xyzw = rng.standard_normal(4)
            q[s] = np.concatenate([rng.uniform(-1, 1, 3), quat_xyzw / np.linalg.norm(quat_xyzw)])
        elif kind.startswith("JointModelP"):
            q[s] = rng.uniform(-1, 1, j.nq)
        else:
            q[s] = rng.uniform(-np.pi, np.pi, j.nq)
    return q


def random_states(model, seed: int, n: int = N_SAMPLES):
    """n tuples (q, v, a, tau) of random states, inputs and accelerations."""
    rng = np.random.default_rng(seed)
    return [(random_configuration(model, rng), rng.standard_normal(model.nv), rng.standard_normal(model.nv),
             10.0 * rng.standard_normal(model.nv)) for _ in range(n)]


def assert_close(actual, expected, tol: float = 1e-9) -> None:
    """|actual - expected| <= tol * max(1, max|expected|) elementwise."""
    actual = np.asarray(actual, dtype=float).squeeze()
    expected = np.asarray(expected, dtype=float).squeeze()
    assert actual.shape == expected.shape, (actual.shape, expected.shape)
    scale = max(1.0, float(np.max(np.abs(expected)))) if expected.size else 1.0
    err = float(np.max(np.abs(actual - expected))) if expected.size else 0.0
    assert err <= tol * scale, f"max error {err:.3e} > {tol:.0e} x scale {scale:.3g}"


def evaluate(f, *args) -> list[np.ndarray]:
    """Evaluate a casadi.Function on numbers; a list of dense arrays."""
    out = f(*args)
    out = out if isinstance(out, (tuple, list)) else [out]
    return [np.array(o, dtype=float) for o in out]
