"""The B1 + Z1 plant as a runtime node: `sim_bridge.plant.Plant` at its rate, torques held.

Params: `task` (a configs/tasks name of a b1_z1* scene, default "load_sin_w2"), `seed`
(optional: the plant's noise / disturbance seed; default drawn from the node's generator),
`task_overrides` (optional table: `load_task` overrides, e.g. `scene_overrides` for another
arm home posture).
Reads `tau` (19, N m, `plant.input_names` order = the Pinocchio model's joint order); with
no fresh command the torques are zero (the plant's documented fallback: the motors stop).
A tick latches the newest torque, publishes the reading of the physics at its time, then
(`after_publish`) steps the physics with that torque to the next tick; the node may run
below the physics rate (e.g. 400 Hz on a 1 kHz physics: 2 or 3 steps a tick).
Publishes `sensors`: the noisy IMU, encoders and object readings (`object_q`, `object_v`:
the load's CoM position / velocity (3,) or the door's hinge angle / rate (1,); empty
without an object) and, for evaluation and for ground-truth-state controllers, the true
Pinocchio state (q_pin, v_pin), the true object state and the task's disturbance values.
"""

from __future__ import annotations

import numpy as np

from robot_stack.config import Config
from robot_stack.runtime.messages import Message
from robot_stack.schemas.b1_z1 import B1Z1_SENSORS, B1Z1_TAU, N_JOINTS
from sim_bridge.plant import Plant

_NOISY = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")


class B1Z1PlantNode:
    INPUTS = {"tau": B1Z1_TAU}
    OUTPUTS = {"sensors": B1Z1_SENSORS}

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        seed = params.integer("seed", int(rng.integers(2**31)), min=0)
        overrides = params.table("task_overrides", {}).to_dict()
        self.plant = Plant(params.string("task", "load_sin_w2"), seed=seed, **overrides)
        if self.plant.scene not in ("b1_z1", "b1_z1_load", "b1_z1_door"):
            raise ValueError(f"B1Z1PlantNode: task {self.plant.task.name!r} has scene {self.plant.scene!r}, "
                             "not a b1_z1 scene")
        if rate_hz * self.plant.dt > 1.0 + 1e-9:
            raise ValueError(f"the plant node may run at most at the physics rate {1.0 / self.plant.dt} Hz "
                             f"(it steps the physics to each tick's time), got {rate_hz}")
        self.period = 1.0 / rate_hz
        self.tau = np.zeros(N_JOINTS)
        self._truth: dict[str, np.ndarray] = {}

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("tau")
        tau = np.asarray(msg.data["tau"], float) if msg is not None else None
        self.tau = tau if tau is not None and np.isfinite(tau).all() else np.zeros(N_JOINTS)
        self.plant.advance_to(t)
        self.plant.latch(self.tau)
        out = self.plant.outputs()
        s, gt = out["sensors"], out["ground_truth"]
        self._truth = gt
        empty = np.zeros(0)
        fields = {k: s[k] for k in _NOISY}
        fields.update(object_q=s.get("object_q", empty), object_v=s.get("object_v", empty),
                      q_pin=gt["q_pin"], v_pin=gt["v_pin"], object_q_true=gt.get("object_q", empty),
                      object_v_true=gt.get("object_v", empty), disturbance=gt["disturbance"])
        return {"sensors": fields}

    def after_publish(self, t: float) -> None:
        """Step the physics to the next tick (t + one period, with the torque latched at t)
        once this tick's reading is out: the next tick then only reads, and its reading
        leaves right at its start instead of after the physics steps. The same physics
        as stepping at the next tick (same torques over the same steps)."""
        self.plant.advance_to(t + self.period)

    def scalars(self) -> dict[str, float]:
        """True base height [m], object position (load: x, y, z m; door: angle rad) and the first disturbance."""
        gt = self._truth
        obj = gt.get("object_q", np.zeros(3)) if gt else np.zeros(3)
        obj = np.concatenate([obj, np.full(3 - min(obj.size, 3), np.nan)])[:3]
        d = gt.get("disturbance", np.zeros(0)) if gt else np.zeros(0)
        return {"base_z": float(gt["q_pin"][2]) if gt else np.nan, "object_0": float(obj[0]),
                "object_1": float(obj[1]), "object_2": float(obj[2]),
                "disturbance": float(d[0]) if d.size else 0.0}
