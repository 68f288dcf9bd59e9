"""CasADi SX transcription of the Pinocchio joint models we support.

For each joint we need, as functions of its own slice of (q, v):
- the joint transform M_J(q) (child joint frame in the frame it hangs from),
- the motion subspace S(q) in the joint's local frame (6 x nv, [linear; angular]),
- the bias c = dS/dt v (local), nonzero only for SphericalZYX here,
- integration q (+) v dt on the joint's configuration manifold.

Supported (Pinocchio class -> kind): FreeFlyer (q = [x, y, z, quat_xyzw], v =
local twist [v; w]); RX/RY/RZ and RevoluteUnaligned (q = angle, rad); PX/PY/PZ and
PrismaticUnaligned (q = displacement, m); SphericalZYX (q = (z, y, x) Euler angles
with R = Rz(q0) Ry(q1) Rx(q2), v = their rates). Anything else raises ValueError
naming the joint and its type.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.models.casadi_spatial import (
    cross,
    quat_xyzw_multiply,
    rotation_axis_angle,
    rotation_from_quat_xyzw,
    rotation_x,
    rotation_y,
    rotation_z,
)

# Below this squared rotation angle (rad^2) the exponential map uses its Taylor
# series (truncation error < 1e-16 at the threshold) instead of the closed form,
# whose divisions by theta lose precision and have no derivative at 0.
EXP_SERIES_THETA_SQ = 1e-4

_AXES = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}
_ROTATIONS = {"X": rotation_x, "Y": rotation_y, "Z": rotation_z}

SUPPORTED_JOINTS = (
    "JointModelFreeFlyer", "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
    "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned", "JointModelSphericalZYX",
)


@dataclass(frozen=True)
class JointTranscription:
    """One Pinocchio joint: its kind, indices, constant placement in its parent
    joint's frame (R (3, 3), p (3,)), and axis for 1-DoF joints."""

    index: int
    name: str
    kind: str  # "free_flyer" | "revolute" | "prismatic" | "spherical_zyx"
    parent: int
    idx_q: int
    idx_v: int
    nq: int
    nv: int
    placement_rotation: np.ndarray
    placement_translation: np.ndarray
    axis: np.ndarray | None = None
    aligned_axis: str | None = None  # "X" | "Y" | "Z" for RX.. / PX..

    # -- kinematics ---------------------------------------------------------
    def transform(self, q_j: ca.SX) -> tuple[ca.SX, ca.SX]:
        """M_J(q): rotation (3, 3) and translation (3, 1) of the joint's moving
        frame in its rest frame."""
        if self.kind == "free_flyer":
            return rotation_from_quat_xyzw(q_j[3:7]), q_j[0:3]
        if self.kind == "revolute":
            if self.aligned_axis is not None:
                R = _ROTATIONS[self.aligned_axis](q_j[0])
            else:
                R = rotation_axis_angle(self.axis, q_j[0])
            return R, ca.SX.zeros(3, 1)
        if self.kind == "prismatic":
            return ca.SX.eye(3), ca.SX(self.axis.reshape(3, 1)) * q_j[0]
        if self.kind == "spherical_zyx":
            return ca.mtimes(ca.mtimes(rotation_z(q_j[0]), rotation_y(q_j[1])), rotation_x(q_j[2])), ca.SX.zeros(3, 1)
        raise AssertionError(self.kind)

    def motion_subspace(self, q_j: ca.SX) -> tuple[ca.SX, ca.SX]:
        """S(q) in the joint's local frame, as (linear (3, nv), angular (3, nv))."""
        if self.kind == "free_flyer":
            return ca.SX(np.hstack([np.eye(3), np.zeros((3, 3))])), ca.SX(np.hstack([np.zeros((3, 3)), np.eye(3)]))
        if self.kind == "revolute":
            return ca.SX.zeros(3, 1), ca.SX(self.axis.reshape(3, 1))
        if self.kind == "prismatic":
            return ca.SX(self.axis.reshape(3, 1)), ca.SX.zeros(3, 1)
        if self.kind == "spherical_zyx":
            s1, c1 = ca.sin(q_j[1]), ca.cos(q_j[1])
            s2, c2 = ca.sin(q_j[2]), ca.cos(q_j[2])
            angular = ca.vertcat(ca.horzcat(-s1, 0, 1), ca.horzcat(c1 * s2, c2, 0), ca.horzcat(c1 * c2, -s2, 0))
            return ca.SX.zeros(3, 3), angular
        raise AssertionError(self.kind)

    def bias_angular(self, q_j: ca.SX, v_j: ca.SX) -> ca.SX | None:
        """c = (dS/dt) v in the local frame (angular part; the linear part is
        zero), or None where S is constant."""
        if self.kind != "spherical_zyx":
            return None
        s1, c1 = ca.sin(q_j[1]), ca.cos(q_j[1])
        s2, c2 = ca.sin(q_j[2]), ca.cos(q_j[2])
        d0, d1, d2 = v_j[0], v_j[1], v_j[2]
        return ca.vertcat(
            -c1 * d1 * d0,
            (c1 * c2 * d2 - s1 * s2 * d1) * d0 - s2 * d2 * d1,
            -(s1 * c2 * d1 + c1 * s2 * d2) * d0 - c2 * d2 * d1,
        )

    # -- configuration space -------------------------------------------------
    def integrate(self, q_j: ca.SX, dv_j: ca.SX) -> ca.SX:
        """q_j (+) dv_j, with dv_j = v_j dt the tangent increment.

        Free-flyer: M(q) exp6(dv) with dv the local twist increment (the same as
        pinocchio.integrate), the quaternion updated by the Hamilton product with
        exp(w dt) (keeps unit norm and the sign of q_j for rotations below pi).
        Every other supported joint lives in R^n: q_j + dv_j.
        """
        if self.kind != "free_flyer":
            return q_j + dv_j
        p, quat = q_j[0:3], q_j[3:7]
        dv_lin, phi = dv_j[0:3], dv_j[3:6]
        theta_sq = ca.dot(phi, phi)
        small = theta_sq < EXP_SERIES_THETA_SQ
        theta = ca.sqrt(theta_sq)
        t2, t4 = theta_sq, theta_sq * theta_sq
        # exp(phi) as a quaternion: [sin(theta/2)/theta * phi, cos(theta/2)]
        half_sinc = ca.if_else(small, 0.5 - t2 / 48 + t4 / 3840, ca.sin(theta / 2) / theta)
        half_cos = ca.if_else(small, 1 - t2 / 8 + t4 / 384, ca.cos(theta / 2))
        quat_new = quat_xyzw_multiply(quat, ca.vertcat(half_sinc * phi, half_cos))
        # V(phi) = I + (1 - cos)/theta^2 [phi]x + (theta - sin)/theta^3 [phi]x^2
        b = ca.if_else(small, 0.5 - t2 / 24 + t4 / 720, (1 - ca.cos(theta)) / theta_sq)
        c = ca.if_else(small, 1.0 / 6 - t2 / 120 + t4 / 5040, (theta - ca.sin(theta)) / (theta_sq * theta))
        phi_x_v = cross(phi, dv_lin)
        translation_local = dv_lin + b * phi_x_v + c * cross(phi, phi_x_v)
        R = rotation_from_quat_xyzw(quat)
        return ca.vertcat(p + ca.mtimes(R, translation_local), quat_new)


    def difference(self, q0_j: ca.SX, q1_j: ca.SX) -> ca.SX:
        """The tangent increment d (nv_j) with q0_j (+) d = q1_j
        (pinocchio.difference). Free-flyer: log6(M(q0)^-1 M(q1)) as the local
        twist [v; w], the rotation taken the short way (|w| <= pi; undefined at
        exactly pi). Every other supported joint: q1_j - q0_j."""
        if self.kind != "free_flyer":
            return q1_j - q0_j
        p0, quat0 = q0_j[0:3], q0_j[3:7]
        p1, quat1 = q1_j[0:3], q1_j[3:7]
        p_rel = ca.mtimes(rotation_from_quat_xyzw(quat0).T, p1 - p0)
        conj0 = ca.vertcat(-quat0[0:3], quat0[3])
        rel = quat_xyzw_multiply(conj0, quat1)
        rel = ca.if_else(rel[3] < 0, -rel, rel)  # same rotation, w >= 0: the short way
        vec, w = rel[0:3], rel[3]
        s_sq = ca.dot(vec, vec)  # sin^2(theta / 2)
        x_sq = s_sq / (w * w)
        # theta / sin(theta/2) = 2 atan2(s, w) / s, by its series for small s
        ratio = ca.if_else(s_sq < EXP_SERIES_THETA_SQ,
                           (2 / w) * (1 - x_sq / 3 + x_sq * x_sq / 5 - x_sq * x_sq * x_sq / 7),
                           2 * ca.atan2(ca.sqrt(s_sq), w) / ca.sqrt(s_sq))
        phi = ratio * vec
        theta_sq = ca.dot(phi, phi)
        theta = ca.sqrt(theta_sq)
        # V^-1(phi) = I - [phi]x / 2 + c [phi]x^2, c = (1 - (theta/2) cot(theta/2)) / theta^2
        c = ca.if_else(theta_sq < EXP_SERIES_THETA_SQ,
                       1.0 / 12 + theta_sq / 720 + theta_sq * theta_sq / 30240,
                       (1 - theta * ca.sin(theta) / (2 * (1 - ca.cos(theta)))) / theta_sq)
        phi_x_p = cross(phi, p_rel)
        nu = p_rel - 0.5 * phi_x_p + c * cross(phi, phi_x_p)
        return ca.vertcat(nu, phi)


def transcribe_joint(model, index: int) -> JointTranscription:
    """The JointTranscription of `model.joints[index]` (index >= 1); a ValueError
    naming the joint and its type if it is not supported."""
    jmodel = model.joints[index]
    shortname = jmodel.shortname()
    name = model.names[index]
    placement = model.jointPlacements[index]
    common = dict(
        index=index, name=name, parent=int(model.parents[index]), idx_q=int(jmodel.idx_q),
        idx_v=int(jmodel.idx_v), nq=int(jmodel.nq), nv=int(jmodel.nv),
        placement_rotation=np.array(placement.rotation, dtype=float),
        placement_translation=np.array(placement.translation, dtype=float),
    )
    if shortname == "JointModelFreeFlyer":
        return JointTranscription(kind="free_flyer", **common)
    if shortname == "JointModelSphericalZYX":
        return JointTranscription(kind="spherical_zyx", **common)
    for prefix, kind in (("JointModelR", "revolute"), ("JointModelP", "prismatic")):
        letter = shortname[len(prefix):]
        if shortname.startswith(prefix) and letter in _AXES:
            return JointTranscription(kind=kind, axis=_AXES[letter], aligned_axis=letter, **common)
    if shortname in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.array(jmodel.extract().axis, dtype=float).reshape(3)
        if not np.all(np.isfinite(axis)) or not np.any(axis):
            raise ValueError(f"joint '{name}' ({shortname}) has an invalid axis {axis}")
        kind = "revolute" if shortname == "JointModelRevoluteUnaligned" else "prismatic"
        # Used as given, as Pinocchio does (its axes are unit vectors by contract).
        return JointTranscription(kind=kind, axis=axis, **common)
    raise ValueError(
        f"joint '{name}' (index {index}) has type {shortname}, which the CasADi transcription does not "
        f"support; supported: {', '.join(SUPPORTED_JOINTS)}"
    )


__all__ = ["JointTranscription", "transcribe_joint", "SUPPORTED_JOINTS", "EXP_SERIES_THETA_SQ"]
