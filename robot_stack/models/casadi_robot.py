"""CasADi SX transcription of a Pinocchio model: kinematics, Jacobians, dynamics,
centroidal quantities, ready for code generation.

`CasadiRobot(pin_model)` reads the (immutable) Pinocchio model once; each method
takes CasADi inputs and returns SX expressions named after the math, and
`function(name, ...)` returns a `casadi.Function` (SX, common subexpressions
eliminated) ready for `codegen`. Passing MX inputs to a method calls that cached
SX Function instead of expanding the graph into the MX expression.

Conventions (Pinocchio's):
- q (nq, 1), v (nv, 1), a (nv, 1), tau (nv, 1) in Pinocchio's joint order and
  layout; the free-flyer block of q is [x, y, z, quat_xyzw] (m, unit quaternion
  x, y, z, w) and its block of v is the twist in the base's local frame [v; w]
  (m/s, rad/s). SI units throughout.
- Spatial vectors are [linear; angular] (6, 1). Reference frames for frame
  quantities: "LOCAL" (the frame's own axes, about its origin), "WORLD" (world
  axes, about the world origin: Pinocchio's spatial-velocity convention) and
  "LOCAL_WORLD_ALIGNED" (world axes, about the frame's origin: linear part = the
  velocity of the frame origin in world coordinates).
- Dynamics: M(q) a + nle(q, v) = tau; gravity is the model's `gravity` (its
  linear part, m/s^2); the model's `armature` (kg m^2 or kg) is added to the
  diagonal of M and to rnea, as Pinocchio does.
- Centroidal momentum h_G = [m v_G; k_G] (N s; N m s): linear momentum and
  angular momentum about the centre of mass, world axes; A_G(q) v = h_G.

Several quantities in one Function share their forward pass when built from the
same symbols with common-subexpression elimination, e.g.
    q, v = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv)
    ca.Function("wbc", [q, v], [robot.crba(q), robot.nle(q, v),
                robot.frame_jacobian(q, "FL_foot"), ...], {"cse": True})
Quaternions in q must be unit (as for Pinocchio; nothing here normalises them).

Internally every algorithm runs in the world convention (all spatial quantities
in world axes about the world origin): velocities and forces then propagate by
plain sums, and the composite inertias by additions of (m, m c, I_o).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import casadi as ca
import numpy as np

from robot_stack.models.casadi_joints import JointTranscription, transcribe_joint
from robot_stack.models.casadi_spatial import (
    InertiaAboutOrigin,
    body_inertia_in_world,
    cross,
    force_cross,
    motion_cross,
    motion_to_world,
    skew,
)

REFERENCES = ("LOCAL", "WORLD", "LOCAL_WORLD_ALIGNED")

# function(name) -> (method, input names, output names, needs a frame)
_FUNCTIONS: dict[str, tuple[str, tuple[str, ...], tuple[str, ...], bool]] = {
    "rnea": ("rnea", ("q", "v", "a"), ("tau",), False),
    "crba": ("crba", ("q",), ("M",), False),
    "nle": ("nle", ("q", "v"), ("nle",), False),
    "generalized_gravity": ("generalized_gravity", ("q",), ("g",), False),
    "aba": ("aba", ("q", "v", "tau"), ("a",), False),
    "rnea_derivatives": ("rnea_derivatives", ("q", "v", "a"), ("dtau_dq", "dtau_dv", "dtau_da"), False),
    "aba_derivatives": ("aba_derivatives", ("q", "v", "tau"), ("a", "da_dq", "da_dv", "da_dtau"), False),
    "com": ("com", ("q",), ("com",), False),
    "centroidal_momentum": ("centroidal_momentum", ("q", "v"), ("h_G",), False),
    "centroidal_momentum_matrix": ("centroidal_momentum_matrix", ("q",), ("A_G",), False),
    "integrate": ("integrate", ("q", "v", "dt"), ("q_next",), False),
    "difference": ("difference", ("q0", "q1"), ("dq",), False),
    "frame_placement": ("frame_placement", ("q",), ("translation", "rotation"), True),
    "frame_jacobian": ("frame_jacobian", ("q",), ("J",), True),
    "frame_velocity": ("frame_velocity", ("q", "v"), ("velocity",), True),
    "frame_acceleration_drift": ("frame_acceleration_drift", ("q", "v"), ("drift",), True),
    "frame_classical_acceleration_drift": ("frame_classical_acceleration_drift", ("q", "v"), ("drift",), True),
}


@dataclass
class _Kinematics:
    """One forward pass, world convention, indexed by joint (0 = universe)."""

    rotation: list[ca.SX]  # world_R_joint (3, 3)
    translation: list[ca.SX]  # world_p_joint (3, 1)
    subspace: list[ca.SX | None]  # S in world axes about the world origin (6, nv_j)
    velocity: list[ca.SX] | None  # spatial velocity, world (6, 1)
    acceleration: list[ca.SX] | None  # spatial acceleration, world (6, 1)
    inertia: list[InertiaAboutOrigin | None]  # body inertia about the world origin


@dataclass
class FrameMotion:
    """One frame's kinematics at (q, v) (see CasadiRobot.frame_motions): world translation (3, 1)
    and rotation (3, 3), Jacobian (6, nv), velocity (6, 1), spatial and classical acceleration
    at zero joint acceleration (6, 1), the last four in the reference asked for."""

    translation: ca.SX
    rotation: ca.SX
    jacobian: ca.SX
    velocity: ca.SX
    drift: ca.SX
    classical_drift: ca.SX


class CasadiRobot:
    """Symbolic (CasADi SX) kinematics and dynamics of one Pinocchio model."""

    def __init__(self, model: Any) -> None:
        """`model` is a `pinocchio.Model`, read once (a copy is kept: later edits of
        `model` are not seen); unsupported joint types raise ValueError."""
        model = model.copy()
        self.model = model
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.joints: list[JointTranscription] = [transcribe_joint(model, i) for i in range(1, model.njoints)]
        self.gravity = np.array(model.gravity.linear, dtype=float).reshape(3)  # m/s^2
        self.armature = np.array(model.armature, dtype=float).reshape(self.nv)
        self._bodies = [(float(I.mass), np.array(I.lever, dtype=float), np.array(I.inertia, dtype=float))
                        for I in model.inertias]
        # Pinocchio's total mass and CoM leave out the universe's inertia.
        self.total_mass = float(sum(m for m, _, _ in self._bodies[1:]))
        self._parent = [int(p) for p in model.parents]
        self._dof_parent = self._dof_parents()
        self._frames = [(f.name, f.type, int(f.parentJoint), np.array(f.placement.rotation, dtype=float),
                         np.array(f.placement.translation, dtype=float)) for f in model.frames]
        self._function_cache: dict[tuple, ca.Function] = {}

    # ------------------------------------------------------------------ frames
    @property
    def frame_names(self) -> list[str]:
        return [f[0] for f in self._frames]

    def frame_id(self, frame: str | int, frame_type: Any = None) -> int:
        """The index of a frame given by name (optionally with its
        `pinocchio.FrameType`) or by index; ValueError if unknown or ambiguous."""
        if isinstance(frame, (int, np.integer)) and not isinstance(frame, bool):
            if not 0 <= int(frame) < len(self._frames):
                raise ValueError(f"frame index {frame} out of range [0, {len(self._frames)})")
            return int(frame)
        if not isinstance(frame, str):
            raise ValueError(f"frame must be a name or an index, got {frame!r}")
        ids = [i for i, f in enumerate(self._frames) if f[0] == frame and (frame_type is None or f[1] == frame_type)]
        if not ids:
            raise ValueError(f"unknown frame '{frame}'" + (f" of type {frame_type}" if frame_type is not None else ""))
        if len(ids) > 1:
            kinds = ", ".join(str(self._frames[i][1]) for i in ids)
            raise ValueError(f"frame name '{frame}' is ambiguous ({kinds}): pass frame_type or the frame index")
        return ids[0]

    # ------------------------------------------------------------ input checks
    def _column(self, x: Any, n: int, name: str) -> ca.SX:
        if isinstance(x, ca.SX):
            col = x
        else:
            try:
                values = np.array(ca.DM(x) if isinstance(x, ca.DM) else x, dtype=float)
            except (TypeError, ValueError) as err:
                raise ValueError(f"{name} must be a CasADi SX/MX or numeric column, got {type(x).__name__}") from err
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{name} contains NaN or inf")
            col = ca.SX(ca.DM(values.reshape(-1, 1) if values.ndim <= 1 else values))
        if col.shape != (n, 1):
            raise ValueError(f"{name} must have shape ({n}, 1), got {col.shape}")
        return col

    @staticmethod
    def _reference(reference: Any) -> str:
        name = getattr(reference, "name", reference)
        if name not in REFERENCES:
            raise ValueError(f"reference must be one of {REFERENCES} (or pinocchio.ReferenceFrame), got {reference!r}")
        return str(name)

    def _via_function(self, method: str, args: Sequence[Any], **kw: Any) -> Any | None:
        """For MX inputs: call the cached SX Function instead of inlining."""
        if not any(isinstance(x, ca.MX) for x in args):
            return None
        out = self.function(method, **kw)(*args)
        return out

    # ---------------------------------------------------------- forward pass
    def _kinematics(self, q: ca.SX, v: ca.SX | None = None, a: ca.SX | None = None,
                    gravity: bool = True, inertias: bool = False) -> _Kinematics:
        n = len(self.joints) + 1
        rot: list[ca.SX] = [ca.SX.eye(3)] + [None] * (n - 1)
        trans: list[ca.SX] = [ca.SX.zeros(3, 1)] + [None] * (n - 1)
        sub: list[ca.SX | None] = [None] * n
        vel = [ca.SX.zeros(6, 1)] + [None] * (n - 1) if v is not None else None
        acc = None
        if a is not None:
            g0 = -ca.SX(self.gravity.reshape(3, 1)) if gravity else ca.SX.zeros(3, 1)
            acc = [ca.vertcat(g0, ca.SX.zeros(3, 1))] + [None] * (n - 1)
        body: list[InertiaAboutOrigin | None] = [None] * n
        for jt in self.joints:
            i, par = jt.index, jt.parent
            qj = q[jt.idx_q:jt.idx_q + jt.nq]
            RJ, pJ = jt.transform(qj)
            Rl, pl = _compose_constant(jt.placement_rotation, jt.placement_translation, RJ, pJ)
            rot[i] = ca.mtimes(rot[par], Rl) if par else Rl
            trans[i] = trans[par] + ca.mtimes(rot[par], pl) if par else pl
            s_lin, s_ang = jt.motion_subspace(qj)
            lin_w, ang_w = motion_to_world(rot[i], trans[i], s_lin, s_ang)
            S = ca.vertcat(lin_w, ang_w)
            sub[i] = S
            if vel is not None:
                vj = ca.mtimes(S, v[jt.idx_v:jt.idx_v + jt.nv])
                vel[i] = vel[par] + vj
                if acc is not None:
                    acc_i = acc[par] + ca.mtimes(S, a[jt.idx_v:jt.idx_v + jt.nv]) + motion_cross(vel[i], vj)
                    c_ang = jt.bias_angular(qj, v[jt.idx_v:jt.idx_v + jt.nv])
                    if c_ang is not None:
                        c_lin_w, c_ang_w = motion_to_world(rot[i], trans[i], ca.SX.zeros(3, 1), c_ang)
                        acc_i = acc_i + ca.vertcat(c_lin_w, c_ang_w)
                    acc[i] = acc_i
            if inertias:
                m, c, I = self._bodies[i]
                body[i] = body_inertia_in_world(m, c, I, rot[i], trans[i])
        return _Kinematics(rot, trans, sub, vel, acc, body)

    def _support(self, joint: int) -> list[int]:
        """Joint indices from `joint` up to (not including) the universe."""
        chain = []
        while joint > 0:
            chain.append(joint)
            joint = self._parent[joint]
        return chain

    def _dof_parents(self) -> list[int]:
        """lambda(k): the parent degree of freedom of each dof (-1 at a root);
        the mass matrix has nonzeros only between a dof and its ancestors."""
        lam = [-1] * self.nv
        for jt in self.joints:
            par = self._parent[jt.index]
            parent_last = -1
            if par > 0:
                pj = self.joints[par - 1]
                parent_last = pj.idx_v + pj.nv - 1
            for k in range(jt.nv):
                lam[jt.idx_v + k] = parent_last if k == 0 else jt.idx_v + k - 1
        return lam

    # --------------------------------------------------------------- kinematics
    def joint_placement(self, q: Any, joint: int) -> tuple[ca.SX, ca.SX]:
        """world translation (3, 1) [m] and rotation (3, 3) of joint frame `joint`
        (Pinocchio's data.oMi[joint])."""
        q = self._column(q, self.nq, "q")
        if not 0 <= joint <= len(self.joints):
            raise ValueError(f"joint index {joint} out of range [0, {len(self.joints)}]")
        k = self._kinematics(q)
        return k.translation[joint], k.rotation[joint]

    def _frame_pose(self, k: _Kinematics, fid: int) -> tuple[ca.SX, ca.SX]:
        _, _, joint, Rf, pf = self._frames[fid]
        R, p = _compose_constant_right(k.rotation[joint], k.translation[joint], Rf, pf)
        return p, R

    def frame_placement(self, q: Any, frame: str | int) -> tuple[ca.SX, ca.SX]:
        """(world_p_frame (3, 1) [m], world_R_frame (3, 3)) of a frame."""
        out = self._via_function("frame_placement", (q,), frame=frame)
        if out is not None:
            return tuple(out)
        q = self._column(q, self.nq, "q")
        return self._frame_pose(self._kinematics(q), self.frame_id(frame))

    def _express(self, motion_world: ca.SX, p_f: ca.SX, R_f: ca.SX, reference: str) -> ca.SX:
        """Re-express spatial motion(s) (6, n), world axes about the world origin,
        in `reference` for a frame at (R_f, p_f)."""
        if reference == "WORLD":
            return motion_world
        lin = motion_world[0:3, :] - ca.mtimes(skew(p_f), motion_world[3:6, :])
        ang = motion_world[3:6, :]
        if reference == "LOCAL_WORLD_ALIGNED":
            return ca.vertcat(lin, ang)
        return ca.vertcat(ca.mtimes(R_f.T, lin), ca.mtimes(R_f.T, ang))

    def _frame_jacobian_world(self, k: _Kinematics, fid: int) -> ca.SX:
        J = ca.SX.zeros(6, self.nv)
        for j in self._support(self._frames[fid][2]):
            jt = self.joints[j - 1]
            J[:, jt.idx_v:jt.idx_v + jt.nv] = k.subspace[j]
        return J

    def frame_jacobian(self, q: Any, frame: str | int, reference: Any = "LOCAL_WORLD_ALIGNED") -> ca.SX:
        """J (6, nv) with frame velocity = J v in `reference` (Pinocchio's
        computeFrameJacobian / getFrameJacobian)."""
        reference = self._reference(reference)
        out = self._via_function("frame_jacobian", (q,), frame=frame, reference=reference)
        if out is not None:
            return out
        q = self._column(q, self.nq, "q")
        fid = self.frame_id(frame)
        k = self._kinematics(q)
        p, R = self._frame_pose(k, fid)
        return self._express(self._frame_jacobian_world(k, fid), p, R, reference)

    def frame_velocity(self, q: Any, v: Any, frame: str | int, reference: Any = "LOCAL_WORLD_ALIGNED") -> ca.SX:
        """Spatial velocity (6, 1) [m/s; rad/s] of a frame in `reference`."""
        reference = self._reference(reference)
        out = self._via_function("frame_velocity", (q, v), frame=frame, reference=reference)
        if out is not None:
            return out
        q, v = self._column(q, self.nq, "q"), self._column(v, self.nv, "v")
        fid = self.frame_id(frame)
        k = self._kinematics(q, v)
        p, R = self._frame_pose(k, fid)
        return self._express(k.velocity[self._frames[fid][2]], p, R, reference)

    def _drift(self, q: Any, v: Any, frame: str | int, reference: str, classical: bool) -> ca.SX:
        q, v = self._column(q, self.nq, "q"), self._column(v, self.nv, "v")
        fid = self.frame_id(frame)
        k = self._kinematics(q, v, ca.SX.zeros(self.nv, 1), gravity=False)
        p, R = self._frame_pose(k, fid)
        joint = self._frames[fid][2]
        acc = self._express(k.acceleration[joint], p, R, reference)
        if not classical:
            return acc
        return _classical(acc, self._express(k.velocity[joint], p, R, reference))

    def frame_motions(self, q: Any, v: Any, frames: Sequence[str | int],
                      reference: Any = "LOCAL_WORLD_ALIGNED") -> list[FrameMotion]:
        """Placement, Jacobian, velocity and acceleration drifts of several frames from one
        forward pass (SX inputs; the per-frame methods build one pass each, which for tens of
        frames takes seconds): the same expressions as frame_placement, frame_jacobian,
        frame_velocity, frame_acceleration_drift and frame_classical_acceleration_drift."""
        reference = self._reference(reference)
        q, v = self._column(q, self.nq, "q"), self._column(v, self.nv, "v")
        k = self._kinematics(q, v, ca.SX.zeros(self.nv, 1), gravity=False)
        out = []
        for frame in frames:
            fid = self.frame_id(frame)
            joint = self._frames[fid][2]
            p, R = self._frame_pose(k, fid)
            vel = self._express(k.velocity[joint], p, R, reference)
            drift = self._express(k.acceleration[joint], p, R, reference)
            out.append(FrameMotion(p, R, self._express(self._frame_jacobian_world(k, fid), p, R, reference), vel,
                                   drift, _classical(drift, vel)))
        return out

    def frame_acceleration_drift(self, q: Any, v: Any, frame: str | int,
                                 reference: Any = "LOCAL_WORLD_ALIGNED") -> ca.SX:
        """Spatial acceleration (6, 1) of a frame at zero joint acceleration, in
        `reference` (Pinocchio's getFrameAcceleration after forwardKinematics(q,
        v, 0)); equals dJ/dt v for reference LOCAL and WORLD."""
        reference = self._reference(reference)
        out = self._via_function("frame_acceleration_drift", (q, v), frame=frame, reference=reference)
        if out is not None:
            return out
        return self._drift(q, v, frame, reference, classical=False)

    def frame_classical_acceleration_drift(self, q: Any, v: Any, frame: str | int,
                                           reference: Any = "LOCAL_WORLD_ALIGNED") -> ca.SX:
        """Classical acceleration (6, 1) [m/s^2; rad/s^2] of a frame at zero joint
        acceleration: the spatial drift plus [w x v; 0] (Pinocchio's
        getFrameClassicalAcceleration). With reference LOCAL_WORLD_ALIGNED this is
        dJ/dt v for J = frame_jacobian(q, frame, LOCAL_WORLD_ALIGNED): the term a
        whole-body controller adds to J a for the frame origin's acceleration."""
        reference = self._reference(reference)
        out = self._via_function("frame_classical_acceleration_drift", (q, v), frame=frame, reference=reference)
        if out is not None:
            return out
        return self._drift(q, v, frame, reference, classical=True)

    # ----------------------------------------------------------------- dynamics
    def _rnea(self, k: _Kinematics, a: ca.SX | None) -> ca.SX:
        n = len(self.joints) + 1
        forces: list[ca.SX | None] = [None] * n
        for jt in self.joints:
            i = jt.index
            body = k.inertia[i]
            forces[i] = body.apply(k.acceleration[i]) + force_cross(k.velocity[i], body.apply(k.velocity[i]))
        tau = ca.SX.zeros(self.nv, 1)
        for jt in reversed(self.joints):
            i, par = jt.index, jt.parent
            tau[jt.idx_v:jt.idx_v + jt.nv] = ca.mtimes(k.subspace[i].T, forces[i])
            if par > 0:
                forces[par] = forces[par] + forces[i]
        if a is not None and np.any(self.armature):
            tau = tau + ca.SX(self.armature.reshape(-1, 1)) * a
        return tau

    def rnea(self, q: Any, v: Any, a: Any) -> ca.SX:
        """Inverse dynamics tau (nv, 1) [N m or N] = M(q) a + nle(q, v), with
        gravity and armature (Pinocchio's rnea)."""
        out = self._via_function("rnea", (q, v, a))
        if out is not None:
            return out
        q, v, a = self._column(q, self.nq, "q"), self._column(v, self.nv, "v"), self._column(a, self.nv, "a")
        return self._rnea(self._kinematics(q, v, a, gravity=True, inertias=True), a)

    def nle(self, q: Any, v: Any) -> ca.SX:
        """Nonlinear effects (nv, 1): Coriolis, centrifugal and gravity terms
        (Pinocchio's nonLinearEffects)."""
        out = self._via_function("nle", (q, v))
        if out is not None:
            return out
        q, v = self._column(q, self.nq, "q"), self._column(v, self.nv, "v")
        return self._rnea(self._kinematics(q, v, ca.SX.zeros(self.nv, 1), gravity=True, inertias=True), None)

    def generalized_gravity(self, q: Any) -> ca.SX:
        """Gravity torques g(q) (nv, 1) (Pinocchio's computeGeneralizedGravity)."""
        out = self._via_function("generalized_gravity", (q,))
        if out is not None:
            return out
        q = self._column(q, self.nq, "q")
        zero = ca.SX.zeros(self.nv, 1)
        return self._rnea(self._kinematics(q, zero, zero, gravity=True, inertias=True), None)

    def _composite(self, k: _Kinematics) -> tuple[ca.SX, ca.SX]:
        """Mass matrix M (nv, nv) without armature and the world-frame momentum
        matrix A_o (6, nv) (momentum about the world origin = A_o v)."""
        composite: list[InertiaAboutOrigin | None] = list(k.inertia)
        for jt in reversed(self.joints):
            if jt.parent > 0:
                composite[jt.parent] = composite[jt.parent] + composite[jt.index]
        M = ca.SX.zeros(self.nv, self.nv)
        A = ca.SX.zeros(6, self.nv)
        for jt in self.joints:
            i = jt.index
            F = composite[i].apply(k.subspace[i])  # (6, nv_i)
            cols = slice(jt.idx_v, jt.idx_v + jt.nv)
            A[:, cols] = F
            for j in self._support(i):
                jj = self.joints[j - 1]
                rows = slice(jj.idx_v, jj.idx_v + jj.nv)
                block = ca.mtimes(k.subspace[j].T, F)
                if j != i:
                    M[rows, cols] = block
                    M[cols, rows] = block.T
                    continue
                for r in range(jt.nv):  # diagonal block: one triangle, mirrored (exactly symmetric)
                    for c in range(r, jt.nv):
                        M[jt.idx_v + r, jt.idx_v + c] = block[r, c]
                        M[jt.idx_v + c, jt.idx_v + r] = block[r, c]
        return M, A

    def crba(self, q: Any) -> ca.SX:
        """Joint-space mass matrix M(q) (nv, nv), symmetric, armature on the
        diagonal (Pinocchio's crba, both triangles filled)."""
        out = self._via_function("crba", (q,))
        if out is not None:
            return out
        q = self._column(q, self.nq, "q")
        M, _ = self._composite(self._kinematics(q, inertias=True))
        return self._add_armature(M)

    def _add_armature(self, M: ca.SX) -> ca.SX:
        if np.any(self.armature):
            M = M + ca.SX(np.diag(self.armature))
        return M

    def mass_matrix_solve(self, M: ca.SX, rhs: Any) -> ca.SX:
        """X = M^{-1} rhs for a mass matrix M (nv, nv) of this model and rhs (nv, k),
        by a sparse LDL^T factorisation that follows the kinematic tree (no fill-in,
        no square roots: Featherstone's LTDL)."""
        if not isinstance(M, ca.SX) or M.shape != (self.nv, self.nv):
            raise ValueError(f"M must be an SX of shape ({self.nv}, {self.nv})")
        rhs = rhs if isinstance(rhs, ca.SX) else ca.SX(ca.DM(np.asarray(rhs, dtype=float)))
        if rhs.shape[0] != self.nv:
            raise ValueError(f"rhs must have {self.nv} rows, got {rhs.shape}")
        lam = self._dof_parent
        nv = self.nv
        H: dict[tuple[int, int], ca.SX] = {}
        for kk in range(nv):
            H[kk, kk] = M[kk, kk]
            i = lam[kk]
            while i != -1:
                H[kk, i] = M[kk, i]
                i = lam[i]
        for kk in range(nv - 1, -1, -1):
            i = lam[kk]
            while i != -1:
                ratio = H[kk, i] / H[kk, kk]
                j = i
                while j != -1:
                    H[i, j] = H[i, j] - ratio * H[kk, j]
                    j = lam[j]
                H[kk, i] = ratio
                i = lam[i]
        cols = []
        for c in range(rhs.shape[1]):
            x = [rhs[r, c] for r in range(nv)]
            for r in range(nv - 1, -1, -1):  # L^T x = b
                j = lam[r]
                while j != -1:
                    x[j] = x[j] - H[r, j] * x[r]
                    j = lam[j]
            x = [x[r] / H[r, r] for r in range(nv)]  # D
            for r in range(nv):  # L x = y
                j = lam[r]
                while j != -1:
                    x[r] = x[r] - H[r, j] * x[j]
                    j = lam[j]
            cols.append(ca.vertcat(*x))
        return ca.horzcat(*cols)

    def aba(self, q: Any, v: Any, tau: Any) -> ca.SX:
        """Forward dynamics a (nv, 1) = M(q)^{-1} (tau - nle(q, v)), the result of
        Pinocchio's aba (computed by CRBA + tree-sparse LDL^T, not the
        articulated-body recursion)."""
        out = self._via_function("aba", (q, v, tau))
        if out is not None:
            return out
        q, v, tau = self._column(q, self.nq, "q"), self._column(v, self.nv, "v"), self._column(tau, self.nv, "tau")
        k = self._kinematics(q, v, ca.SX.zeros(self.nv, 1), gravity=True, inertias=True)
        M, _ = self._composite(k)
        return self.mass_matrix_solve(self._add_armature(M), tau - self._rnea(k, None))

    # -------------------------------------------------------------- derivatives
    def _rnea_partials_function(self) -> ca.Function:
        """(q, v, a) -> (d tau/d q, d tau/d v) by SX differentiation of rnea."""
        key = ("_rnea_partials", None, None)
        if key not in self._function_cache:
            q, v, a = ca.SX.sym("q", self.nq), ca.SX.sym("v", self.nv), ca.SX.sym("a", self.nv)
            tau = self.rnea(q, v, a)
            self._function_cache[key] = ca.Function("rnea_partials", [q, v, a],
                                                    [ca.jacobian(tau, q), ca.jacobian(tau, v)], {"cse": True})
        return self._function_cache[key]

    def rnea_derivatives(self, q: Any, v: Any, a: Any) -> tuple[ca.SX, ca.SX, ca.SX]:
        """(d tau/d q (nv, nq), d tau/d v (nv, nv), d tau/d a = M (nv, nv)) of rnea.
        Derivatives are with respect to the coordinates q (for a free-flyer: the
        quaternion's components, not the tangent space as in Pinocchio's
        computeRNEADerivatives)."""
        out = self._via_function("rnea_derivatives", (q, v, a))
        if out is not None:
            return tuple(out)
        q, v, a = self._column(q, self.nq, "q"), self._column(v, self.nv, "v"), self._column(a, self.nv, "a")
        dq, dv = self._rnea_partials_function()(q, v, a)
        return dq, dv, self.crba(q)

    def aba_derivatives(self, q: Any, v: Any, tau: Any) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
        """(a, d a/d q (nv, nq), d a/d v (nv, nv), d a/d tau = M^{-1} (nv, nv)) of the
        forward dynamics, by implicit differentiation of M a + nle = tau:
        d a/d x = -M^{-1} d rnea/d x at (q, v, a) (as Pinocchio's
        computeABADerivatives, but d/dq in coordinates: see rnea_derivatives).
        Several times smaller a graph than differentiating aba directly."""
        out = self._via_function("aba_derivatives", (q, v, tau))
        if out is not None:
            return tuple(out)
        q, v, tau = self._column(q, self.nq, "q"), self._column(v, self.nv, "v"), self._column(tau, self.nv, "tau")
        k = self._kinematics(q, v, ca.SX.zeros(self.nv, 1), gravity=True, inertias=True)
        M, _ = self._composite(k)
        M = self._add_armature(M)
        a = self.mass_matrix_solve(M, tau - self._rnea(k, None))
        dq, dv = self._rnea_partials_function()(q, v, a)
        rhs = ca.horzcat(dq, dv, ca.SX.eye(self.nv))
        sol = self.mass_matrix_solve(M, rhs)
        nq, nv = self.nq, self.nv
        return a, -sol[:, 0:nq], -sol[:, nq:nq + nv], sol[:, nq + nv:]

    # --------------------------------------------------------------- centroidal
    def _com_from(self, k: _Kinematics) -> ca.SX:
        if self.total_mass <= 0.0:
            raise ValueError("the model has zero total mass: its centre of mass is undefined")
        first = ca.SX.zeros(3, 1)
        for jt in self.joints:
            first = first + k.inertia[jt.index].first_moment
        return first / self.total_mass

    def com(self, q: Any) -> ca.SX:
        """Centre of mass (3, 1) [m] in the world frame (Pinocchio's centerOfMass)."""
        out = self._via_function("com", (q,))
        if out is not None:
            return out
        q = self._column(q, self.nq, "q")
        return self._com_from(self._kinematics(q, inertias=True))

    def centroidal_momentum_matrix(self, q: Any) -> ca.SX:
        """A_G (6, nv) with h_G = A_G v: rows [linear momentum; angular momentum
        about the CoM], world axes (Pinocchio's computeCentroidalMap / ccrba Ag)."""
        out = self._via_function("centroidal_momentum_matrix", (q,))
        if out is not None:
            return out
        q = self._column(q, self.nq, "q")
        k = self._kinematics(q, inertias=True)
        _, A = self._composite(k)
        c = self._com_from(k)
        return ca.vertcat(A[0:3, :], A[3:6, :] - ca.mtimes(skew(c), A[0:3, :]))

    def centroidal_momentum(self, q: Any, v: Any) -> ca.SX:
        """h_G (6, 1) = [m v_G (N s); k_G (N m s)] about the CoM, world axes
        (Pinocchio's computeCentroidalMomentum, data.hg)."""
        out = self._via_function("centroidal_momentum", (q, v))
        if out is not None:
            return out
        v_col = self._column(v, self.nv, "v")
        return ca.mtimes(self.centroidal_momentum_matrix(q), v_col)

    # ------------------------------------------------------ configuration space
    def integrate(self, q: Any, v: Any, dt: Any = 1.0) -> ca.SX:
        """q (+) v dt on the configuration manifold (pinocchio.integrate(q, v dt)):
        the free-flyer block by the SE(3) exponential of the local twist, every
        other supported joint by q + v dt. dt in s (scalar)."""
        out = self._via_function("integrate", (q, v, dt))
        if out is not None:
            return out
        q, v = self._column(q, self.nq, "q"), self._column(v, self.nv, "v")
        dt = self._column(dt, 1, "dt")
        parts = []
        for jt in self.joints:
            parts.append(jt.integrate(q[jt.idx_q:jt.idx_q + jt.nq], v[jt.idx_v:jt.idx_v + jt.nv] * dt))
        return ca.vertcat(*parts) if parts else ca.SX.zeros(0, 1)

    def difference(self, q0: Any, q1: Any) -> ca.SX:
        """The velocity-space increment d (nv, 1) with integrate(q0, d, 1) = q1
        (pinocchio.difference(q0, q1)): the free-flyer block is the SE(3)
        logarithm of M(q0)^-1 M(q1) as a local twist (rotation the short way),
        every other supported joint q1 - q0."""
        out = self._via_function("difference", (q0, q1))
        if out is not None:
            return out
        q0, q1 = self._column(q0, self.nq, "q0"), self._column(q1, self.nq, "q1")
        parts = [jt.difference(q0[jt.idx_q:jt.idx_q + jt.nq], q1[jt.idx_q:jt.idx_q + jt.nq]) for jt in self.joints]
        return ca.vertcat(*parts) if parts else ca.SX.zeros(0, 1)

    # ---------------------------------------------------------------- functions
    def function(self, name: str, frame: str | int | None = None, reference: Any = "LOCAL_WORLD_ALIGNED",
                 frame_type: Any = None) -> ca.Function:
        """A casadi.Function (SX, cse) for one method, cached. Inputs are named
        q, v, a, tau, dt (dt (1, 1)) as the method's arguments; frame methods need
        `frame` (and take `reference` where the method does)."""
        if name not in _FUNCTIONS:
            raise ValueError(f"unknown function '{name}'; known: {', '.join(_FUNCTIONS)}")
        method, inputs, outputs, needs_frame = _FUNCTIONS[name]
        kw: dict[str, Any] = {}
        label = name
        if needs_frame:
            if frame is None:
                raise ValueError(f"function '{name}' needs a frame")
            fid = self.frame_id(frame, frame_type)
            kw["frame"] = fid
            label += f"_{_c_identifier(self._frames[fid][0])}"
            if name != "frame_placement":
                kw["reference"] = self._reference(reference)
                label += f"_{kw['reference'].lower()}"
        key = (name, kw.get("frame"), kw.get("reference"))
        if key in self._function_cache:
            return self._function_cache[key]
        sizes = {"q": self.nq, "q0": self.nq, "q1": self.nq, "v": self.nv, "a": self.nv, "tau": self.nv, "dt": 1}
        symbols = [ca.SX.sym(n, sizes[n]) for n in inputs]
        result = getattr(self, method)(*symbols, **kw)
        result = list(result) if isinstance(result, tuple) else [result]
        f = ca.Function(label, symbols, result, list(inputs), list(outputs), {"cse": True})
        self._function_cache[key] = f
        return f


def _classical(acc: ca.SX, vel: ca.SX) -> ca.SX:
    """Classical acceleration [a + w x v; alpha] of a spatial one (6, 1) and the velocity (6, 1)
    in the same reference."""
    return ca.vertcat(acc[0:3] + cross(vel[3:6], vel[0:3]), acc[3:6])


def _compose_constant(R1: np.ndarray, p1: np.ndarray, R2: ca.SX, p2: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(R1, p1) * (R2, p2) for a constant placement (R1, p1); skips an identity R1."""
    p1c = ca.SX(p1.reshape(3, 1))
    if np.array_equal(R1, np.eye(3)):
        return R2, p1c + p2
    R1c = ca.SX(R1)
    return ca.mtimes(R1c, R2), p1c + ca.mtimes(R1c, p2)


def _compose_constant_right(R1: ca.SX, p1: ca.SX, R2: np.ndarray, p2: np.ndarray) -> tuple[ca.SX, ca.SX]:
    """(R1, p1) * (R2, p2) for a constant placement (R2, p2)."""
    R = R1 if np.array_equal(R2, np.eye(3)) else ca.mtimes(R1, ca.SX(R2))
    return R, p1 + ca.mtimes(R1, ca.SX(p2.reshape(3, 1)))


def _c_identifier(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in text)
