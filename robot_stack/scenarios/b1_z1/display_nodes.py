"""The B1 + Z1 manipulation nodes with display frames for the recording's 3D scene.

Each class is its nodes.py node with a `display(t)` (robot_stack.runtime.node_runner): the
runner asks for a frame at the recording's display rate (the MPC at every tick) after the
tick's outputs are published, and ships it with the node's telemetry batches; the recorder's
`ManipulationScene` (scene_recording.py) turns the frames into entities. `display` only
reads the node's state: the closed loop is the same as with nodes.py's classes.

Frame fields (SI units, world frame):

- plant: `qpos` (MuJoCo's qpos of the whole scene at t), `foot_pos` (4, 3), `foot_force`
  (4, 3) N the ground's contact force on each foot (FR, FL, RR, RL), `foot_contact` (4,)
  1 = touching, `ee_pos` (3,) the tool point, `ee_force` (3,) N the grasp constraint's force
  on the object (zero without a grasp), `object_q` the true object position.
- estimator: `q` (26,) the Pinocchio state the controllers were given.
- mpc: `plan_x` (N+1, nx) knots from `plan_t0` every `plan_dt` s, `n_object_q`, `k`, `e_pred`
  and `y` (the error model's prediction and the measured error at this tick), `e_std` the
  prediction's standard deviation under the adapter's covariance of K.
- wbc: `base_pos`, `ee_pos` (3,) the task targets of the tick's WholeBodyPlan, `foot_force`
  (4, 3) N the plan's contact forces.
"""

from __future__ import annotations

import mujoco
import numpy as np

from sim_bridge.foot_contacts import FootContacts

from robot_stack.scenarios.b1_z1.nodes import (
    ManipulationEstimatorNode,
    ManipulationMpcNode,
    ManipulationPlantNode,
    ManipulationWbcNode,
)

FEET = ("FR_foot", "FL_foot", "RR_foot", "RL_foot")
SCENE = "robot_stack.scenarios.b1_z1.scene_recording:ManipulationScene"
_EQUALITY = int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)   # a plain int: comparing an array with the enum is slow


class DisplayedPlantNode(ManipulationPlantNode):
    """ManipulationPlantNode with the scene's truth as display frames (see the module docstring)."""

    RECORDING_SCENE = SCENE

    def __init__(self, params, rng, rate_hz) -> None:
        super().__init__(params, rng, rate_hz)
        m = self.plant.model
        self._feet = FootContacts(m, FEET)
        self._foot_bodies = self._feet.bodies
        site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "tool_point")
        self._tool_site = site if site >= 0 else None
        self._grasp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "grasp")

    def display(self, t: float) -> dict[str, np.ndarray]:
        """The truth at t (the physics has not yet stepped past this tick: see after_publish).
        MuJoCo's contact and constraint arrays are read whole (a Python object per contact
        would cost tens of microseconds each on the plant's thread)."""
        gt = self._truth
        if not gt:
            return {}
        d = self.plant.data
        feet = self._feet.measure(d, with_slip=False)
        force, contact = feet.force, feet.contact.astype(float)
        ee_pos = d.site_xpos[self._tool_site] if self._tool_site is not None else np.full(3, np.nan)
        ee_force = np.zeros(3)
        if self._grasp >= 0 and d.nefc:
            rows = np.flatnonzero((d.efc_id == self._grasp) & (d.efc_type == _EQUALITY))
            if rows.size >= 3:
                ee_force = -d.efc_force[rows[:3]]   # the constraint's force on its first site (tool) is +efc
        return {"qpos": gt["qpos_mj"], "foot_pos": d.xpos[self._foot_bodies], "foot_force": force,
                "foot_contact": contact, "ee_pos": ee_pos, "ee_force": ee_force,
                "object_q": gt.get("object_q", np.zeros(0))}


class DisplayedEstimatorNode(ManipulationEstimatorNode):
    """ManipulationEstimatorNode with the state it published as display frames."""

    def step(self, t, inputs):
        out = super().step(t, inputs)
        if out:
            self._shown = out["estimate"]["q"]
        return out

    def display(self, t: float) -> dict[str, np.ndarray]:
        q = getattr(self, "_shown", None)
        return {} if q is None else {"q": q}


class DisplayedMpcNode(ManipulationMpcNode):
    """ManipulationMpcNode with each tick's plan and the error model's prediction as display frames."""

    DISPLAY_EVERY_TICK = True

    def step(self, t, inputs):
        out = super().step(t, inputs)
        self._shown = out.get("plan")
        return out

    def display(self, t: float) -> dict[str, np.ndarray]:
        plan = getattr(self, "_shown", None)
        if plan is None:
            return {}
        s = self._s
        std = np.full(1, np.nan)   # no band without an adapter (a controller whose K is fixed)
        if getattr(self, "adapter", None) is not None:
            _, var = self.adapter.predict(np.array([[s[k] for k in self._z_keys]]))
            std = np.sqrt(np.maximum(np.asarray(var, float).reshape(-1)[:1], 0.0))
        return {"plan_x": plan["x"], "plan_t0": plan["t0"], "plan_dt": plan["dt"],
                "n_object_q": np.array([self.obj.n_object_q]), "k": plan["k"], "e_pred": np.array([s["e_pred"]]),
                "y": np.array([s["error_y"]]), "e_std": std}


class DisplayedWbcNode(ManipulationWbcNode):
    """ManipulationWbcNode with its task targets as display frames."""

    def display(self, t: float) -> dict[str, np.ndarray]:
        p = self._wplan
        if p is None:
            return {}
        return {"base_pos": p.base_pos_world, "ee_pos": p.ee_pos_world, "foot_force": p.contact_forces_world}
