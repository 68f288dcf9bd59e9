"""Joint-torque and joint-position limits of B1 + Z1 as rows of the single-rigid-body MPC.

Torques. With the stance feet fixed and the motion quasi-static, the actuated rows of the
floating-base dynamics give the joint torques as a linear map of the MPC's inputs:

    tau_leg_i = g_leg_i(q) - J_foot_i(q)^T f_i        (3 joints of leg i, f_i ground on robot)
    tau_arm   = g_arm(q)   + J_ee(q)^T f_ee           (joint1..6; the load pushes with -f_ee)

J_foot_i is the 3 x 3 block of the foot point's linear Jacobian (world axes) in leg i's
columns, J_ee the 3 x 6 block of `tool_point`'s in the arm's, g the generalised gravity
(Pinocchio's computeGeneralizedGravity). The blocks are computed at the estimated q on
every MPC tick and passed as OCP parameters (`TORQUE_PARAMETERS`); the inertial terms
(M a + C v of the joints) are dropped, as the MPC drops them for the whole body.

Joint positions. With the feet fixed, the leg joints are a function of the base pose
alone; the arm's (6 joints for a 3D target, redundant) are constrained through the
object's position relative to the base (the object's reach box). The leg limits
become a box on the base pose (p_b, theta) around the standing pose: per axis, the
largest displacement for which the legs' inverse kinematics (feet held at their standing
positions) keeps every leg joint inside its URDF range shrunk by a margin
(`base_pose_box`), then shrunk jointly until all 64 corners of the 6D box are feasible.
"""

from __future__ import annotations

import hashlib
import itertools
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin


FEET = ("FR", "FL", "RR", "RL")
LEG_JOINTS = tuple(f"{foot}_{part}_joint" for foot in FEET for part in ("hip", "thigh", "calf"))
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 7))
LIMITED_JOINTS = LEG_JOINTS + ARM_JOINTS
N_TAU = len(LIMITED_JOINTS)
EE_FRAME = "tool_point"
TORQUE_PARAMETERS = {"J_legs": 36, "J_arm": 18, "tau_gravity": N_TAU}


@dataclass(frozen=True)
class JointLimits:
    """What the OCP needs: torque bounds (18,) N m in LIMITED_JOINTS order and the base-pose
    box [lo, hi] (6,) (m, rad) relative to the standing pose (p_b, theta)."""

    tau_max: np.ndarray
    base_box_lo: np.ndarray
    base_box_hi: np.ndarray


def velocity_indices(model: pin.Model, names: tuple[str, ...] = LIMITED_JOINTS) -> np.ndarray:
    """idx_v of the named one-DoF joints (ValueError naming a joint the model lacks)."""
    out = []
    for n in names:
        if not model.existJointName(n):
            raise ValueError(f"joint {n!r} is not in the model {model.name!r}")
        out.append(model.joints[model.getJointId(n)].idx_v)
    return np.array(out, dtype=int)


def configuration_indices(model: pin.Model, names: tuple[str, ...] = LIMITED_JOINTS) -> np.ndarray:
    return np.array([model.joints[model.getJointId(n)].idx_q for n in names], dtype=int)


def torque_limits(model: pin.Model, scale: float) -> np.ndarray:
    """URDF effort limits (N m) of LIMITED_JOINTS times `scale` (0 < scale)."""
    if not scale > 0.0:
        raise ValueError(f"scale must be > 0, got {scale}")
    return np.asarray(model.effortLimit, float)[velocity_indices(model)] * scale


def joint_limits_at(model: pin.Model, q0: np.ndarray, torque_limit_scale: float, leg_joint_margin_rad: float,
                    base_box_search: tuple[float, ...]) -> JointLimits:
    """JointLimits at the standing configuration q0 (Pinocchio order): |tau| <= torque_limit_scale *
    the URDF effort, the base-pose box that keeps every leg joint leg_joint_margin_rad inside its
    range, searched up to base_box_search (dx, dy, dz m, dtheta_x, y, z rad).

    The box search (a few hundred inverse-kinematics solves, ~0.4 s) runs once per (model, q0,
    settings): its result is kept in this process and on disk, in
    `$ROBOT_STACK_CACHE/joint_limits/` (default ~/.cache/robot_stack), under a digest of the
    model's kinematics and limits, q0, the settings and this module's source (`box_cache_key`);
    an unwritable cache only costs the search."""
    key = box_cache_key(model, q0, leg_joint_margin_rad, base_box_search)
    if key not in _BOX_CACHE:
        _BOX_CACHE[key] = _load_box(key)
    if _BOX_CACHE[key] is None:
        _BOX_CACHE[key] = base_pose_box(model, q0, leg_joint_margin_rad, np.array(base_box_search, float))
        _store_box(key, *_BOX_CACHE[key])
    lo, hi = _BOX_CACHE[key]
    return JointLimits(torque_limits(model, torque_limit_scale), lo.copy(), hi.copy())


_BOX_CACHE: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}


def box_cache_key(model: pin.Model, q0: np.ndarray, leg_joint_margin_rad: float,
                  base_box_search: tuple[float, ...]) -> str:
    """sha256 hex digest of everything `base_pose_box` reads: the joint tree and placements, the
    frames' placements, the position limits, q0, the margin, the search caps and this module's
    source (a changed algorithm is a new key)."""
    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(model.name.encode())
    h.update(np.array([model.nq, model.nv, model.njoints], np.int64).tobytes())
    h.update(np.asarray(model.parents, np.int64).tobytes())
    for placement in model.jointPlacements:
        h.update(np.ascontiguousarray(placement.homogeneous).tobytes())
    for frame in model.frames:
        h.update(frame.name.encode())
        h.update(np.ascontiguousarray(frame.placement.homogeneous).tobytes())
    for values in (model.lowerPositionLimit, model.upperPositionLimit, q0):
        h.update(np.ascontiguousarray(values, dtype=float).tobytes())
    h.update(np.array([leg_joint_margin_rad, *base_box_search], float).tobytes())
    return h.hexdigest()


def _box_path(key: str) -> Path:
    from robot_stack.models.b1_z1_description import cache_dir

    return cache_dir() / "joint_limits" / f"{key[:32]}.npz"


def _load_box(key: str) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        with np.load(_box_path(key)) as f:
            if str(f["key"]) != key:
                return None
            return np.array(f["lo"], float), np.array(f["hi"], float)
    except (OSError, KeyError, ValueError):
        return None


def _store_box(key: str, lo: np.ndarray, hi: np.ndarray) -> None:
    path = _box_path(key)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, partial = tempfile.mkstemp(suffix=".npz.part", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            np.savez(f, key=np.array(key), lo=lo, hi=hi)
        os.replace(partial, path)     # readers never see a half-written file
    except OSError:
        pass


def _frame_id(model: pin.Model, name: str) -> int:
    if model.existFrame(name, pin.FrameType.BODY):
        return model.getFrameId(name, pin.FrameType.BODY)
    if not model.existFrame(name):
        raise ValueError(f"frame {name!r} is not in the model")
    return model.getFrameId(name)


class TorqueMap:
    """Computes the OCP's torque parameters (J_legs, J_arm, tau_gravity) at a configuration."""

    def __init__(self, model: pin.Model, foot_frames: tuple[str, ...] = tuple(f"{f}_foot" for f in FEET),
                 ee_frame: str = EE_FRAME) -> None:
        self.model = model
        self.data = model.createData()
        self.foot_ids = [_frame_id(model, n) for n in foot_frames]
        self.ee_id = _frame_id(model, ee_frame)
        self.v_idx = velocity_indices(model)
        self.leg_cols = [velocity_indices(model, LEG_JOINTS[3 * i: 3 * i + 3]) for i in range(4)]
        self.arm_cols = velocity_indices(model, ARM_JOINTS)

    def parameters(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """{"J_legs": (36,), "J_arm": (18,), "tau_gravity": (18,)} at q (Pinocchio order);
        J blocks flattened column-major (as casadi.reshape reads them back)."""
        q = np.asarray(q, float)
        if q.shape != (self.model.nq,) or not np.all(np.isfinite(q)):
            raise ValueError(f"q must be a finite ({self.model.nq},) vector")
        m, d = self.model, self.data
        pin.computeJointJacobians(m, d, q)
        pin.updateFramePlacements(m, d)
        ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        legs = []
        for fid, cols in zip(self.foot_ids, self.leg_cols):
            J = pin.getFrameJacobian(m, d, fid, ref)[0:3]
            legs.append(J[:, cols].flatten(order="F"))
        J_ee = pin.getFrameJacobian(m, d, self.ee_id, ref)[0:3]
        g = pin.computeGeneralizedGravity(m, d, q)
        return {"J_legs": np.concatenate(legs), "J_arm": J_ee[:, self.arm_cols].flatten(order="F"),
                "tau_gravity": np.asarray(g)[self.v_idx].copy()}


def joint_torques(u: ca.SX, J_legs: ca.SX, J_arm: ca.SX, tau_gravity: ca.SX) -> ca.SX:
    """tau (18,) of the module docstring from the MPC input u (feet FR, FL, RR, RL, then f_ee)."""
    rows = []
    for i in range(4):
        J_i = ca.reshape(J_legs[9 * i: 9 * i + 9], 3, 3)
        rows.append(-ca.mtimes(J_i.T, u[3 * i: 3 * i + 3]))
    rows.append(ca.mtimes(ca.reshape(J_arm, 3, 6).T, u[12:15]))
    return tau_gravity + ca.vertcat(*rows)


def joint_torques_numpy(u: np.ndarray, params: dict[str, np.ndarray]) -> np.ndarray:
    """joint_torques on numbers: u (15,), params as TorqueMap.parameters returns them."""
    u = np.asarray(u, float)
    rows = [-params["J_legs"][9 * i: 9 * i + 9].reshape(3, 3, order="F").T @ u[3 * i: 3 * i + 3] for i in range(4)]
    rows.append(params["J_arm"].reshape(3, 6, order="F").T @ u[12:15])
    return params["tau_gravity"] + np.concatenate(rows)


def leg_inverse_kinematics(model: pin.Model, data: pin.Data, q_start: np.ndarray, foot_ids: list[int],
                           feet_world: np.ndarray, tol_m: float = 1e-7, max_iter: int = 50) -> np.ndarray | None:
    """Leg joints that put each foot at feet_world (4, 3) for the base pose in q_start (Newton on
    each leg's 3 x 3 block); None if it does not converge (out of reach or singular)."""
    q = q_start.copy()
    qi = [configuration_indices(model, LEG_JOINTS[3 * i: 3 * i + 3]) for i in range(4)]
    vi = [velocity_indices(model, LEG_JOINTS[3 * i: 3 * i + 3]) for i in range(4)]
    ref = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for _ in range(max_iter):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        err = np.array([feet_world[i] - data.oMf[f].translation for i, f in enumerate(foot_ids)])
        if np.max(np.abs(err)) < tol_m:
            return q
        for i, f in enumerate(foot_ids):
            J = pin.getFrameJacobian(model, data, f, ref)[0:3][:, vi[i]]
            if abs(np.linalg.det(J)) < 1e-9:
                return None
            q[qi[i]] += np.linalg.solve(J, err[i])
    return None


def _pose_q(q0: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """q0 with the base moved by delta = (dp (3,) world, dtheta (3,) world rotation vector)."""
    q = q0.copy()
    R0 = pin.Quaternion(q0[6], q0[3], q0[4], q0[5]).toRotationMatrix()
    q[0:3] = q0[0:3] + delta[0:3]
    q[3:7] = pin.Quaternion(pin.exp3(delta[3:6]) @ R0).coeffs()
    return q


def base_pose_box(model: pin.Model, q0: np.ndarray, margin_rad: float, search_max: np.ndarray,
                  bisections: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (6,) of the module docstring: base displacements (m, rad; world axes) from the pose
    in q0 that keep every leg joint inside [lower + margin, upper - margin] with the feet fixed.

    search_max (6,) caps the search per axis. ValueError if q0 itself violates the shrunk limits.
    """
    data = model.createData()
    tm = TorqueMap(model)
    pin.framesForwardKinematics(model, data, q0)
    feet = np.array([data.oMf[f].translation.copy() for f in tm.foot_ids])
    qi = configuration_indices(model, LEG_JOINTS)
    lower = np.asarray(model.lowerPositionLimit, float)[qi] + margin_rad
    upper = np.asarray(model.upperPositionLimit, float)[qi] - margin_rad

    def feasible(delta: np.ndarray) -> bool:
        q = leg_inverse_kinematics(model, data, _pose_q(q0, delta), tm.foot_ids, feet)
        return q is not None and bool(np.all(q[qi] >= lower) and np.all(q[qi] <= upper))

    if not feasible(np.zeros(6)):
        raise ValueError("base_pose_box: the standing configuration violates the leg joint limits minus the margin")
    search_max = np.asarray(search_max, float)
    lo, hi = np.zeros(6), np.zeros(6)
    for axis in range(6):
        for sign, out in ((1.0, hi), (-1.0, lo)):
            a, b = 0.0, float(search_max[axis])
            e = np.zeros(6)
            e[axis] = sign * b
            if feasible(e):
                out[axis] = sign * b
                continue
            for _ in range(bisections):
                mid = 0.5 * (a + b)
                e[axis] = sign * mid
                a, b = (mid, b) if feasible(e) else (a, mid)
            out[axis] = sign * a
    # Shrink jointly until every corner of the box is feasible.
    for _ in range(bisections):
        if all(feasible(np.where(np.array(c) > 0, hi, lo)) for c in itertools.product((0, 1), repeat=6)):
            break
        lo, hi = 0.9 * lo, 0.9 * hi
    return lo, hi
