"""The B1 + Z1 plant as a runtime node: `sim_bridge.plant.Plant` at its rate, torques held.

Params: `task` (a configs/tasks name of a b1_z1* scene, default "load_sin_w2"), `seed`
(optional: the plant's noise / disturbance seed; default drawn from the node's generator),
`task_overrides` (optional table: `load_task` overrides, e.g. `scene_overrides` for another
arm home posture), and the joint drivers' position hold (below): `hold_after_periods`
(default 2), `command_period_s` (default 1/400 s, the WBC's period), `kp_leg` (default 2500
N m/rad), `kd_leg` (40 N m s/rad), `kp_arm` (300 N m/rad), `kd_arm` (0.5 N m s/rad); each
gain one number for its group or a list, one per joint (legs: 12 in `plant.joint_names`
order FR, FL, RR, RL x hip, thigh, calf; arm: joint1..6, jointGripper).
Reads `tau` (19, N m, `plant.input_names` order = the Pinocchio model's joint order).
A tick latches the newest torque, publishes the reading of the physics at its time, then
(`after_publish`) steps the physics with that torque to the next tick; the node may run
below the physics rate (e.g. 400 Hz on a 1 kHz physics: 2 or 3 steps a tick).

Commands and the hold (the plant stands for the robot's joint drivers). A command is new
when its (seq, stamp) differs from the last one taken; a new one with a NaN / inf torque is
no command (counted: scalar `rejected_commands`). Until a hold begins the last valid torque
stays latched (zero before the first). When no new valid command has come for more than
`hold_after_periods` command periods (tick time minus the tick time of the last new valid
command, or of the node's first tick, > hold_after_periods x command_period_s), the drivers
go to position mode: they hold the joint configuration measured at that tick, q_hold, with
tau = kp (q_hold - q) - kd v per joint, clipped to the model's actuator limits, computed at
every physics step (1 kHz) from the joints' state (a driver's own loop, not the node's
400 Hz). The first new valid command ends the hold. With the default gains the B1 stands
and the arm keeps its posture (tests/sim_bridge/test_plant_hold.py). Scalars
`hold_active` (1 in a hold), `hold_ticks` (ticks spent in holds so far).

Publishes `sensors`: the noisy IMU, encoders and object readings (`object_q`, `object_v`:
the load's CoM position / velocity (3,) or the door's hinge angle / rate (1,); empty
without an object) and, for evaluation and for ground-truth-state controllers, the true
Pinocchio state (q_pin, v_pin), the true object state and the task's disturbance values.
"""

from __future__ import annotations

import math

import numpy as np

from robot_stack.config import Config, ConfigError
from robot_stack.runtime.messages import Message
from robot_stack.schemas.b1_z1 import B1Z1_SENSORS, B1Z1_TAU, N_JOINTS
from sim_bridge.plant import Plant

_NOISY = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")
_LEG_PREFIXES = ("FR", "FL", "RR", "RL")
_TIME_TOLERANCE_S = 1e-9
DEFAULT_GAINS = {"kp_leg": 2500.0, "kd_leg": 40.0, "kp_arm": 300.0, "kd_arm": 0.5}


def _gains(params: Config, key: str, n: int) -> np.ndarray:
    """params[key]: one number >= 0 or n of them (a ConfigError naming the key otherwise)."""
    value = params.get(key, DEFAULT_GAINS[key])
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        out = np.full(n, float(value))
    else:
        out = np.asarray(params.vector(key, length=n), dtype=float)
    if not (np.isfinite(out).all() and (out >= 0).all()):
        raise ConfigError(f"{params.source}: key '{params._key(key)}' must be >= 0 and finite, got {value!r}")
    return out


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
        # the drivers' position hold
        p = self.plant
        names = p.joint_names
        legs = np.array([n[:2] in _LEG_PREFIXES for n in names])
        n_leg, n_arm = int(legs.sum()), int((~legs).sum())
        self.kp, self.kd = np.zeros(len(names)), np.zeros(len(names))
        self.kp[legs], self.kd[legs] = _gains(params, "kp_leg", n_leg), _gains(params, "kd_leg", n_leg)
        self.kp[~legs], self.kd[~legs] = _gains(params, "kp_arm", n_arm), _gains(params, "kd_arm", n_arm)
        self.hold_after_periods = params.integer("hold_after_periods", 2, min=0)
        self.command_period_s = params.positive("command_period_s", 1.0 / 400.0)
        self.hold_after_s = self.hold_after_periods * self.command_period_s
        m = p.model
        limited = m.actuator_ctrllimited[p._actuator_ids].astype(bool)
        ranges = m.actuator_ctrlrange[p._actuator_ids]
        self.tau_min = np.where(limited, ranges[:, 0], -np.inf)
        self.tau_max = np.where(limited, ranges[:, 1], np.inf)
        self._qadr, self._dadr = p._joint_qadr, p._joint_dadr
        self.q_hold: np.ndarray | None = None     # the held configuration while a hold is on
        self.hold_ticks = 0
        self.rejected_commands = 0
        self._last_command: tuple[int, float] | None = None   # (seq, stamp) of the last new command
        self._last_valid_t: float | None = None   # tick time of the last new valid command (or the first tick)
        # the robot's geoms other than its feet: any of them touching the floor is a fall
        robot_root = m.body_rootid[m.body("trunk").id]
        feet = {m.body(f"{leg}_foot").id for leg in _LEG_PREFIXES}
        self._body_geoms = np.array([m.body_rootid[m.geom_bodyid[g]] == robot_root and m.geom_bodyid[g] not in feet
                                     for g in range(m.ngeom)])
        self._floor = m.geom("floor").id

    # -- the hold ------------------------------------------------------------------------
    @property
    def hold_active(self) -> bool:
        return self.q_hold is not None

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The joints' true position [rad] and rate [rad/s] now (`plant.joint_names` order)."""
        d = self.plant.data
        return d.qpos[self._qadr], d.qvel[self._dadr]

    def hold_torque(self) -> np.ndarray:
        """kp (q_hold - q) - kd v at the joints' state now, clipped to the actuator limits [N m]."""
        q, v = self.joint_state()
        return np.clip(self.kp * (self.q_hold - q) - self.kd * v, self.tau_min, self.tau_max)

    def _take_command(self, t: float, msg: Message | None) -> None:
        """Latch a new valid command (ending a hold), or start a hold once the last one is too old."""
        if self._last_valid_t is None:
            self._last_valid_t = t
        if msg is not None and (msg.seq, msg.stamp_s) != self._last_command:
            self._last_command = (msg.seq, msg.stamp_s)
            tau = np.asarray(msg.data["tau"], float)
            if np.isfinite(tau).all():
                self.tau = tau
                self._last_valid_t = t
                self.q_hold = None
                return
            self.rejected_commands += 1
        if self.q_hold is None and t - self._last_valid_t > self.hold_after_s + _TIME_TOLERANCE_S:
            self.q_hold = self.joint_state()[0].copy()

    # -- the node ------------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        self.plant.advance_to(t)
        self._take_command(t, inputs.get("tau"))
        if self.q_hold is not None:
            self.hold_ticks += 1
            self.tau = self.hold_torque()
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
        as stepping at the next tick (same torques over the same steps). In a hold, one
        physics step at a time, each with the hold torque of the state it starts from."""
        p = self.plant
        if self.q_hold is None:
            p.advance_to(t + self.period)
            return
        n = math.floor((t + self.period - p.time) / p.dt + 1e-9)
        for _ in range(n):
            p.latch(self.hold_torque())
            p.advance_to(p.time + p.dt)
        self.tau = p._command

    def body_contact(self) -> bool:
        """Whether a robot geom other than a foot touches the floor now (the robot fell)."""
        d = self.plant.data
        if not d.ncon:
            return False
        geom = d.contact.geom
        floor = (geom[:, 0] == self._floor) | (geom[:, 1] == self._floor)
        body = self._body_geoms[geom[:, 0]] | self._body_geoms[geom[:, 1]]
        return bool(np.any(floor & body))

    def scalars(self) -> dict[str, float]:
        """True base height [m], object position (load: x, y, z m; door: angle rad), the first
        disturbance, the hold (hold_active 0/1, hold_ticks), rejected_commands (NaN / inf
        torques) and body_contact (1: a robot geom other than a foot touches the floor)."""
        gt = self._truth
        obj = gt.get("object_q", np.zeros(3)) if gt else np.zeros(3)
        obj = np.concatenate([obj, np.full(3 - min(obj.size, 3), np.nan)])[:3]
        d = gt.get("disturbance", np.zeros(0)) if gt else np.zeros(0)
        return {"base_z": float(gt["q_pin"][2]) if gt else np.nan, "object_0": float(obj[0]),
                "object_1": float(obj[1]), "object_2": float(obj[2]),
                "disturbance": float(d[0]) if d.size else 0.0,
                "hold_active": float(self.q_hold is not None), "hold_ticks": float(self.hold_ticks),
                "rejected_commands": float(self.rejected_commands), "body_contact": float(self.body_contact())}
