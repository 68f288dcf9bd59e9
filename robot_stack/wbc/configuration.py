"""`WbcConfiguration`: the Pinocchio model + data at the current (q, v), with the
quantities the whole-body QP needs, computed once per tick into preallocated buffers.

After `update(q, v)`:
- `M` (nv, nv) mass matrix (symmetric), `h` (nv,) bias forces, N / N m: Coriolis + gravity
  (Pinocchio's nle) + the model's joint viscous damping `model.damping * v` (the MJCF's
  joint damping, which the plant applies too; without it the light wrist joints lag).
- For each point frame (feet, tool point): `J_point[name]` (3, nv) LOCAL_WORLD_ALIGNED linear
  Jacobian (world velocity of the frame origin), `Jdot_v_point[name]` (3,) its classical
  acceleration at zero joint acceleration (J̇ v), m/s^2, `pos_point_world[name]`,
  `vel_point_world[name]` (3,) m, m/s. These are views into the stacks `J_points`
  (3 P, nv), `Jdot_v_points`, `pos_points`, `vel_points` (3 P,), rows in `point_frames` order (the QP's
  force variables follow the same order, so J_points^T maps all of them at once).
- For the base frame: `J_base` (6, nv) (linear; angular) world aligned, `Jdot_v_base` (6,),
  `base_vel_world` (6,), `base_pos_world` (3,), `R_base` (3, 3) world <- base.
- For every joint j (row 0: the universe, zero): `joint_velocity_world[j]` (6,) the spatial
  velocity [v_o; w] of its body and `joint_drift_world[j]` (6,) its spatial acceleration at
  zero joint acceleration [a_o; alpha], both in world axes about the world origin
  (Pinocchio's WORLD convention: the velocity of the body point at the world origin), m/s,
  rad/s, m/s^2, rad/s^2. With `data.J` (6, nv), the world Jacobian (WORLD) of all joints,
  they give any body-fixed point's velocity and acceleration without a call per point:
  `joint_point_acc_offset[j]` (3,) and `joint_point_acc_gain[j]` (3, 3) are the affine map
  a_p = offset + gain p of the classical acceleration (zero joint acceleration) of the body
  point at world position p: offset = a_o + w x v_o, gain = [alpha]x + w w^T - |w|^2 I.
- `data`: Pinocchio's Data after computeAllTerms at (q, v) (joint placements, world-frame
  joint Jacobians, joint velocities and accelerations at zero joint acceleration) and
  updateFramePlacements: what the self-collision rows and the fallback read.

M and h come from Pinocchio. The frame terms come from one CasADi function of (q, v)
(`frame_terms_function`, built on the model's CasADi transcription and compiled once
through robot_stack.codegen, cached on disk): one call instead of some 25 Pinocchio
getters a tick (~10 us against ~130 us of Python calls on this project's machines), the
same numbers to rounding (tests/wbc compare them with Pinocchio's). With
`CodegenOptions(codegen=False)` CasADi's virtual machine evaluates it (~30 us).
"""

from __future__ import annotations

import hashlib

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack import codegen
from robot_stack.models.numeric_function import NumericFunction

# (model fingerprint, base frame, point frames) -> the SX Function (building it takes ~0.3 s)
_FRAME_TERMS: dict[tuple[str, str, tuple[str, ...]], ca.Function] = {}


def frame_terms_function(model: pin.Model, base_frame: str, point_frames: list[str]) -> ca.Function:
    """casadi.Function (q, v) -> (J_points^T (nv, 3P), Jdot_v_points (3P,), pos_points (3P,),
    vel_points (3P,), J_base^T (nv, 6), Jdot_v_base (6,), base_vel_world (6,), base_pos_world (3,),
    R_base^T (3, 3)), world aligned (LOCAL_WORLD_ALIGNED), point frames in the given order, then
    the joints' spatial velocities and accelerations at zero joint acceleration (6, njoints)
    each, WORLD, and their point-acceleration maps (3, njoints), (3, 3 njoints) (column block 0:
    the universe, zero).
    The matrices come transposed so that CasADi's column-major buffers read row-major.
    Cached per model (by its serialised content) and frames."""
    from robot_stack.models.casadi_robot import CasadiRobot
    from robot_stack.models.casadi_spatial import skew

    key = (hashlib.sha256(model.saveToString().encode()).hexdigest(), base_frame, tuple(point_frames))
    fn = _FRAME_TERMS.get(key)
    if fn is not None:
        return fn
    robot = CasadiRobot(model)
    q, v = ca.SX.sym("q", model.nq), ca.SX.sym("v", model.nv)
    *points, base = robot.frame_motions(q, v, [*point_frames, base_frame])
    J = ca.vertcat(*[f.jacobian[0:3, :] for f in points])
    Jdv = ca.vertcat(*[f.classical_drift[0:3] for f in points])
    pos = ca.vertcat(*[f.translation for f in points])
    vel = ca.vertcat(*[f.velocity[0:3] for f in points])
    joint_frames = [model.getFrameId(model.names[j], pin.FrameType.JOINT) for j in range(1, model.njoints)]
    joints = robot.frame_motions(q, v, joint_frames, "WORLD")
    joint_vel = ca.horzcat(ca.SX.zeros(6, 1), *[f.velocity for f in joints])      # column 0: the universe
    joint_drift = ca.horzcat(ca.SX.zeros(6, 1), *[f.drift for f in joints])
    offsets, gains = [ca.SX.zeros(3, 1)], [ca.SX.zeros(3, 3)]
    for f in joints:
        v_o, w, a_o, alpha = f.velocity[0:3], f.velocity[3:6], f.drift[0:3], f.drift[3:6]
        offsets.append(a_o + ca.cross(w, v_o))
        gains.append((skew(alpha) + ca.mtimes(w, w.T) - ca.dot(w, w) * ca.SX.eye(3)).T)   # transposed: row-major
    fn = ca.Function("wbc_frame_terms", [q, v],
                     [J.T, Jdv, pos, vel, base.jacobian.T, base.classical_drift, base.velocity, base.translation,
                      base.rotation.T, joint_vel, joint_drift, ca.horzcat(*offsets), ca.horzcat(*gains)],
                     ["q", "v"], ["J_points_T", "Jdot_v_points", "pos_points", "vel_points", "J_base_T",
                                  "Jdot_v_base", "base_vel", "base_pos", "R_base_T", "joint_velocity",
                                  "joint_drift", "joint_point_acc_offset", "joint_point_acc_gain"], {"cse": True})
    _FRAME_TERMS[key] = fn
    return fn


class WbcConfiguration:
    """Model + data with the per-tick terms of the QP (see module docstring)."""

    def __init__(self, model: pin.Model, base_frame: str, point_frames: list[str],
                 codegen_options: codegen.CodegenOptions | None = None) -> None:
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        for name in [base_frame, *point_frames]:
            self._check_frame(name)
        self.M = np.zeros((self.nv, self.nv))
        self._lower = np.tril(np.ones((self.nv, self.nv), dtype=bool), -1)
        self.h = np.zeros(self.nv)
        self.point_frames = list(point_frames)
        self.q = np.zeros(self.nq)
        self.damping = np.asarray(model.damping, dtype=float).copy()
        self.v = np.zeros(self.nv)
        fn = frame_terms_function(model, base_frame, self.point_frames)
        options = codegen_options if codegen_options is not None else codegen.CodegenOptions()
        self._frame_terms = NumericFunction(codegen.load_function(fn, options), copy=False)
        # The frame terms are views of the function's result buffers (written in place by every
        # call: no copies a tick), shaped as documented (column-major outputs read row-major).
        n_p, n_j = 3 * len(point_frames), model.njoints
        shapes = [(n_p, self.nv), (n_p,), (n_p,), (n_p,), (6, self.nv), (6,), (6,), (3,), (3, 3),
                  (n_j, 6), (n_j, 6), (n_j, 3), (n_j, 3, 3)]
        buffers = self._frame_terms(self.q, self.v)
        (self.J_points, self.Jdot_v_points, self.pos_points, self.vel_points, self.J_base, self.Jdot_v_base,
         self.base_vel_world, self.base_pos_world, self.R_base, self.joint_velocity_world, self.joint_drift_world,
         self.joint_point_acc_offset, self.joint_point_acc_gain) = [b.reshape(sh) for b, sh in zip(buffers, shapes)]
        self.J_point = {name: self.J_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}
        self.Jdot_v_point = {name: self.Jdot_v_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}
        self.pos_point_world = {name: self.pos_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}
        self.vel_point_world = {name: self.vel_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}

    def _check_frame(self, name: str) -> None:
        if not self.model.existFrame(name):
            raise ValueError(f"the model {self.model.name!r} has no frame {name!r}")

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Run Pinocchio at (q, v) and fill every buffer (q: (nq,), v: (nv,), Pinocchio convention)."""
        m, d = self.model, self.data
        self.q[:] = q
        self.v[:] = v
        pin.computeAllTerms(m, d, self.q, self.v)  # M (upper), nle, J, and data.a at zero acceleration
        pin.updateFramePlacements(m, d)
        self.M[:] = d.M                              # upper triangle filled by crba
        np.copyto(self.M, self.M.T, where=self._lower)  # mirror it (~4 us; np.triu + .T ~13 us)
        self.h[:] = d.nle + self.damping * self.v
        self._frame_terms(self.q, self.v)           # refills J_points ... joint_point_acc_gain in place
