"""The plant node: MuJoCo stepped at a fixed rate, torques held, disturbances, noisy sensors.

`Plant(task)` is a plain object with `step(t, inputs) -> outputs` and no clock of its own.

Timing. The plant's clock is anchored at the first call's `t`. A call `step(t, inputs)`
first advances the physics from its current time to t (floor((t - time) / dt) substeps of
dt = 1 / rate_hz) with the torque command latched by the previous call (zero-order hold;
zero before the first command), then latches `inputs["tau"]` (if present) for the
interval that starts now, and returns the readings of the state at `outputs[...]["stamp"]`
(= the plant time, t rounded down to the physics grid).

Each substep: disturbances are computed from the current state (kinematics up to date,
MuJoCo's mj_step1/mj_step2 split) and held over the substep. The readings are computed once,
by `step` / `outputs` at the state the physics left: during the stepping only the velocities
the IMU and object accelerations difference are read (on its last two substeps).
`latch(tau)` holds a command without stepping or reading (what `step` does with inputs["tau"]).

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

from robot_stack.models.state_conversion import BallbotMap, FreeFlyerMap
from sim_bridge import scenes
from sim_bridge.disturbances import make_disturbance
from sim_bridge.sensor_noise import SensorNoise
from sim_bridge.tasks import Task, load_task

_SITE, _BODY = mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_BODY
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
        self._reading_layout()
        self.reset()

    def _reading_layout(self) -> None:
        """Index maps of one reading, fixed for the plant (see `outputs`), and views of the
        MjData / MjModel buffers it reads (they live as long as the plant's data)."""
        m, d = self.model, self.data
        n_j = len(self.joint_names)
        sizes = {"imu_gyro_body": 3, "imu_accel_body": 3, "joint_q": n_j, "joint_v": n_j}
        if self.object is not None:
            n_obj = 3 if self.object == "load" else 1
            sizes.update(object_q=n_obj, object_v=n_obj)
        if self.scene == "ballbot":
            sizes.update(ball_xy=2, ball_vel_xy=2)
        self._noise_layout = layout = self.noise.layout(sizes)
        self._packed = layout.packed
        n_packed = sum(sl.stop - sl.start for sl in layout.packed.values())
        # One reading is gathered from [qpos, qvel] with one index into one buffer: the packed
        # additive channels (see SensorNoise) first, then (free flyer) q_pin and v_pin. Entries
        # that are not plain copies (IMU, load, v_pin[0:3]) gather a placeholder and are written after.
        nq = m.nq
        gather = np.zeros(n_packed, dtype=np.intp)
        gather[layout.packed["joint_q"]] = self._joint_qadr
        gather[layout.packed["joint_v"]] = nq + self._joint_dadr
        if self.object == "door":
            gather[layout.packed["object_q"]] = self._door_qadr
            gather[layout.packed["object_v"]] = nq + self._door_dadr
        if self.scene == "ballbot":
            b = self.map.ball_dof_adr
            gather[layout.packed["ball_xy"]] = np.arange(self.map.ball_qpos_adr, self.map.ball_qpos_adr + 2)
            gather[layout.packed["ball_vel_xy"]] = nq + np.arange(b, b + 2)
        self._free_flyer = isinstance(self.map, FreeFlyerMap)
        if self._free_flyer:
            fa, fd = self.map.free_qpos_adr, self.map.free_dof_adr
            # q = (position, quat_xyzw, joints); v = (R^T v_world, omega_local, joint rates)
            q_index = np.concatenate([np.arange(fa, fa + 3), [fa + 4, fa + 5, fa + 6, fa + 3], self.map.qpos_adr])
            v_index = nq + np.concatenate([np.arange(fd, fd + 6), self.map.dof_adr])
            gather = np.concatenate([gather, q_index, v_index]).astype(np.intp)
            self._q_pin_slice = slice(n_packed, n_packed + self.map.nq)
            self._v_pin_slice = slice(n_packed + self.map.nq, n_packed + self.map.nq + self.map.nv)
            self._v_world = slice(n_packed + self.map.nq, n_packed + self.map.nq + 3)
            self._base_quat = slice(fa + 3, fa + 7)
        self._gather = gather
        self._n_packed = n_packed
        self._qpos_slice, self._qvel_slice = slice(0, nq), slice(nq, nq + m.nv)
        gyro, accel = layout.packed["imu_gyro_body"], layout.packed["imu_accel_body"]
        if gyro.stop != accel.start:
            raise AssertionError("the gyro and the accelerometer must be neighbours in the packed reading")
        self._imu_slice = slice(gyro.start, accel.stop)
        if self.object is not None:
            self._obj_q_slice = layout.packed["object_q"]
            if self._obj_q_slice.stop != layout.packed["object_v"].start:
                raise AssertionError("object_q and object_v must be neighbours in the packed reading")
            self._obj_slice = slice(self._obj_q_slice.start, layout.packed["object_v"].stop)
        self._xfrc, self._qfrc, self._ctrl = d.xfrc_applied, d.qfrc_applied, d.ctrl
        self._qpos, self._qvel, self._actuator_force = d.qpos, d.qvel, d.actuator_force
        self._imu_xmat = d.site_xmat[self._imu_site]           # (9,) world <- IMU, row-major
        self._gravity = m.opt.gravity
        if self.object == "load":
            self._load_xipos = d.xipos[self._load_body]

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
        self._read_velocities(last=False)
        self._imu_ang = tuple(self._vel6[0:3].tolist())
        self._imu_acc_world = (0.0, 0.0, 0.0)
        self._obj_acc = None if self.object is None else (0.0,) * len(self._obj_v_prev)
        self._disturbance_values = self._apply_disturbances()

    @property
    def time(self) -> float:
        """Plant time [s] (0 before the first step)."""
        return (self._time0 or 0.0) + self._steps * self.dt

    def _object_velocity(self) -> list[float]:
        """The object's velocity now: load CoM [m/s] (world) or door hinge rate [rad/s]."""
        if self.object == "load":
            mujoco.mj_objectVelocity(self.model, self.data, _BODY, self._load_body, self._vel6, 0)
            return self._vel6[3:6].tolist()
        return [float(self._qvel[self._door_dadr])]

    def _apply_disturbances(self) -> list[float]:
        self._xfrc.fill(0.0)
        self._qfrc.fill(0.0)
        if not self.disturbances:
            return []
        t = self.time
        return [d.apply(t, self.model, self.data) for d in self.disturbances]

    # -- the node ----------------------------------------------------------------------
    def step(self, t: float, inputs: dict[str, np.ndarray] | None = None) -> dict[str, dict[str, np.ndarray]]:
        """Advance to t with the held command, latch inputs["tau"], return the readings."""
        self.advance_to(t)
        if inputs:
            unknown = set(inputs) - {"tau"}
            if unknown:
                raise ValueError(f"unknown plant inputs {sorted(unknown)}; the plant takes 'tau'")
        if inputs and "tau" in inputs:
            self.latch(inputs["tau"])
        return self.outputs()

    def latch(self, tau: np.ndarray) -> None:
        """Hold the torque command tau (n_u,) [N m] from now on (`step`'s inputs["tau"]);
        ValueError for a wrong shape or a non-finite value."""
        tau = np.array(tau, dtype=float)
        if tau.shape != (len(self.input_names),):
            raise ValueError(f"inputs['tau'] must have shape ({len(self.input_names)},) "
                             f"(order: plant.input_names), got {tau.shape}")
        if not np.isfinite(tau).all():
            raise ValueError(f"inputs['tau'] must be finite, got {tau}")
        self._command = tau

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
        if n <= 0:
            return
        m, d = self.model, self.data
        self._ctrl[self._actuator_ids] = self._command   # (MuJoCo clamps a copy: ctrl stays as written)
        for i in range(n):
            mujoco.mj_step2(m, d)
            self._steps += 1
            mujoco.mj_step1(m, d)
            if i >= n - 2:   # the readings' velocities: only the last substep's difference is read
                self._read_velocities(last=i == n - 1)
            self._disturbance_values = self._apply_disturbances()
        self._tau_applied = self._actuator_force[self._actuator_ids]   # (fancy indexing: a copy)

    def _read_velocities(self, last: bool) -> None:
        """The IMU's velocity (world orientation, at the site) and the object's after a substep;
        on the last substep of a stepping also the IMU's angular velocity (the gyro reading) and
        their mean acceleration over that substep (the difference to the substep before).
        On floats: a few 3-vectors, where each numpy call would cost more than its arithmetic."""
        mujoco.mj_objectVelocity(self.model, self.data, _SITE, self._imu_site, self._vel6, 0)
        w0, w1, w2, v0, v1, v2 = self._vel6.tolist()
        dt = self.dt
        if last:
            p0, p1, p2 = self._imu_lin_prev
            self._imu_ang = (w0, w1, w2)
            self._imu_acc_world = ((v0 - p0) / dt, (v1 - p1) / dt, (v2 - p2) / dt)
        self._imu_lin_prev = (v0, v1, v2)
        if self.object is not None:
            v_obj = self._object_velocity()
            if last:
                self._obj_acc = tuple((v - p) / dt for v, p in zip(v_obj, self._obj_v_prev))
            self._obj_v_prev = v_obj

    def outputs(self) -> dict[str, dict[str, np.ndarray]]:
        """Readings of the current state (see module docstring); each call draws new noise.

        The IMU and object velocities are those read after the last physics step (the state
        the physics left; `reset` reads them too). The IMU's rotations R^T x are written out on
        floats in numpy's order of the sums (r0i x0 + r1i x1) + r2i x2."""
        stamp = np.array(self.time)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, self._imu_xmat)
        if not quat[0] >= 0:
            quat = -quat
        state = np.concatenate((self._qpos, self._qvel))
        buf = state[self._gather]             # a new array: the packed channels, then q_pin, v_pin
        raw = buf[:self._n_packed]
        w0, w1, w2 = self._imu_ang
        g0, g1, g2 = self._gravity.tolist()
        a0, a1, a2 = self._imu_acc_world
        a0, a1, a2 = a0 - g0, a1 - g1, a2 - g2
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._imu_xmat.tolist()
        raw[self._imu_slice] = (r00 * w0 + r10 * w1 + r20 * w2, r01 * w0 + r11 * w1 + r21 * w2,
                                r02 * w0 + r12 * w1 + r22 * w2,
                                r00 * a0 + r10 * a1 + r20 * a2, r01 * a0 + r11 * a1 + r21 * a2,
                                r02 * a0 + r12 * a1 + r22 * a2)
        truth = {"stamp": stamp.copy(), "qpos_mj": state[self._qpos_slice], "qvel_mj": state[self._qvel_slice]}
        if self._free_flyer:
            truth["q_pin"] = buf[self._q_pin_slice]
            r00, r01, r02, r10, r11, r12, r20, r21, r22 = self._base_rotation(state[self._base_quat])
            v0, v1, v2 = buf[self._v_world].tolist()
            buf[self._v_world] = (r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2,
                                  r02 * v0 + r12 * v1 + r22 * v2)
            truth["v_pin"] = buf[self._v_pin_slice]
        else:
            truth["q_pin"] = self.map.q_from_mj(self._qpos)
            truth["v_pin"] = self.map.v_from_mj(self._qpos, self._qvel)
        truth["tau_applied"] = self._tau_applied.copy()
        truth["disturbance"] = np.array(self._disturbance_values, dtype=float)
        if self.object is not None:
            if self.object == "load":
                q_obj = self._load_xipos.tolist()
                raw[self._obj_slice] = q_obj + self._obj_v_prev
                q_obj = np.array(q_obj)
            else:
                q_obj = raw[self._obj_q_slice].copy()
            truth["object_q"], truth["object_v"] = q_obj, np.array(self._obj_v_prev)
            truth["object_acc"] = np.array(self._obj_acc)
        quat = self.noise.apply_packed(self._noise_layout, quat, raw)
        sensors = {"stamp": stamp, "imu_quat_wxyz": quat}
        for name, where in self._packed.items():
            sensors[name] = raw[where]
        return {"sensors": sensors, "ground_truth": truth}

    @staticmethod
    def _base_rotation(quat_wxyz: np.ndarray) -> list[float]:
        """R (9,) row-major of a quaternion, normalised first (`rotation_from_quat_wxyz`, the same arithmetic)."""
        w, x, y, z = quat_wxyz.tolist()
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not n > 0.0:
            raise ValueError(f"quaternion {[w, x, y, z]} has no direction")
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, np.array([w / n, x / n, y / n, z / n]))
        return R.tolist()
