"""MuJoCo <-> Pinocchio state conversion: the one place where conventions meet.

Free-flyer robots (B1 + Z1)
---------------------------
=================  =========================================  ==========================================
quantity           MuJoCo (`qpos`, `qvel`)                    Pinocchio (`q`, `v`)
=================  =========================================  ==========================================
base position      `qpos[0:3]`, world frame                   `q[0:3]`, world frame (same)
base orientation   `qpos[3:7]` = quat_wxyz (world <- base)    `q[3:7]` = quat_xyzw (world <- base)
base linear vel.   `qvel[0:3]` = v_world of the base origin   `v[0:3]` = v_local = R^T v_world
base angular vel.  `qvel[3:6]` = omega_body (= omega_local)   `v[3:6]` = omega_local (same)
joints             in the scene's order                       in the Pinocchio model's order
=================  =========================================  ==========================================

Joints are matched BY NAME (MuJoCo keeps the file's leg order FR, FL, RR, RL; a URDF-built
Pinocchio model uses FL, FR, RL, RR): never by index.

With `T = blkdiag(R, I_3, P)` (P the joint permutation), `qvel = T v`. Equal kinetic
energy and equal power give

    M_pin = T^T M_mj T,        tau_pin = T^T tau_mj,
    h_pin = T^T (h_mj + M_mj Tdot v),   Tdot v = [R (omega_local x v_local); 0; 0],

the last term coming from differentiating `v_world = R v_local` (without it the bias
forces disagree by hundreds of newtons).

Ballbot
-------
MuJoCo's plant has a ball on a free joint, the base on a ball joint at the ball centre
(its `qpos` is the quaternion ball -> base, its `qvel` the relative angular velocity in
the base frame) and the arm joints. The controller model (8 DoF) has the ball position
(x, y), the base ZYX Euler angles (yaw psi, pitch theta, roll phi; R = Rz Ry Rx) and the
arm angles; `v` is their time derivative. Rolling without slip and without spin gives

    omega_ball_world = (1/r) (-ydot, xdot, 0),
    omega_base_local = E(theta, phi) (psidot, thetadot, phidot),
    qvel_balljoint   = omega_base_local - R_base^T omega_ball_world,

i.e. `qvel = G(qpos) v` (`ballbot_rolling_jacobian`), and the reduced dynamics are
`M_pin = G^T M_mj G`, `h_pin = G^T (h_mj + M_mj Gdot v)` (`ballbot_rolling_bias_velocity`
gives `Gdot v`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


# -- quaternions ---------------------------------------------------------------------
def quat_wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo order (w, x, y, z) -> Pinocchio order (x, y, z, w)."""
    q = np.asarray(quat_wxyz, dtype=float)
    return np.array([q[1], q[2], q[3], q[0]])


def quat_xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """Pinocchio order (x, y, z, w) -> MuJoCo order (w, x, y, z)."""
    q = np.asarray(quat_xyzw, dtype=float)
    return np.array([q[3], q[0], q[1], q[2]])


def rotation_from_quat_wxyz(quat_wxyz: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix (world <- body) of a quaternion in (w, x, y, z) order (normalised first)."""
    q = np.asarray(quat_wxyz, dtype=float)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not n > 0.0:
        raise ValueError(f"quaternion {q} has no direction")
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, q / n)
    return R.reshape(3, 3)


def quat_wxyz_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z), w >= 0, of a rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q if q[0] >= 0 else -q


def quat_wxyz_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (w, x, y, z) quaternions."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw])


def quat_wxyz_conjugate(q: np.ndarray) -> np.ndarray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


# -- free-flyer robots -------------------------------------------------------------------
@dataclass(frozen=True)
class FreeFlyerMap:
    """Index maps between a MuJoCo scene holding a free-floating robot and its Pinocchio model.

    Build with `FreeFlyerMap.from_models(mj_model, pin_model)`; arrays are plain numpy.
    `qpos`/`qvel` are the whole scene's (they may hold other bodies, e.g. a door); `q`/`v`
    are the robot's Pinocchio configuration and velocity.
    """

    joint_names: tuple[str, ...]      # actuated joints, in Pinocchio order
    free_qpos_adr: int                # qpos address of the free joint (7 entries)
    free_dof_adr: int                 # qvel address of the free joint (6 entries)
    qpos_adr: np.ndarray              # qpos address of each joint, Pinocchio order
    dof_adr: np.ndarray               # qvel address of each joint, Pinocchio order
    actuator_ids: np.ndarray          # MuJoCo actuator driving each joint, Pinocchio order
    nv_mj: int

    @classmethod
    def from_models(cls, mj_model, pin_model, free_joint: str | None = None) -> "FreeFlyerMap":
        import mujoco

        if pin_model.joints[1].shortname() != "JointModelFreeFlyer":
            raise ValueError("pin_model: the first joint must be a free flyer")
        ff_name = free_joint or pin_model.names[1]
        jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, ff_name)
        if jid < 0 or mj_model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError(f"mj_model has no free joint named {ff_name!r}")
        names, qadr, dadr, act = [], [], [], []
        actuator_of_joint = {int(mj_model.actuator_trnid[a, 0]): a for a in range(mj_model.nu)
                             if mj_model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
        for j in range(2, pin_model.njoints):
            name = pin_model.names[j]
            if pin_model.joints[j].nq != 1 or pin_model.joints[j].nv != 1:
                raise ValueError(f"joint {name!r}: only 1-DoF joints after the free flyer are supported")
            mid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if mid < 0:
                raise ValueError(f"joint {name!r} of the Pinocchio model is not in the MuJoCo model")
            names.append(name)
            qadr.append(mj_model.jnt_qposadr[mid])
            dadr.append(mj_model.jnt_dofadr[mid])
            act.append(actuator_of_joint.get(mid, -1))
        return cls(tuple(names), int(mj_model.jnt_qposadr[jid]), int(mj_model.jnt_dofadr[jid]),
                   np.array(qadr), np.array(dadr), np.array(act), int(mj_model.nv))

    @property
    def nq(self) -> int:
        return 7 + len(self.joint_names)

    @property
    def nv(self) -> int:
        return 6 + len(self.joint_names)

    # configuration and velocity
    def q_from_mj(self, qpos: np.ndarray) -> np.ndarray:
        """Pinocchio q (position, quat_xyzw, joints) from MuJoCo qpos."""
        a = self.free_qpos_adr
        return np.concatenate([qpos[a:a + 3], quat_wxyz_to_xyzw(qpos[a + 3:a + 7]), qpos[self.qpos_adr]])

    def v_from_mj(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Pinocchio v (v_local, omega_local, joint rates) from MuJoCo qpos, qvel."""
        a, d = self.free_qpos_adr, self.free_dof_adr
        R = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
        return np.concatenate([R.T @ qvel[d:d + 3], qvel[d + 3:d + 6], qvel[self.dof_adr]])

    def write_mj(self, q: np.ndarray, v: np.ndarray | None, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write Pinocchio (q, v) into MuJoCo qpos, qvel (in place; other entries untouched)."""
        a, d = self.free_qpos_adr, self.free_dof_adr
        qpos[a:a + 3] = q[0:3]
        qpos[a + 3:a + 7] = quat_xyzw_to_wxyz(q[3:7])
        qpos[self.qpos_adr] = q[7:]
        if v is not None:
            R = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
            qvel[d:d + 3] = R @ v[0:3]
            qvel[d + 3:d + 6] = v[3:6]
            qvel[self.dof_adr] = v[6:]

    # dynamics
    def velocity_map(self, qpos: np.ndarray) -> np.ndarray:
        """T (nv_mj x nv): qvel = T v (zero rows for scene dofs that are not the robot's)."""
        a, d = self.free_qpos_adr, self.free_dof_adr
        T = np.zeros((self.nv_mj, self.nv))
        T[d:d + 3, 0:3] = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
        T[d + 3:d + 6, 3:6] = np.eye(3)
        T[self.dof_adr, np.arange(6, self.nv)] = 1.0
        return T

    def velocity_map_rate_times_v(self, qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Tdot v (nv_mj,): [R (omega_local x v_local); 0; 0]."""
        a, d = self.free_qpos_adr, self.free_dof_adr
        out = np.zeros(self.nv_mj)
        out[d:d + 3] = rotation_from_quat_wxyz(qpos[a + 3:a + 7]) @ np.cross(v[3:6], v[0:3])
        return out

    def mass_matrix_from_mj(self, M_mj: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        """M_pin = T^T M_mj T."""
        T = self.velocity_map(qpos)
        return T.T @ M_mj @ T

    def bias_from_mj(self, h_mj: np.ndarray, M_mj: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """h_pin = T^T (h_mj + M_mj Tdot v): Pinocchio's nle from MuJoCo's qfrc_bias."""
        v = self.v_from_mj(qpos, qvel)
        T = self.velocity_map(qpos)
        return T.T @ (h_mj + M_mj @ self.velocity_map_rate_times_v(qpos, v))

    def ctrl_from_joint_torque(self, tau_joints: np.ndarray, ctrl: np.ndarray) -> None:
        """Write joint torques (Pinocchio joint order) into MuJoCo ctrl by actuator (in place)."""
        if np.any(self.actuator_ids < 0):
            missing = [n for n, a in zip(self.joint_names, self.actuator_ids) if a < 0]
            raise ValueError(f"joints without an actuator: {missing}")
        ctrl[self.actuator_ids] = tau_joints


# -- ballbot -----------------------------------------------------------------------------
def zyx_from_rotation(R: np.ndarray) -> np.ndarray:
    """(yaw psi, pitch theta, roll phi) with R = Rz(psi) Ry(theta) Rx(phi)."""
    psi = np.arctan2(R[1, 0], R[0, 0])
    theta = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    phi = np.arctan2(R[2, 1], R[2, 2])
    return np.array([psi, theta, phi])


def rotation_from_zyx(angles: np.ndarray) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi) for angles (psi, theta, phi)."""
    psi, theta, phi = angles
    cz, sz, cy, sy, cx, sx = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return Rz @ Ry @ Rx


def zyx_rate_to_local_omega(angles: np.ndarray) -> np.ndarray:
    """E(theta, phi): omega_local = E (psidot, thetadot, phidot) (Pinocchio's SphericalZYX S)."""
    _, theta, phi = angles
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    return np.array([[-st, 0.0, 1.0], [ct * sp, cp, 0.0], [ct * cp, -sp, 0.0]])


def local_omega_to_zyx_rate(angles: np.ndarray, omega_local: np.ndarray) -> np.ndarray:
    """E(theta, phi)^-1 omega_local: ZYX angle rates; singular at pitch theta = +-pi/2 (ValueError)."""
    _, theta, phi = angles
    ct = math.cos(theta)
    if abs(ct) < 1e-9:
        raise ValueError(f"ZYX angles are singular at pitch {theta} rad (gimbal lock)")
    st, sp, cp = math.sin(theta), math.sin(phi), math.cos(phi)
    wx, wy, wz = omega_local
    psidot = (sp * wy + cp * wz) / ct
    return np.array([psidot, cp * wy - sp * wz, wx + st * psidot])


def _zyx_rate_matrix_dot_times_rate(angles: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Edot (psidot, thetadot, phidot)."""
    _, theta, phi = angles
    _, td, pd = rates
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    Edot = np.array([[-ct * td, 0.0, 0.0],
                     [-st * sp * td + ct * cp * pd, -sp * pd, 0.0],
                     [-st * cp * td - ct * sp * pd, -cp * pd, 0.0]])
    return Edot @ rates


@dataclass(frozen=True)
class BallbotMap:
    """Index maps between the MuJoCo ballbot scene and the 8-DoF Pinocchio ballbot model.

    Pinocchio `q = (x, y, psi, theta, phi, arm_1..n)`, `v = qdot`.
    """

    radius: float
    ball_qpos_adr: int
    ball_dof_adr: int
    base_qpos_adr: int
    base_dof_adr: int
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    nv_mj: int

    @classmethod
    def from_model(cls, mj_model, radius: float, ball_joint: str, base_joint: str,
                   arm_joints: list[str]) -> "BallbotMap":
        import mujoco

        def jid(name, kind):
            j = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0 or mj_model.jnt_type[j] != kind:
                raise ValueError(f"mj_model has no joint {name!r} of type {kind}")
            return j
        b = jid(ball_joint, mujoco.mjtJoint.mjJNT_FREE)
        s = jid(base_joint, mujoco.mjtJoint.mjJNT_BALL)
        arm = [jid(n, mujoco.mjtJoint.mjJNT_HINGE) for n in arm_joints]
        return cls(float(radius), int(mj_model.jnt_qposadr[b]), int(mj_model.jnt_dofadr[b]),
                   int(mj_model.jnt_qposadr[s]), int(mj_model.jnt_dofadr[s]),
                   mj_model.jnt_qposadr[arm].copy(), mj_model.jnt_dofadr[arm].copy(), int(mj_model.nv))

    @property
    def n_arm(self) -> int:
        return len(self.arm_qpos_adr)

    @property
    def nv(self) -> int:
        return 5 + self.n_arm

    @property
    def nq(self) -> int:
        return self.nv

    def base_rotation(self, qpos: np.ndarray) -> np.ndarray:
        """R_world<-base = R_ball R_rel."""
        a, s = self.ball_qpos_adr, self.base_qpos_adr
        return rotation_from_quat_wxyz(qpos[a + 3:a + 7]) @ rotation_from_quat_wxyz(qpos[s:s + 4])

    def q_from_mj(self, qpos: np.ndarray) -> np.ndarray:
        a = self.ball_qpos_adr
        return np.concatenate([qpos[a:a + 2], zyx_from_rotation(self.base_rotation(qpos)), qpos[self.arm_qpos_adr]])

    def v_from_mj(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """(xdot, ydot, ZYX rates, arm rates); the ball's own spin is not part of the model."""
        a, d, s = self.ball_qpos_adr, self.ball_dof_adr, self.base_dof_adr
        R_ball = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
        R_base = self.base_rotation(qpos)
        omega_ball_world = R_ball @ qvel[d + 3:d + 6]
        omega_base_local = qvel[s:s + 3] + R_base.T @ omega_ball_world
        angles = zyx_from_rotation(R_base)
        rates = local_omega_to_zyx_rate(angles, omega_base_local)
        return np.concatenate([qvel[d:d + 2], rates, qvel[self.arm_dof_adr]])

    def write_mj(self, q: np.ndarray, v: np.ndarray | None, qpos: np.ndarray, qvel: np.ndarray,
                 ball_quat_wxyz: np.ndarray | None = None) -> None:
        """Write Pinocchio (q, v) into MuJoCo qpos, qvel (in place), ball rolling without slip.

        `ball_quat_wxyz` (the ball's own orientation, invisible to the model) defaults to
        the one already in `qpos`.
        """
        a, d, s = self.ball_qpos_adr, self.ball_dof_adr, self.base_qpos_adr
        if ball_quat_wxyz is not None:
            qpos[a + 3:a + 7] = np.asarray(ball_quat_wxyz) / np.linalg.norm(ball_quat_wxyz)
        qpos[a:a + 3] = [q[0], q[1], self.radius]
        R_ball = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
        R_base = rotation_from_zyx(q[2:5])
        qpos[s:s + 4] = quat_wxyz_from_rotation(R_ball.T @ R_base)
        qpos[self.arm_qpos_adr] = q[5:]
        if v is not None:
            rows = self._robot_rows()
            qvel[rows] = (self.rolling_jacobian(qpos) @ v)[rows]

    def _robot_rows(self) -> np.ndarray:
        mask = np.zeros(self.nv_mj, dtype=bool)
        mask[self.ball_dof_adr:self.ball_dof_adr + 6] = True
        mask[self.base_dof_adr:self.base_dof_adr + 3] = True
        mask[self.arm_dof_adr] = True
        return mask

    def rolling_jacobian(self, qpos: np.ndarray) -> np.ndarray:
        """G (nv_mj x nv): qvel = G v for rolling without slip or spin."""
        a, d, s = self.ball_qpos_adr, self.ball_dof_adr, self.base_dof_adr
        r = self.radius
        R_ball = rotation_from_quat_wxyz(qpos[a + 3:a + 7])
        R_base = self.base_rotation(qpos)
        angles = zyx_from_rotation(R_base)
        J_omega_ball_world = np.array([[0.0, -1.0 / r], [1.0 / r, 0.0], [0.0, 0.0]])  # on (xdot, ydot)
        G = np.zeros((self.nv_mj, self.nv))
        G[d + 0, 0] = 1.0
        G[d + 1, 1] = 1.0
        G[d + 3:d + 6, 0:2] = R_ball.T @ J_omega_ball_world
        G[s:s + 3, 0:2] = -R_base.T @ J_omega_ball_world
        G[s:s + 3, 2:5] = zyx_rate_to_local_omega(angles)
        G[self.arm_dof_adr, np.arange(5, self.nv)] = 1.0
        return G

    def rolling_bias_velocity(self, qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Gdot v (nv_mj,) along the motion with reduced velocity v.

        Ball angular velocity in its body frame: d/dt (R_ball^T w) = -[w_b]x w_b = 0.
        Relative base rate: d/dt (E rates - R_base^T w_ball) = Edot rates + w_base_local x (R_base^T w_ball).
        """
        s = self.base_dof_adr
        r = self.radius
        R_base = self.base_rotation(qpos)
        angles = zyx_from_rotation(R_base)
        rates = v[2:5]
        omega_ball_world = np.array([-v[1] / r, v[0] / r, 0.0])
        omega_base_local = zyx_rate_to_local_omega(angles) @ rates
        out = np.zeros(self.nv_mj)
        out[s:s + 3] = _zyx_rate_matrix_dot_times_rate(angles, rates) + np.cross(omega_base_local, R_base.T @ omega_ball_world)
        return out

    def mass_matrix_from_mj(self, M_mj: np.ndarray, qpos: np.ndarray) -> np.ndarray:
        G = self.rolling_jacobian(qpos)
        return G.T @ M_mj @ G

    def bias_from_mj(self, h_mj: np.ndarray, M_mj: np.ndarray, qpos: np.ndarray, v: np.ndarray) -> np.ndarray:
        """h_pin = G^T (h_mj + M_mj Gdot v) at a rolling state (qvel = G v)."""
        G = self.rolling_jacobian(qpos)
        return G.T @ (h_mj + M_mj @ self.rolling_bias_velocity(qpos, v))
