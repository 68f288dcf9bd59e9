"""The heading frame of a turning robot: the world turned by the reference yaw about z.

The MPC's rigid-body model (rigid_body.py) writes the base rotation as a small rotation
vector in world axes with constant world-axis inertia: exact near the pose it was built
at, wrong once the robot has turned by more than a few tenths of a radian. A walking MPC
therefore plans in the heading frame of the tick: the world rotated about z by the base
reference's yaw at the tick, psi. There the robot's rotation vector is small again (its
yaw over a 1 s horizon at 0.3 rad/s is within +-0.3 rad of psi) and its inertia is the
start posture's, whatever the robot's yaw in the world; gravity is along z in both.

`to_heading(psi)` maps world vectors into the frame (R_z(psi)^T v), `from_heading` back. A
base state (12,) maps as p, v, omega (vectors) and theta -> log3(R_z(psi)^T exp3(theta)).
Forces map as vectors; a torque map tau = J^T f (J: 3 x n, world) becomes R_z^T J.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin


def yaw_rotation(psi: float) -> np.ndarray:
    """R_z(psi) (3, 3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotate_vectors(v: np.ndarray, R: np.ndarray) -> np.ndarray:
    """R v for an array of 3-vectors along its last axis (..., 3k): each consecutive triple turned."""
    v = np.asarray(v, float)
    shape = v.shape
    return (v.reshape(-1, 3) @ R.T).reshape(shape)


def rotate_base_states(x: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Base states (..., 12) (p, theta, v, omega) in the frame turned by R (R maps old axes to new:
    new = R old); theta through the rotation matrix (exact, any angle)."""
    x = np.asarray(x, float)
    out = x.copy()
    flat, fo = x.reshape(-1, x.shape[-1]), out.reshape(-1, x.shape[-1])
    fo[:, 0:3] = flat[:, 0:3] @ R.T
    fo[:, 6:9] = flat[:, 6:9] @ R.T
    fo[:, 9:12] = flat[:, 9:12] @ R.T
    for k in range(flat.shape[0]):
        fo[k, 3:6] = pin.log3(R @ pin.exp3(flat[k, 3:6]))
    return out


def to_heading(psi: float) -> np.ndarray:
    """The rotation (3, 3) from world axes into the heading frame of yaw psi (rad): R_z(psi)^T."""
    return yaw_rotation(psi).T


def from_heading(psi: float) -> np.ndarray:
    """The rotation (3, 3) from the heading frame of yaw psi (rad) back to world axes: R_z(psi)."""
    return yaw_rotation(psi)


def yaw_of_quaternion_xyzw(quat: np.ndarray) -> float:
    """The yaw (rad, in (-pi, pi]) of a unit quaternion (x, y, z, w): atan2 of the rotated x axis."""
    x, y, z, w = (float(c) for c in quat)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def continuous_rotation_vectors(theta: np.ndarray) -> np.ndarray:
    """Rotation vectors (n, 3) of the same rotations, each the equivalent (theta or theta - 2 pi
    theta / |theta|) closest to the one before: no jump of ~2 pi where a turn passes pi, so
    that interpolating between consecutive rows stays between their rotations."""
    out = np.array(theta, float)
    for k in range(1, out.shape[0]):
        angle = float(np.linalg.norm(out[k]))
        if angle < 1e-12:
            continue
        for turns in (-1.0, 1.0):
            other = out[k] * (1.0 + turns * 2.0 * math.pi / angle)
            if np.linalg.norm(other - out[k - 1]) < np.linalg.norm(out[k] - out[k - 1]):
                out[k] = other
    return out
