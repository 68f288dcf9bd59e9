"""Spatial algebra on CasADi SX, in Pinocchio's conventions.

A spatial motion vector is a (6, 1) column `[linear; angular]` (Pinocchio's
order); a spatial force likewise `[force; torque]`. A placement is a pair
`(R, p)`: the rotation (3, 3) and translation (3, 1) of a frame B in a frame A
(`A_R_B`, `A_p_B`), so a point `x_B` maps to `R x_B + p`.

Rigid-body inertias are kept "about the origin of the frame they are expressed
in" as `(m, h, I_o)`: mass (kg), first moment `h = m c` (kg m) and rotational
inertia about the origin `I_o = I_c - m [c]x^2` (kg m^2). This form is additive:
the inertia of a union of bodies is the sum of the triples, which is what the
composite-inertia and centroidal algorithms accumulate.

Constants (Pinocchio's numeric placements, axes, inertias) enter as numpy arrays;
CasADi folds multiplications by 0 and 1, so identity placements cost nothing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import casadi as ca
import numpy as np

Matrix = Union[ca.SX, np.ndarray]


def skew(w: ca.SX) -> ca.SX:
    """The (3, 3) cross-product matrix [w]x of a (3, 1) vector."""
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def cross(a: ca.SX, b: ca.SX) -> ca.SX:
    """a x b for (3, 1) columns (written out: keeps the graph minimal)."""
    return ca.vertcat(
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    )


def rotation_x(angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rotation_y(angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))


def rotation_z(angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def rotation_axis_angle(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues' rotation about a constant unit `axis` (3,) by `angle` (rad)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return ca.SX(np.eye(3)) + ca.sin(angle) * ca.SX(k) + (1 - ca.cos(angle)) * ca.SX(k @ k)


def rotation_from_quat_xyzw(quat_xyzw: ca.SX) -> ca.SX:
    """Rotation matrix of a quaternion (x, y, z, w); the same formula as Eigen's
    `toRotationMatrix` (exact for unit quaternions, no normalisation)."""
    x, y, z, w = quat_xyzw[0], quat_xyzw[1], quat_xyzw[2], quat_xyzw[3]
    tx, ty, tz = 2 * x, 2 * y, 2 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return ca.vertcat(
        ca.horzcat(1 - (tyy + tzz), txy - twz, txz + twy),
        ca.horzcat(txy + twz, 1 - (txx + tzz), tyz - twx),
        ca.horzcat(txz - twy, tyz + twx, 1 - (txx + tyy)),
    )


def quat_xyzw_multiply(a: ca.SX, b: ca.SX) -> ca.SX:
    """Hamilton product a * b of quaternions stored (x, y, z, w)."""
    av, aw = a[0:3], a[3]
    bv, bw = b[0:3], b[3]
    vec = aw * bv + bw * av + cross(av, bv)
    return ca.vertcat(vec, aw * bw - ca.dot(av, bv))


def motion_to_world(R: ca.SX, p: ca.SX, linear: Matrix, angular: Matrix) -> tuple[ca.SX, ca.SX]:
    """Express motions given in frame B (placement (R, p) in the world) in the
    world frame, about the world origin: w = R w_B, v = R v_B + p x w.
    `linear` and `angular` are (3, n): one motion per column."""
    w = ca.mtimes(R, angular)
    return ca.mtimes(R, linear) + ca.mtimes(skew(p), w), w


def motion_cross(v: ca.SX, m: ca.SX) -> ca.SX:
    """Spatial motion cross product v x m for (6, 1) columns [linear; angular]."""
    vl, vw, ml, mw = v[0:3], v[3:6], m[0:3], m[3:6]
    return ca.vertcat(cross(vw, ml) + cross(vl, mw), cross(vw, mw))


def force_cross(v: ca.SX, f: ca.SX) -> ca.SX:
    """Dual cross product v x* f of a motion v and a force f (both (6, 1))."""
    vl, vw, fl, fa = v[0:3], v[3:6], f[0:3], f[3:6]
    return ca.vertcat(cross(vw, fl), cross(vw, fa) + cross(vl, fl))


@dataclass
class InertiaAboutOrigin:
    """A rigid-body inertia expressed about the origin of its frame (see module doc)."""

    mass: ca.SX  # kg, (1, 1)
    first_moment: ca.SX  # m * c, kg m, (3, 1)
    rotational: ca.SX  # I_o, kg m^2, (3, 3)

    def __add__(self, other: "InertiaAboutOrigin") -> "InertiaAboutOrigin":
        return InertiaAboutOrigin(self.mass + other.mass,
                                  self.first_moment + other.first_moment,
                                  self.rotational + other.rotational)

    def apply(self, motion: ca.SX) -> ca.SX:
        """The momentum I * motion: (6, n) forces [m v - h x w; I_o w + h x v]
        for (6, n) motions [v; w] (one per column)."""
        vl, vw = motion[0:3, :], motion[3:6, :]
        h_x = skew(self.first_moment)
        return ca.vertcat(self.mass * vl - ca.mtimes(h_x, vw),
                          ca.mtimes(self.rotational, vw) + ca.mtimes(h_x, vl))


def body_inertia_in_world(mass: float, com_local: np.ndarray, inertia_com_local: np.ndarray,
                          R: ca.SX, p: ca.SX) -> InertiaAboutOrigin:
    """The world-frame inertia (about the world origin) of a body with mass (kg),
    centre of mass `com_local` (3,) and inertia about it `inertia_com_local`
    (3, 3) in its own frame, whose frame sits at (R, p) in the world."""
    c_world = ca.mtimes(R, com_local.reshape(3, 1)) + p
    Rt = R.T
    inertia_com_world = ca.mtimes(ca.mtimes(R, inertia_com_local), Rt)
    c_skew = skew(c_world)
    rotational = inertia_com_world - mass * ca.mtimes(c_skew, c_skew)
    return InertiaAboutOrigin(ca.SX(mass), mass * c_world, rotational)
