"""What the ground does to each foot in MuJoCo: contact force, touching or not, slip speed.

`FootContacts(model, feet)` for the foot bodies named `feet`; `measure(data)` after a step
(the contact list of that step) returns `FootContactReading`: the ground's force on each foot
(world, N, summed over its contacts), whether it has a contact with a force row, and the
tangential (x, y) speed of the foot's material point at the contact (m/s: the slip; 0 where
the foot does not touch). A foot sphere that rolls on the ground has no slip; its centre
moves, which is why the speed is taken at the contact point.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

_BODY = int(mujoco.mjtObj.mjOBJ_BODY)


@dataclass(frozen=True)
class FootContactReading:
    """force (n, 3) N world, contact (n,) bool, slip_m_s (n,) m/s."""

    force: np.ndarray
    contact: np.ndarray
    slip_m_s: np.ndarray


class FootContacts:
    """Contact forces and slip of the feet `feet` (body names, in this order)."""

    def __init__(self, model: mujoco.MjModel, feet: tuple[str, ...] | list[str]) -> None:
        self.model = model
        self.feet = tuple(feet)
        self.bodies = np.array([model.body(name).id for name in self.feet])
        self.foot_of_geom = np.full(model.ngeom, -1)
        for i, b in enumerate(self.bodies):
            self.foot_of_geom[model.geom_bodyid == b] = i
        self._f6 = np.zeros(6)
        self._v6 = np.zeros(6)

    def measure(self, data: mujoco.MjData, with_slip: bool = True) -> FootContactReading:
        """The feet's contact forces, contact flags and (with_slip) slip speeds now."""
        n = len(self.feet)
        force, contact, slip = np.zeros((n, 3)), np.zeros(n, dtype=bool), np.zeros(n)
        if not data.ncon:
            return FootContactReading(force, contact, slip)
        con = data.contact
        geom = con.geom
        f1, f2 = self.foot_of_geom[geom[:, 0]], self.foot_of_geom[geom[:, 1]]
        feet = np.maximum(f1, f2)
        idx = np.flatnonzero((feet >= 0) & (con.efc_address >= 0))
        if not idx.size:
            return FootContactReading(force, contact, slip)
        local = np.empty((idx.size, 3))
        for row, i in enumerate(idx):
            mujoco.mj_contactForce(self.model, data, int(i), self._f6)
            local[row] = self._f6[:3]
        # world force = sum_k f_k axis_k (the contact frame's rows); the normal points from geom 1
        # to geom 2, so the force on a foot that is geom 1 is the opposite
        world = np.einsum("ki,kij->kj", local, con.frame[idx].reshape(-1, 3, 3))
        world[f2[idx] < 0] *= -1.0
        np.add.at(force, feet[idx], world)
        contact[feet[idx]] = True
        if with_slip:
            for row, i in enumerate(idx):
                foot = int(feet[i])
                body = int(self.bodies[foot])
                mujoco.mj_objectVelocity(self.model, data, _BODY, body, self._v6, 0)   # (angular, linear), world
                r = con.pos[i] - data.xpos[body]
                v_point = self._v6[3:6] + np.cross(self._v6[0:3], r)
                slip[foot] = max(slip[foot], float(np.hypot(v_point[0], v_point[1])))
        return FootContactReading(force, contact, slip)
