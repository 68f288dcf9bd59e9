"""Controller-side Pinocchio models of the robots, built from the same source as the scenes.

- `robot("b1_z1")`: Unitree B1 + Z1 with a free-flyer root (`root_joint`), loaded from the
  generated robot-only MJCF that the MuJoCo scene also loads
  (robot_stack/models/b1_z1_description.py). nq 26, nv 25; frames include the feet
  (`FL_foot`, ...), `tool_point` and `imu`.
- `robot("ballbot")`: the 8-DoF ballbot of paper Sec. III-A, from
  configs/scenes/ballbot.toml (the same parameters as the MuJoCo plant): prismatic x
  (at z = r) -> prismatic y (carrying the ball's mass) -> `JointModelSphericalZYX` (the
  base, about the ball centre) -> the arm joints. The ball's rotational inertia enters
  as armature I_ball / r^2 on x and y (rolling without slip). The six inputs (three
  ball motors in the base frame, three arm torques) map to generalized forces through
  `ballbot_input_map`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pinocchio as pin

from robot_stack.config import Config, ConfigError
from robot_stack.models.ballbot_description import BallbotParameters, perturbed

ROBOT_NAMES = ("b1_z1", "ballbot")

#: Names of the ballbot's Pinocchio joints before the arm.
BALLBOT_BALL_X = "ball_x"
BALLBOT_BALL_Y = "ball_y"
BALLBOT_BASE = "base_joint"
BALLBOT_BASE_FRAME = "base"


def robot(name: str, *, perturbation: Config | dict | None = None,
          params: BallbotParameters | None = None) -> pin.Model:
    """The Pinocchio model of robot `name` ("b1_z1" or "ballbot").

    `perturbation` (ballbot only): a table of CoM/mass offsets (see
    ballbot_description.perturbed) giving the perturbed model for a ground-truth
    controller. `params` (ballbot only): explicit parameters instead of the config's.
    """
    if name == "b1_z1":
        if perturbation is not None or params is not None:
            raise ValueError("robot('b1_z1') takes no perturbation or params")
        return b1_z1_model()
    if name == "ballbot":
        p = params if params is not None else BallbotParameters.from_config()
        if perturbation is not None:
            table = perturbation if isinstance(perturbation, Config) else Config.from_dict(perturbation, "<perturbation>")
            p = perturbed(p, table)
        return ballbot_model(p)
    raise ConfigError(f"unknown robot {name!r}; expected one of {list(ROBOT_NAMES)}")


def b1_z1_model() -> pin.Model:
    """B1 + Z1 from the generated robot MJCF (free-flyer root)."""
    from robot_stack.models.b1_z1_description import b1_z1_mjcf_path

    model = pin.buildModelFromMJCF(str(b1_z1_mjcf_path()))
    if model.joints[1].shortname() != "JointModelFreeFlyer":
        raise RuntimeError("the generated B1 + Z1 MJCF did not give a free-flyer root")
    model.name = "b1_z1"
    return model


def _revolute(axis: np.ndarray):
    axis = np.asarray(axis, dtype=float)
    for i, joint in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        if np.allclose(axis, np.eye(3)[i]):
            return joint()
    return pin.JointModelRevoluteUnaligned(axis)


def ballbot_model(p: BallbotParameters) -> pin.Model:
    """The 8-DoF Pinocchio ballbot from explicit parameters."""
    model = pin.Model()
    model.name = "ballbot"
    r = p.ball_radius
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3(np.eye(3), np.array([0.0, 0.0, r])), BALLBOT_BALL_X)
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), BALLBOT_BALL_Y)
    model.appendBodyToJoint(jy, pin.Inertia(p.ball_mass, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
    model.addFrame(pin.Frame("ball", jy, pin.SE3.Identity(), pin.FrameType.BODY))
    jb = model.addJoint(jy, pin.JointModelSphericalZYX(), pin.SE3.Identity(), BALLBOT_BASE)
    base_frame = pin.SE3(np.eye(3), np.array([0.0, 0.0, p.base_frame_height]))
    model.appendBodyToJoint(jb, pin.Inertia(p.base.mass, np.asarray(p.base.com), np.diag(p.base.diag_inertia)), base_frame)
    model.addFrame(pin.Frame(BALLBOT_BASE_FRAME, jb, base_frame, pin.FrameType.BODY))
    parent, placement = jb, base_frame
    for name, link_name, pos, axis, link in zip(p.arm_joint_names, p.arm_link_names, p.arm_joint_pos,
                                                p.arm_axis, p.arm_links):
        jp = placement * pin.SE3(np.eye(3), np.asarray(pos))
        j = model.addJoint(parent, _revolute(axis), jp, name)
        model.appendBodyToJoint(j, pin.Inertia(link.mass, np.asarray(link.com), np.diag(link.diag_inertia)), pin.SE3.Identity())
        model.addFrame(pin.Frame(link_name, j, pin.SE3.Identity(), pin.FrameType.BODY))
        parent, placement = j, pin.SE3.Identity()
    model.addFrame(pin.Frame(p.end_effector_name, parent, pin.SE3(np.eye(3), np.asarray(p.end_effector_pos)),
                             pin.FrameType.OP_FRAME))
    armature = np.zeros(model.nv)
    armature[0:2] = p.ball_inertia / r**2
    model.armature = armature
    n_arm = len(p.arm_joint_names)
    model.effortLimit = np.concatenate([[np.inf, np.inf], np.full(3, np.inf), p.arm_torque_limit])
    lower = np.concatenate([[-np.inf, -np.inf], np.full(3, -np.inf), [lo for lo, _ in p.arm_range]])
    upper = np.concatenate([[np.inf, np.inf], np.full(3, np.inf), [hi for _, hi in p.arm_range]])
    model.lowerPositionLimit = lower
    model.upperPositionLimit = upper
    assert model.nq == model.nv == 5 + n_arm
    return model


def ballbot_input_map(model: pin.Model, data: pin.Data, q: np.ndarray, radius: float) -> np.ndarray:
    """B(q) (nv x 6): generalized forces = B u for u = (motor torques in the base frame, arm torques).

    The three motors act between base and ball: torque R_base u_m on the base, its
    opposite on the ball, so B_m = (J_omega_base - J_omega_ball)^T R_base with
    J_omega_ball = (1/r) [[0, -1], [1, 0], [0, 0]] on (xdot, ydot).
    Runs forwardKinematics on `data`.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (model.nq,):
        raise ValueError(f"q must have shape ({model.nq},), got {q.shape}")
    jb = model.getJointId(BALLBOT_BASE)
    pin.forwardKinematics(model, data, q)
    J_base = pin.computeJointJacobian(model, data, q, jb)  # LOCAL frame of the base joint
    R_base = data.oMi[jb].rotation
    J_omega_base_world = R_base @ J_base[3:6, :]
    J_omega_ball_world = np.zeros((3, model.nv))
    J_omega_ball_world[0, 1] = -1.0 / radius
    J_omega_ball_world[1, 0] = 1.0 / radius
    n_arm = model.nv - 5
    B = np.zeros((model.nv, 3 + n_arm))
    B[:, 0:3] = (J_omega_base_world - J_omega_ball_world).T @ R_base
    B[5:, 3:] = np.eye(n_arm)
    return B


def describe(model: pin.Model) -> dict[str, Any]:
    """nq, nv, joint names and total mass of a model (for reports)."""
    return {"name": model.name, "nq": model.nq, "nv": model.nv, "joints": list(model.names[1:]),
            "mass": float(sum(i.mass for i in model.inertias))}
