"""`WbcConfiguration`: the model's terms at the current (q, v) that the whole-body QP is built
from, as CasADi expressions (`model_terms`) and as numbers in preallocated buffers.

The terms (SX, one forward pass of the model's CasADi transcription, `CasadiRobot`):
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
- `J_world` (6, nv): the world Jacobian of all joints (Pinocchio's `data.J`, WORLD: column k
  is dof k's motion of the body point at the world origin).
- For every joint j (row 0: the universe, zero): `joint_velocity_world[j]` (6,) the spatial
  velocity [v_o; w] of its body and `joint_drift_world[j]` (6,) its spatial acceleration at
  zero joint acceleration [a_o; alpha], both in world axes about the world origin
  (Pinocchio's WORLD convention), m/s, rad/s, m/s^2, rad/s^2. With `J_world` they give any
  body-fixed point's velocity and acceleration without a call per point:
  `joint_point_acc_offset[j]` (3,) and `joint_point_acc_gain[j]` (3, 3) are the affine map
  a_p = offset + gain p of the classical acceleration (zero joint acceleration) of the body
  point at world position p: offset = a_o + w x v_o, gain = [alpha]x + w w^T - |w|^2 I.

`WbcConfiguration` holds these as numpy buffers, `q` and `v` (the inputs they were computed
at) and Pinocchio's `data` with the joint placements (`data.oMi`, what the self-collision
distances read). `update(q, v)` fills all of them: one call of the terms compiled to C
(robot_stack.codegen, cached on disk; compiled at the first update) and Pinocchio's
forwardKinematics for the placements. The controller does not call it: its one generated
QP function (robot_stack.wbc.qp_data) writes the same buffers (`outputs()`), and
`update_placements()` then refreshes `data`. The numbers are Pinocchio's to rounding
(tests/wbc compare them). With `CodegenOptions(codegen=False)` CasADi's virtual machine
evaluates the functions.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack import codegen
from robot_stack.wbc.bound_function import BoundFunction


@dataclass(frozen=True)
class ModelTerms:
    """The terms as SX expressions of the symbols `q` (nq,), `v` (nv,) (module docstring), and
    `outputs`: (name, expression, buffer shape) with the expression laid out so that its
    column-major entries fill a row-major buffer of that shape."""

    q: ca.SX
    v: ca.SX
    M: ca.SX
    h: ca.SX
    J_points: ca.SX          # (3 P, nv)
    Jdot_v_points: ca.SX     # (3 P, 1)
    pos_points: ca.SX
    vel_points: ca.SX
    J_base: ca.SX            # (6, nv)
    Jdot_v_base: ca.SX
    base_vel_world: ca.SX
    base_pos_world: ca.SX
    R_base: ca.SX            # (3, 3)
    J_world: ca.SX           # (6, nv)
    joint_point_acc_offsets: tuple[ca.SX, ...]   # per joint (3, 1) (index 0: the universe)
    joint_point_acc_gains: tuple[ca.SX, ...]     # per joint (3, 3)
    point_frames: tuple[str, ...]
    outputs: tuple[tuple[str, ca.SX, tuple[int, ...]], ...]

    def point_rows(self, frame: str) -> slice:
        """The 3 rows of point frame `frame` in J_points, Jdot_v_points, pos_points, vel_points."""
        i = self.point_frames.index(frame)
        return slice(3 * i, 3 * i + 3)

    def function(self) -> ca.Function:
        """(q, v) -> every output, in `outputs` order."""
        return ca.Function("wbc_model_terms", [self.q, self.v], [e for _, e, _ in self.outputs], ["q", "v"],
                           [n for n, _, _ in self.outputs], {"cse": True})


# (model fingerprint, base frame, point frames) -> terms (building them takes ~0.3 s)
_TERMS: dict[tuple[str, str, tuple[str, ...]], ModelTerms] = {}


def model_fingerprint(model: pin.Model) -> str:
    """sha256 of the model's serialised content."""
    return hashlib.sha256(model.saveToString().encode()).hexdigest()


def term_shapes(nv: int, njoints: int, n_points: int) -> tuple[tuple[str, tuple[int, ...]], ...]:
    """(name, buffer shape) of every term, in `ModelTerms.outputs` order, for a model of nv
    velocities and njoints joints (the universe included) and n_points point frames."""
    n_p = 3 * n_points
    return (("M", (nv, nv)), ("h", (nv,)), ("J_points", (n_p, nv)), ("Jdot_v_points", (n_p,)),
            ("pos_points", (n_p,)), ("vel_points", (n_p,)), ("J_base", (6, nv)), ("Jdot_v_base", (6,)),
            ("base_vel_world", (6,)), ("base_pos_world", (3,)), ("R_base", (3, 3)), ("J_world", (6, nv)),
            ("joint_velocity_world", (njoints, 6)), ("joint_drift_world", (njoints, 6)),
            ("joint_point_acc_offset", (njoints, 3)), ("joint_point_acc_gain", (njoints, 3, 3)))


def model_terms(model: pin.Model, base_frame: str, point_frames: list[str]) -> ModelTerms:
    """The terms of `model` for the base frame and point frames (in that order), from one
    forward pass of its CasADi transcription. Cached per model content and frames."""
    from robot_stack.models.casadi_robot import CasadiRobot
    from robot_stack.models.casadi_spatial import skew

    key = (model_fingerprint(model), base_frame, tuple(point_frames))
    terms = _TERMS.get(key)
    if terms is not None:
        return terms
    robot = CasadiRobot(model)
    nv, nj = model.nv, model.njoints
    q, v = ca.SX.sym("q", model.nq), ca.SX.sym("v", nv)
    *points, base = robot.frame_motions(q, v, [*point_frames, base_frame])
    J = ca.vertcat(*[f.jacobian[0:3, :] for f in points])
    Jdv = ca.vertcat(*[f.classical_drift[0:3] for f in points])
    pos = ca.vertcat(*[f.translation for f in points])
    vel = ca.vertcat(*[f.velocity[0:3] for f in points])
    joint_frames = [model.getFrameId(model.names[j], pin.FrameType.JOINT) for j in range(1, nj)]
    joints = robot.frame_motions(q, v, joint_frames, "WORLD")
    # the world Jacobian: each dof's column is its motion subspace, in the Jacobian of any
    # frame on its body or below (the frame of the dof's own joint has it)
    J_world = ca.SX.zeros(6, nv)
    for j in range(1, nj):
        cols = slice(model.joints[j].idx_v, model.joints[j].idx_v + model.joints[j].nv)
        J_world[:, cols] = joints[j - 1].jacobian[:, cols]
    joint_vel = ca.horzcat(ca.SX.zeros(6, 1), *[f.velocity for f in joints])      # column 0: the universe
    joint_drift = ca.horzcat(ca.SX.zeros(6, 1), *[f.drift for f in joints])
    offsets, gains = [ca.SX.zeros(3, 1)], [ca.SX.zeros(3, 3)]
    for f in joints:
        v_o, w, a_o, alpha = f.velocity[0:3], f.velocity[3:6], f.drift[0:3], f.drift[3:6]
        offsets.append(a_o + ca.cross(w, v_o))
        gains.append(skew(alpha) + ca.mtimes(w, w.T) - ca.dot(w, w) * ca.SX.eye(3))
    M = robot.crba(q)
    h = robot.nle(q, v) + ca.SX(np.asarray(model.damping, dtype=float).reshape(-1, 1)) * v
    d = ca.densify
    expressions = (d(M), d(h), d(J.T), d(Jdv), d(pos), d(vel), d(base.jacobian.T), d(base.classical_drift),
                   d(base.velocity), d(base.translation), d(base.rotation.T), d(J_world.T), d(joint_vel),
                   d(joint_drift), d(ca.horzcat(*offsets)), d(ca.horzcat(*[G.T for G in gains])))   # row-major
    outputs = tuple((name, expr, shape) for (name, shape), expr
                    in zip(term_shapes(nv, nj, len(point_frames)), expressions, strict=True))
    terms = ModelTerms(q, v, M, h, J, Jdv, pos, vel, base.jacobian, base.classical_drift, base.velocity,
                       base.translation, base.rotation, J_world, tuple(offsets), tuple(gains), tuple(point_frames),
                       outputs)
    _TERMS[key] = terms
    return terms


class WbcConfiguration:
    """Model + data with the per-tick terms of the QP (see module docstring)."""

    def __init__(self, model: pin.Model, base_frame: str, point_frames: list[str],
                 codegen_options: codegen.CodegenOptions | None = None) -> None:
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        for name in [base_frame, *point_frames]:
            self._check_frame(name)
        self.base_frame = base_frame
        self.point_frames = list(point_frames)
        self.codegen_options = codegen_options if codegen_options is not None else codegen.CodegenOptions()
        self._terms: ModelTerms | None = None
        self.q = np.zeros(self.nq)
        self.v = np.zeros(self.nv)
        shapes = term_shapes(self.nv, model.njoints, len(self.point_frames))
        self.buffers = {name: np.zeros(shape) for name, shape in shapes}
        b = self.buffers
        (self.M, self.h, self.J_points, self.Jdot_v_points, self.pos_points, self.vel_points, self.J_base,
         self.Jdot_v_base, self.base_vel_world, self.base_pos_world, self.R_base, self.J_world,
         self.joint_velocity_world, self.joint_drift_world, self.joint_point_acc_offset,
         self.joint_point_acc_gain) = [b[name] for name, _ in shapes]
        P = self.point_frames
        self.J_point = {name: self.J_points[3 * i:3 * i + 3] for i, name in enumerate(P)}
        self.Jdot_v_point = {name: self.Jdot_v_points[3 * i:3 * i + 3] for i, name in enumerate(P)}
        self.pos_point_world = {name: self.pos_points[3 * i:3 * i + 3] for i, name in enumerate(P)}
        self.vel_point_world = {name: self.vel_points[3 * i:3 * i + 3] for i, name in enumerate(P)}
        self._function: BoundFunction | None = None

    @property
    def terms(self) -> ModelTerms:
        """The terms as SX expressions, built on first use (~0.3 s; a controller whose compiled
        QP function is found by its key never builds them)."""
        if self._terms is None:
            self._terms = model_terms(self.model, self.base_frame, self.point_frames)
        return self._terms

    def _check_frame(self, name: str) -> None:
        if not self.model.existFrame(name):
            raise ValueError(f"the model {self.model.name!r} has no frame {name!r}")

    def outputs(self) -> list[tuple[str, ca.SX, np.ndarray]]:
        """(name, SX expression of (terms.q, terms.v), buffer) for each term: what a larger
        generated function includes to fill these buffers."""
        return [(name, expr, self.buffers[name]) for name, expr, _ in self.terms.outputs]

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Fill every buffer and the placements at (q: (nq,), v: (nv,), Pinocchio convention)."""
        self.q[:] = q
        self.v[:] = v
        if self._function is None:
            fn = codegen.load_function(self.terms.function(), self.codegen_options)
            self._function = BoundFunction(fn, [self.q, self.v], [b for _, _, b in self.outputs()])
        self._function()
        self.update_placements()

    def update_placements(self) -> None:
        """data.oMi (joint placements) at the current `q` (Pinocchio's forwardKinematics)."""
        pin.forwardKinematics(self.model, self.data, self.q)
