"""The plant node: MuJoCo stepped at a fixed rate, torques held, disturbances, noisy sensors.

`Plant(task)` is a plain object with `step(t, inputs) -> outputs` and no clock of its own.

Timing. The plant's clock is anchored at the first call's `t`. A call `step(t, inputs)`
first advances the physics from its current time to t (floor((t - time) / dt) substeps of
dt = 1 / rate_hz) with the torque command latched by the previous call (zero-order hold;
zero before the first command), then latches `inputs["tau"]` (if present) for the
interval that starts now, and returns the readings of the state at `outputs[...]["stamp"]`
(= the plant time, t rounded down to the physics grid).

Each substep: disturbances are computed from the current state (kinematics up to date,
MuJoCo's mj_step1/mj_step2 split) and held over the substep.

`plant.io_spec()` gives the keys below with their shapes and units.

Inputs (dict of numpy arrays)
    "tau"   (n_u,) N m: torque command, in `plant.input_names` order. b1_z1*: the 19 joint
            torques by joint name (`plant.joint_names`, the Pinocchio model's order);
            ballbot: (motor_x, motor_y, motor_z) about the base axes, then the arm joints.
            Clipped to the actuator limits by MuJoCo. Missing key: the previous command holds;
            any other key, a wrong shape or a non-finite value: ValueError.
            (b1_z1's Pinocchio model is built from the generated MJCF, so its joint order is
            the URDF file's: FR, FL, RR, RL legs (hip, thigh, calf), joint1..6, jointGripper.)

Outputs: {"sensors": {...}, "ground_truth": {...}} (each a dict of numpy arrays)
    sensors (noisy; noise per channel from the task's [noise] table)
        "stamp"            ()  s     time of the readings
        "imu_quat_wxyz"    (4,)      IMU orientation, world <- IMU (b1: imu site = trunk frame;
                                     ballbot: the base frame site)
        "imu_gyro_body"    (3,) rad/s angular velocity in the IMU frame
        "imu_accel_body"   (3,) m/s^2 specific force (a - g) in the IMU frame, a = mean
                                     acceleration of the IMU point over the last substep
        "joint_q", "joint_v" (n_j,) rad, rad/s  encoders in `plant.joint_names` order
        "object_q", "object_v"  load: (3,) m, m/s CoM position/velocity (world);
                                door: (1,) rad, rad/s hinge angle/rate (+ = open)
        "ball_xy", "ball_vel_xy" (2,) m, m/s  ballbot only: ball centre position/velocity
    ground_truth (exact; for evaluation only)
        "stamp"            ()  s
        "qpos_mj", "qvel_mj"   MuJoCo's full state (scene order, MuJoCo conventions)
        "q_pin", "v_pin"       the robot's state in its Pinocchio model's convention
                               (robot_stack.models.state_conversion)
        "tau_applied"      (n_u,) N m  the torque actually applied over the last substep
        "object_q", "object_v", "object_acc"  (load / door scenes) true object state and
                               mean acceleration over the last substep
        "disturbance"      (n_d,) one value per task disturbance, applied over the next
                               substep: load forces [N, world z], door torques [N m]
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from robot_stack.models.state_conversion import (BallbotMap, FreeFlyerMap, quat_wxyz_from_rotation)
from sim_bridge import scenes
from sim_bridge.disturbances import make_disturbance
from sim_bridge.sensor_noise import SensorNoise
from sim_bridge.tasks import Task, load_task

_TIME_TOLERANCE = 1e-9  # fraction of a physics step: t this close below a grid point counts as on it


class Plant:
    """MuJoCo plant of one task (see module docstring for the input/output keys)."""

    def __init__(self, task: Task | str, **task_overrides) -> None:
        self.task = task if isinstance(task, Task) else load_task(task, **task_overrides)
        if isinstance(task, Task) and task_overrides:
            raise ValueError("task overrides go with a task name, not a Task object")
        self.scene_config = self.task.scene_config()
        self.model = scenes.build_from_config(self.scene_config)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self.scene = self.task.scene
        m = self.model
        if self.scene == "ballbot":
            params = scenes.ballbot_parameters(self.scene_config)
            self.map = BallbotMap.from_model(m, params.ball_radius, "ball_joint", "base_joint",
                                             list(params.arm_joint_names))
            self.joint_names = tuple(params.arm_joint_names)
            self.input_names = ("motor_x", "motor_y", "motor_z") + self.joint_names
            self._imu_site = m.site("base_frame").id
            self._ball_body = m.body("ball").id
        else:
            from robot_stack.models.robots import robot

            self.map = FreeFlyerMap.from_models(m, robot("b1_z1"))
            self.joint_names = self.map.joint_names
            self.input_names = self.joint_names
            self._imu_site = m.site("imu").id
        self._actuator_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in self.input_names])
        if np.any(self._actuator_ids < 0):
            raise ValueError(f"scene {self.scene!r} lacks actuators for {self.input_names}")
        jids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in self.joint_names]
        self._joint_qadr = m.jnt_qposadr[jids]
        self._joint_dadr = m.jnt_dofadr[jids]
        self.object = None
        if self.scene == "b1_z1_load":
            self.object = "load"
            self._load_body = m.body("load").id
        elif self.scene == "b1_z1_door":
            self.object = "door"
            j = m.joint("door_hinge").id
            self._door_qadr, self._door_dadr = int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])
        noise_rng, dist_rng = self.task.rngs()
        self.disturbances = [make_disturbance(c, m, dist_rng) for c in self.task.disturbance_tables()]
        self.noise = SensorNoise(self.task.noise_table(), self.sensor_channels(), noise_rng)
        self._vel6 = np.zeros(6)
        self.reset()

    # -- state -------------------------------------------------------------------------
    def sensor_channels(self) -> list[str]:
        """The noisy channels this plant outputs (each needs a noise level)."""
        ch = ["imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v"]
        if self.object is not None:
            ch += ["object_q", "object_v"]
        if self.scene == "ballbot":
            ch += ["ball_xy", "ball_vel_xy"]
        return ch

    def io_spec(self) -> dict[str, dict[str, tuple[tuple[int, ...], str]]]:
        """{"inputs"|"sensors"|"ground_truth": {key: (shape, unit)}} of this plant."""
        n_u, n_j, nq_mj, nv_mj = len(self.input_names), len(self.joint_names), self.model.nq, self.model.nv
        sensors = {"stamp": ((), "s"), "imu_quat_wxyz": ((4,), "1"), "imu_gyro_body": ((3,), "rad/s"),
                   "imu_accel_body": ((3,), "m/s^2"), "joint_q": ((n_j,), "rad"), "joint_v": ((n_j,), "rad/s")}
        truth = {"stamp": ((), "s"), "qpos_mj": ((nq_mj,), "m, 1, rad"), "qvel_mj": ((nv_mj,), "m/s, rad/s"),
                 "q_pin": ((self.map.nq,), "m, 1, rad"), "v_pin": ((self.map.nv,), "m/s, rad/s"),
                 "tau_applied": ((n_u,), "N m"), "disturbance": ((len(self.disturbances),), "N or N m")}
        if self.object == "load":
            obj = {"object_q": ((3,), "m"), "object_v": ((3,), "m/s")}
            truth["object_acc"] = ((3,), "m/s^2")
        elif self.object == "door":
            obj = {"object_q": ((1,), "rad"), "object_v": ((1,), "rad/s")}
            truth["object_acc"] = ((1,), "rad/s^2")
        else:
            obj = {}
        sensors.update(obj)
        truth.update(obj)
        if self.scene == "ballbot":
            sensors.update({"ball_xy": ((2,), "m"), "ball_vel_xy": ((2,), "m/s")})
        return {"inputs": {"tau": ((n_u,), "N m")}, "sensors": sensors, "ground_truth": truth}

    def reset(self, q: np.ndarray | None = None, v: np.ndarray | None = None) -> None:
        """Back to the home keyframe, or to the robot state (q, v) in Pinocchio convention."""
        mujoco.mj_resetDataKeyframe(self.model, self.data, self.model.key("home").id)
        if q is not None:
            q = np.asarray(q, dtype=float)
            v = np.zeros(self.map.nv) if v is None else np.asarray(v, dtype=float)
            if q.shape != (self.map.nq,):
                raise ValueError(f"q must have shape ({self.map.nq},), got {q.shape}")
            if v.shape != (self.map.nv,):
                raise ValueError(f"v must have shape ({self.map.nv},), got {v.shape}")
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                raise ValueError("q and v must be finite")
            self.map.write_mj(q, v, self.data.qpos, self.data.qvel)
        self._time0: float | None = None
        self._steps = 0
        self.data.ctrl[:] = 0.0
        self._command = np.zeros(len(self.input_names))
        self._tau_applied = np.zeros(len(self.input_names))
        mujoco.mj_step1(self.model, self.data)
        self._imu_vel_prev = self._imu_velocity_world()
        self._imu_acc_world = np.zeros(3)
        self._obj_v_prev = self._object_state()[1] if self.object else None
        self._obj_acc = None if self.object is None else np.zeros_like(self._obj_v_prev)
        self._disturbance_values = self._apply_disturbances()

    @property
    def time(self) -> float:
        """Plant time [s] (0 before the first step)."""
        return (self._time0 or 0.0) + self._steps * self.dt

    def _imu_velocity_world(self) -> np.ndarray:
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._imu_site, self._vel6, 0)
        return self._vel6.copy()  # (angular, linear), world orientation, at the site

    def _object_state(self) -> tuple[np.ndarray, np.ndarray]:
        if self.object == "load":
            mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_BODY, self._load_body, self._vel6, 0)
            return self.data.xipos[self._load_body].copy(), self._vel6[3:6].copy()
        return (self.data.qpos[self._door_qadr:self._door_qadr + 1].copy(),
                self.data.qvel[self._door_dadr:self._door_dadr + 1].copy())

    def _apply_disturbances(self) -> np.ndarray:
        self.data.xfrc_applied[:] = 0.0
        self.data.qfrc_applied[:] = 0.0
        t = self.time
        return np.array([d.apply(t, self.model, self.data) for d in self.disturbances])

    # -- the node ----------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray] | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Advance to t with the held command, latch inputs["tau"], return the readings."""
        self.advance_to(t)
        if inputs:
            unknown = set(inputs) - {"tau"}
            if unknown:
                raise ValueError(f"unknown plant inputs {sorted(unknown)}; the plant takes 'tau'")
        if inputs and "tau" in inputs:
            tau = np.asarray(inputs["tau"], dtype=float)
            if tau.shape != (len(self.input_names),):
                raise ValueError(f"inputs['tau'] must have shape ({len(self.input_names)},) "
                                 f"(order: plant.input_names), got {tau.shape}")
            if not np.all(np.isfinite(tau)):
                raise ValueError(f"inputs['tau'] must be finite, got {tau}")
            self._command = tau.copy()
        return self.outputs()

    def advance_to(self, t: float) -> None:
        """Step the physics with the held command to the last physics step at or before t [s]
        (none if the plant is there already); no readings. `step(t)` starts with it; a caller
        may run it ahead, for the next tick, so that `step` at that tick only reads."""
        if not math.isfinite(t):
            raise ValueError(f"t must be finite, got {t}")
        if self._time0 is None:
            self._time0 = float(t)
        n = math.floor((t - self.time) / self.dt + _TIME_TOLERANCE)
        if n < 0 and t < self.time - _TIME_TOLERANCE * self.dt:
            raise ValueError(f"t = {t} s is before the plant time {self.time} s (time must not go back)")
        for _ in range(max(n, 0)):
            self._substep()

    def _substep(self) -> None:
        m, d = self.model, self.data
        d.ctrl[self._actuator_ids] = self._command
        mujoco.mj_step2(m, d)
        self._steps += 1
        self._tau_applied = d.actuator_force[self._actuator_ids].copy()
        mujoco.mj_step1(m, d)
        vel = self._imu_velocity_world()
        self._imu_acc_world = (vel[3:6] - self._imu_vel_prev[3:6]) / self.dt
        self._imu_vel_prev = vel
        if self.object is not None:
            v_obj = self._object_state()[1]
            self._obj_acc = (v_obj - self._obj_v_prev) / self.dt
            self._obj_v_prev = v_obj
        self._disturbance_values = self._apply_disturbances()

    def outputs(self) -> dict[str, dict[str, np.ndarray]]:
        """Readings of the current state (see module docstring)."""
        m, d = self.model, self.data
        stamp = np.array(self.time)
        R = d.site_xmat[self._imu_site].reshape(3, 3)
        vel = self._imu_vel_prev
        sensors = {
            "stamp": stamp,
            "imu_quat_wxyz": quat_wxyz_from_rotation(R),
            "imu_gyro_body": R.T @ vel[0:3],
            "imu_accel_body": R.T @ (self._imu_acc_world - m.opt.gravity),
            "joint_q": d.qpos[self._joint_qadr].copy(),
            "joint_v": d.qvel[self._joint_dadr].copy(),
        }
        truth = {
            "stamp": stamp.copy(),
            "qpos_mj": d.qpos.copy(),
            "qvel_mj": d.qvel.copy(),
            "q_pin": self.map.q_from_mj(d.qpos),
            "v_pin": self.map.v_from_mj(d.qpos, d.qvel),
            "tau_applied": self._tau_applied.copy(),
            "disturbance": self._disturbance_values.copy(),
        }
        if self.object is not None:
            q_obj, v_obj = self._object_state()
            sensors["object_q"], sensors["object_v"] = q_obj.copy(), v_obj.copy()
            truth["object_q"], truth["object_v"], truth["object_acc"] = q_obj, v_obj, self._obj_acc.copy()
        if self.scene == "ballbot":
            b = self.map.ball_dof_adr
            sensors["ball_xy"] = d.qpos[self.map.ball_qpos_adr:self.map.ball_qpos_adr + 2].copy()
            sensors["ball_vel_xy"] = d.qvel[b:b + 2].copy()
        self.noise.apply(sensors)
        return {"sensors": sensors, "ground_truth": truth}
