"""`WbcConfiguration`: the Pinocchio model + data at the current (q, v), with the
quantities the whole-body QP needs, computed once per tick into preallocated buffers.

After `update(q, v)`:
- `M` (nv, nv) mass matrix (symmetric), `h` (nv,) bias forces, N / N m: Coriolis + gravity
  (Pinocchio's nle) + the model's joint viscous damping `model.damping * v` (the MJCF's
  joint damping, which the plant applies too; without it the light wrist joints lag).
- For each point frame (feet, tool point): `J_point[name]` (3, nv) LOCAL_WORLD_ALIGNED linear
  Jacobian (world velocity of the frame origin), `Jdot_v_point[name]` (3,) its classical
  acceleration at zero joint acceleration (J̇ v), m/s^2. These are views into the stacks
  `J_points` (3 P, nv) and `Jdot_v_points` (3 P,), rows in `point_frames` order (the QP's
  force variables follow the same order, so J_points^T maps all of them at once).
- For the base frame: `J_base` (6, nv) (linear; angular) world aligned, `Jdot_v_base` (6,),
  `base_vel_world` (6,), `base_pos_world` (3,), `R_base` (3, 3) world <- base.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class WbcConfiguration:
    """Model + data with the per-tick terms of the QP (see module docstring)."""

    def __init__(self, model: pin.Model, base_frame: str, point_frames: list[str]) -> None:
        self.model = model
        self.data = model.createData()
        self.nq, self.nv = model.nq, model.nv
        self.base_frame_id = self._frame_id(base_frame)
        self.point_frame_ids = {name: self._frame_id(name) for name in point_frames}
        self.M = np.zeros((self.nv, self.nv))
        self._lower = np.tril_indices(self.nv, -1)
        self.h = np.zeros(self.nv)
        self.point_frames = list(point_frames)
        self.J_points = np.zeros((3 * len(point_frames), self.nv))
        self.Jdot_v_points = np.zeros(3 * len(point_frames))
        self.J_point = {name: self.J_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}
        self.Jdot_v_point = {name: self.Jdot_v_points[3 * i:3 * i + 3] for i, name in enumerate(point_frames)}
        self.pos_point_world = {name: np.zeros(3) for name in point_frames}
        self.vel_point_world = {name: np.zeros(3) for name in point_frames}
        self.J_base = np.zeros((6, self.nv))
        self.Jdot_v_base = np.zeros(6)
        self.base_vel_world = np.zeros(6)
        self.base_pos_world = np.zeros(3)
        self.R_base = np.eye(3)
        self.q = np.zeros(self.nq)
        self.damping = np.asarray(model.damping, dtype=float).copy()
        self.v = np.zeros(self.nv)

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise ValueError(f"the model {self.model.name!r} has no frame {name!r}")
        return self.model.getFrameId(name)

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Run Pinocchio at (q, v) and fill every buffer (q: (nq,), v: (nv,), Pinocchio convention)."""
        m, d = self.model, self.data
        self.q[:] = q
        self.v[:] = v
        pin.computeAllTerms(m, d, self.q, self.v)  # M (upper), nle, J, and data.a at zero acceleration
        pin.updateFramePlacements(m, d)
        self.M[:] = d.M                              # upper triangle filled by crba
        self.M[self._lower] = self.M.T[self._lower]  # mirror it (np.triu + .T costs ~13 us)
        self.h[:] = d.nle + self.damping * self.v
        for name, fid in self.point_frame_ids.items():
            self.J_point[name][:] = pin.getFrameJacobian(m, d, fid, _LWA)[0:3]
            self.Jdot_v_point[name][:] = pin.getFrameClassicalAcceleration(m, d, fid, _LWA).linear
            self.pos_point_world[name][:] = d.oMf[fid].translation
            self.vel_point_world[name][:] = pin.getFrameVelocity(m, d, fid, _LWA).linear
        fid = self.base_frame_id
        self.J_base[:] = pin.getFrameJacobian(m, d, fid, _LWA)
        acc = pin.getFrameClassicalAcceleration(m, d, fid, _LWA)
        self.Jdot_v_base[0:3] = acc.linear
        self.Jdot_v_base[3:6] = acc.angular
        vel = pin.getFrameVelocity(m, d, fid, _LWA)
        self.base_vel_world[0:3] = vel.linear
        self.base_vel_world[3:6] = vel.angular
        self.base_pos_world[:] = d.oMf[fid].translation
        self.R_base[:] = d.oMf[fid].rotation
