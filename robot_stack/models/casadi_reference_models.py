"""Pinocchio models the CasADi transcription is checked and benchmarked on.

- `b1_z1_model()`: Unitree B1 + Z1 from example-robot-data's URDF with a
  free-flyer root (nq 26, nv 25), exactly as Pinocchio's URDF parser builds it.
- `spherical_chain_model(params)`: a ballbot-shaped chain, prismatic x (at the
  ball's height) -> prismatic y (the ball's mass) -> SphericalZYX (the base) ->
  revolute arm joints, with the ball's rotational inertia as armature I/r^2 on
  the two prismatic joints. Its numbers come from a config table
  (`SphericalChainParameters.from_config`), or from a test.

The stack's controller models are `robot_stack.models.robot(name)`; these are the
fixed references for the transcription's tests and benchmark.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robot_stack.config import Config

B1_Z1_URDF = "b1_description/urdf/b1-z1.urdf"


def example_robot_data_dir() -> Path:
    """The installed example-robot-data `robots/` directory."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as err:
        raise FileNotFoundError("the example-robot-data package is not installed") from err
    root = Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))
    if not root.is_dir():
        raise FileNotFoundError(f"example-robot-data has no robots directory at {root}")
    return root


def b1_z1_urdf_path() -> Path:
    path = example_robot_data_dir() / B1_Z1_URDF
    if not path.is_file():
        raise FileNotFoundError(f"B1 + Z1 URDF not found at {path}")
    return path


def b1_z1_model():
    """B1 + Z1 as `pinocchio.buildModelFromUrdf(urdf, JointModelFreeFlyer())`."""
    import pinocchio as pin

    return pin.buildModelFromUrdf(str(b1_z1_urdf_path()), pin.JointModelFreeFlyer())


@dataclass(frozen=True)
class ArmLink:
    """One revolute arm joint and the link it moves (SI units)."""

    axis: tuple[float, float, float]  # joint axis in the parent link's frame (unit)
    offset: tuple[float, float, float]  # joint position in the parent link's frame, m
    mass: float  # kg
    com: tuple[float, float, float]  # m, in the link frame
    inertia_diagonal: tuple[float, float, float]  # kg m^2, about the CoM, link axes


@dataclass(frozen=True)
class SphericalChainParameters:
    ball_radius: float  # m
    ball_mass: float  # kg
    ball_inertia: float  # kg m^2 about any axis through the centre
    base_mass: float  # kg
    base_com: tuple[float, float, float]  # m, from the ball centre, base axes
    base_inertia_diagonal: tuple[float, float, float]  # kg m^2 about the base CoM
    arm: tuple[ArmLink, ...] = field(default_factory=tuple)
    tool_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, in the last link's frame

    def __post_init__(self) -> None:
        for name in ("ball_radius", "ball_mass", "ball_inertia", "base_mass"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be > 0, got {value}")
        for k, link in enumerate(self.arm):
            if not np.isfinite(link.mass) or link.mass <= 0:
                raise ValueError(f"arm link {k}: mass must be > 0, got {link.mass}")
            if np.linalg.norm(link.axis) == 0:
                raise ValueError(f"arm link {k}: axis must be nonzero")

    @classmethod
    def from_config(cls, cfg: Config) -> "SphericalChainParameters":
        """From a table with the scalar keys above, `base_com`,
        `base_inertia_diagonal`, `tool_offset` and one sub-table per arm link
        under `arm` (keys axis, offset, mass, com, inertia_diagonal), in order."""
        arm_cfg = cfg.table("arm")
        arm = []
        for key in arm_cfg.keys():
            link = arm_cfg.table(key)
            arm.append(ArmLink(
                axis=tuple(link.vector("axis", length=3)), offset=tuple(link.vector("offset", length=3)),
                mass=link.positive("mass"), com=tuple(link.vector("com", length=3)),
                inertia_diagonal=tuple(link.vector("inertia_diagonal", length=3)),
            ))
        return cls(
            ball_radius=cfg.positive("ball_radius"), ball_mass=cfg.positive("ball_mass"),
            ball_inertia=cfg.positive("ball_inertia"), base_mass=cfg.positive("base_mass"),
            base_com=tuple(cfg.vector("base_com", length=3)),
            base_inertia_diagonal=tuple(cfg.vector("base_inertia_diagonal", length=3)),
            arm=tuple(arm), tool_offset=tuple(cfg.vector("tool_offset", length=3)),
        )


def _revolute_joint(axis: np.ndarray):
    import pinocchio as pin

    axis = axis / np.linalg.norm(axis)
    for i, joint in enumerate((pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ)):
        if np.array_equal(axis, np.eye(3)[i]):
            return joint()
    return pin.JointModelRevoluteUnaligned(axis)


def spherical_chain_model(params: SphericalChainParameters):
    """The ballbot-shaped Pinocchio chain (see module doc). Frames: `ball`
    (BODY, at the ball centre), `base` (BODY), `arm_<k>` (BODY) per arm link and
    `tool` (OP_FRAME, `tool_offset` in the last link)."""
    import pinocchio as pin

    model = pin.Model()
    model.name = "spherical_chain"
    r = params.ball_radius
    jx = model.addJoint(0, pin.JointModelPX(), pin.SE3(np.eye(3), np.array([0.0, 0.0, r])), "ball_x")
    jy = model.addJoint(jx, pin.JointModelPY(), pin.SE3.Identity(), "ball_y")
    # The ball's translation carries its mass; its rolling rotation, constrained
    # to the translation (w = v / r), enters as armature.
    model.appendBodyToJoint(jy, pin.Inertia(params.ball_mass, np.zeros(3), np.zeros((3, 3))), pin.SE3.Identity())
    model.addBodyFrame("ball", jy, pin.SE3.Identity(), 0)
    jb = model.addJoint(jy, pin.JointModelSphericalZYX(), pin.SE3.Identity(), "base_zyx")
    model.appendBodyToJoint(jb, pin.Inertia(params.base_mass, np.array(params.base_com),
                                            np.diag(params.base_inertia_diagonal)), pin.SE3.Identity())
    model.addBodyFrame("base", jb, pin.SE3.Identity(), 0)
    parent = jb
    for k, link in enumerate(params.arm):
        j = model.addJoint(parent, _revolute_joint(np.array(link.axis, dtype=float)),
                           pin.SE3(np.eye(3), np.array(link.offset, dtype=float)), f"arm_joint_{k + 1}")
        model.appendBodyToJoint(j, pin.Inertia(link.mass, np.array(link.com), np.diag(link.inertia_diagonal)),
                                pin.SE3.Identity())
        model.addBodyFrame(f"arm_{k + 1}", j, pin.SE3.Identity(), 0)
        parent = j
    model.addFrame(pin.Frame("tool", parent, pin.SE3(np.eye(3), np.array(params.tool_offset, dtype=float)),
                             pin.FrameType.OP_FRAME))
    armature = np.zeros(model.nv)
    armature[0:2] = params.ball_inertia / r**2  # kg: rolling inertia seen by x, y
    model.armature = armature
    return model
