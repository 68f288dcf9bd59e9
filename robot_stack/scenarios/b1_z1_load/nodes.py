"""The b1_z1_load closed loop as runtime nodes: estimator 1 kHz, MPC 70 Hz, WBC 400 Hz.

Launch config: configs/launch/b1_z1_load.toml (with the plant node
`sim_bridge.b1_z1_plant_node:B1Z1PlantNode`). The nodes run the same pieces as the
single-process loop (closed_loop.py: `LoadObject`, `LoadPlanner`, `whole_body_plan`,
`make_wbc`, `make_adapter`), only split at the topics:

    plant --sensors--> estimator --estimate--> mpc --plan--> wbc --tau--> plant
                          ^------------------------plan-------'  (estimate -> wbc too)

Common params: `controller` (nominal, ground_truth, offset, singletask, multitask, nn; a
learned model must be trained already, e.g. by one lockstep `robot-stack run b1_z1_load
--controller NAME`), `task` (the plant task, for ground_truth), `overrides` (a list of
scenario `--set KEY=VALUE` strings).

- `B1Z1EstimatorNode` (param `state_source` = ground_truth | estimator): the robot state
  from the FloatingBaseEstimator on the noisy IMU and encoders (or the plant's true state),
  the object's acceleration from the ConstantAccelerationFilter on its measured position and
  velocity, and the error sample y = a_hat - f_n(x_o, u_o) with u_o the object input the
  newest plan applies now (the rest input without a plan). Fallbacks: no fresh sensors (or
  no newer reading) -> nothing published; a reading with NaN / inf -> skipped and counted
  (scalar `rejected_readings`), the filters unchanged.
- `LoadMpcNode`: the Kalman adapter takes the estimate's error sample (after settle_s),
  K goes to the OCP, one RTI step from the estimate; the plan (knots from the estimate's
  stamp, and K) is published. The reference is anchored at the first estimate; before the
  node is ready, the OCP is solved to convergence at the start posture (a warm first tick). Fallback:
  no fresh estimate -> no plan this tick (the WBC's plan goes stale -> its fallback).
- `LoadWbcNode`: the plan interpolated at the tick time as a WholeBodyPlan, the proxsuite
  QP's torques. Before the node is ready, `warm_up_ticks` (param, default 20) QP solves at
  the start posture, then forgotten (the first real-time ticks were 2-5x slower). Fallbacks: no fresh plan -> the WBC's posture hold (counted by the
  WBC); no fresh estimate -> nothing published (the plant zeroes the torques once the
  command is older than its max_age).

Object-specific parts go through the class attribute `OBJECT` (closed_loop.LoadObject:
filter config, measurement, the plan's object input), `PLANNER` / `WBC_PLAN`,
`SCENARIO_CONFIG` and `start_configuration`; a door scenario subclasses the nodes with its
own (the plant node takes `task_overrides` for the door's arm posture).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.runtime.messages import Message
from robot_stack.scenarios.b1_z1_load import closed_loop as cl
from robot_stack.scenarios.b1_z1_load import mpc_model as mm
from robot_stack.scenarios.b1_z1_load.controllers import INPUT_NAMES, controller_model
from robot_stack.schemas.b1_z1 import B1Z1_ESTIMATE, B1Z1_SENSORS, B1Z1_TAU, OBJECT_PLAN

_SENSOR_KEYS = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")
_CHECKED_KEYS = _SENSOR_KEYS + ("object_q", "object_v", "q_pin", "v_pin")


def standing_configuration(joint_q: dict[str, float] | None = None) -> np.ndarray:
    """q (26,) Pinocchio convention of the scene's home posture (configs/scenes/b1_z1.toml
    [robot.home]; `joint_q` overrides joints by name, rad): the state the plant starts in and
    the OCP's rigid body is built at."""
    from robot_stack.models import robot

    model = robot("b1_z1")
    home = Config.load(repo_configs_dir() / "scenes" / "b1_z1.toml").table("robot").table("home")
    w, x, y, z = home.vector("base_quat_wxyz", length=4)
    joints = {n: home.table("joint_q").number(n) for n in model.names[2:]}
    unknown = set(joint_q or {}) - set(joints)
    if unknown:
        raise ValueError(f"joint_q names joints {sorted(unknown)} that the b1_z1 model does not have")
    joints.update({k: float(v) for k, v in (joint_q or {}).items()})
    return np.concatenate([home.vector("base_pos", length=3), [x, y, z, w], [joints[n] for n in model.names[2:]]])


def _no_training(names: list[str]) -> list[str]:
    raise RuntimeError(f"no task data / trained model for {names}: train it first (a lockstep "
                       "`robot-stack run b1_z1_load --controller NAME` collects and trains)")


def node_controller(params: Config, scenario_config=cl.scenario_config, model_of=controller_model):
    """(scenario cfg, error model, K0, adapt) from a node's params (never trains); `model_of`
    is the scenario's controller_model."""
    cfg = scenario_config(params.get("overrides", [], type=list))
    task = params.string("task", cfg.string("default_task"))
    model, k0, adapt = model_of(params.string("controller", "nominal"), cfg, task, Path.cwd(),
                                _no_training, lambda s: None)
    return cfg, model, np.asarray(k0, float), adapt


class B1Z1EstimatorNode:
    INPUTS = {"sensors": B1Z1_SENSORS, "plan": OBJECT_PLAN}
    OUTPUTS = {"estimate": B1Z1_ESTIMATE}
    STAMP_FROM = "sensors"
    OBJECT = cl.LoadObject
    SCENARIO_CONFIG = staticmethod(cl.scenario_config)
    Z_NAMES = INPUT_NAMES

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        from robot_stack.estimation import FloatingBaseEstimator

        cfg = self.SCENARIO_CONFIG(params.get("overrides", [], type=list))
        self.source = params.string("state_source", "ground_truth", choices=("ground_truth", "estimator"))
        self.obj = self.OBJECT(cfg)
        self.filter = self.obj.acceleration_filter()
        self.meas = self.obj.measurement(list(self.Z_NAMES))
        self.rest = self.obj.rest_input()
        self.estimator = None
        if self.source == "estimator":
            self.estimator = FloatingBaseEstimator.from_config(repo_configs_dir() / "estimation" / "b1_z1_base.toml")
        self._last_stamp = -np.inf
        self._y = np.nan
        self.rejected = 0

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("sensors")
        if msg is None or msg.stamp_s <= self._last_stamp:
            return {}
        ts = float(msg.stamp_s)
        data = msg.data  # the field dict itself (msg[k] is a Python call per field; this runs at 400 Hz)
        obj_q, obj_v = np.array(data["object_q"]), np.array(data["object_v"])
        if not np.isfinite(np.concatenate([data[k] for k in _CHECKED_KEYS])).all():
            self.rejected += 1   # a reading with NaN / inf: skipped, the filters keep their state
            return {}
        self._last_stamp = ts
        acc = self.filter.update(ts, obj_q, obj_v).acceleration
        if self.estimator is not None:
            est = self.estimator.step(ts, {k: np.array(data[k]) for k in _SENSOR_KEYS})
            q, v = est["q"], est["v"]
        else:
            q, v = np.array(data["q_pin"]), np.array(data["v_pin"])
        plan = inputs.get("plan")
        if plan is None:
            u_obj = self.obj.applied_input(None, 0.0, 1.0, ts, self.rest)
        else:
            p = plan.data
            u_obj = self.obj.applied_input(np.asarray(p["u"]), float(p["t0"][0]), float(p["dt"][0]), ts, self.rest)
        sample = self.meas.measure(ts, self.obj.acceleration_of_interest(acc), np.concatenate([obj_q, obj_v]), u_obj)
        self._y = float(sample.y[0])
        return {"estimate": {"q": q, "v": v, "object_q": obj_q, "object_v": obj_v, "object_acc": acc,
                             "error_z": sample.z, "error_y": sample.y}}

    def scalars(self) -> dict[str, float]:
        return {"error_y": self._y, "rejected_readings": float(self.rejected)}


class LoadMpcNode:
    INPUTS = {"estimate": B1Z1_ESTIMATE}
    OUTPUTS = {"plan": OBJECT_PLAN}
    STAMP_FROM = "estimate"
    PLANNER = cl.LoadPlanner
    SCENARIO_CONFIG = staticmethod(cl.scenario_config)
    CONTROLLER_MODEL = staticmethod(controller_model)

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        self.cfg, self.error_model, self.k, self.adapt = node_controller(params, self.SCENARIO_CONFIG,
                                                                         self.CONTROLLER_MODEL)
        q0 = self.start_configuration(self.cfg)
        self.planner = self.PLANNER(self.cfg, self.error_model, q0, np.zeros(25), np.zeros(3))
        self.adapter = cl.make_adapter(self.cfg, self.error_model)
        self.settle_s = self.cfg.table("closed_loop").number("settle_s", min=0.0)
        self._anchored = False
        self._s: dict[str, float] = dict.fromkeys(self._scalar_names(), np.nan)
        # Before the node reports ready: the OCP converged at the start posture, so that the
        # first real-time tick is a warm RTI step (~4 QP iterations) and not a cold one (~35).
        self.warm_up_plan = self.planner.warm_up_at_start(q0, self.k)

    @staticmethod
    def start_configuration(cfg: Config) -> np.ndarray:
        """The plant's start posture q (26,) (a door scenario holds the arm elsewhere)."""
        return standing_configuration()

    OBJECT_SCALARS = ["load_x", "load_y", "load_z", "load_vx", "load_vy", "load_vz", "ref_x", "ref_y", "ref_z"]

    def _scalar_names(self) -> list[str]:
        return (self.OBJECT_SCALARS + ["f_ee_x", "f_ee_y", "f_ee_z", "error_y", "e_pred", "rti_ms", "qp_iterations",
                                       "plan_ok", "base_plan_z", "state_t"]
                + [f"error_z{i}" for i in range(self.error_model.input_dim)] + [f"k_{i}" for i in range(self.k.size)])

    def object_scalars(self, s: dict[str, float], obj_q: np.ndarray, obj_v: np.ndarray, ref: np.ndarray) -> None:
        """The object's scalars of this tick: the load's position, velocity and reference."""
        for i, a in enumerate("xyz"):
            s[f"load_{a}"], s[f"load_v{a}"], s[f"ref_{a}"] = obj_q[i], obj_v[i], ref[0, 12 + i]

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("estimate")
        if msg is None:
            return {}
        ts = float(msg.stamp_s)  # the time the state was measured (plan x[0])
        q, v = np.asarray(msg["q"]), np.asarray(msg["v"])
        load_pos, load_vel = np.asarray(msg["object_q"]), np.asarray(msg["object_v"])
        if not self._anchored:
            self.planner.set_origin(q, v, load_pos)
            self._anchored = True
        z, y = np.asarray(msg["error_z"]), np.asarray(msg["error_y"])
        if self.adapt and ts >= self.settle_s:
            self.adapter.update(z, y)
            self.k = self.adapter.stacked_mean()
        plan, ref = self.planner.step(ts, q, v, load_pos, load_vel, self.k)
        s = self._s
        self.object_scalars(s, load_pos, load_vel, ref)
        for i, a in enumerate("xyz"):
            s[f"f_ee_{a}"] = plan.u[0, mm.IDX_EE_FORCE][i]
        for i in range(self.error_model.input_dim):
            s[f"error_z{i}"] = float(z[i])
        s["error_y"] = float(y[0])
        s["e_pred"] = cl.error_mean(self.error_model, z, self.k)
        s["rti_ms"], s["plan_ok"], s["base_plan_z"] = plan.total_ms, float(plan.status == "ok"), plan.x[1, 2]
        s["qp_iterations"] = float(plan.qp_iterations)
        s["state_t"] = ts
        for i, k in enumerate(self.k):
            s[f"k_{i}"] = float(k)
        return {"plan": {"t0": np.array([ts]), "dt": np.array([self.planner.dt]), "x": plan.x, "u": plan.u,
                         "k": self.k}}

    def scalars(self) -> dict[str, float]:
        return self._s


class LoadWbcNode:
    INPUTS = {"estimate": B1Z1_ESTIMATE, "plan": OBJECT_PLAN}
    OUTPUTS = {"tau": B1Z1_TAU}
    STAMP_FROM = "estimate"
    OBJECT = cl.LoadObject
    WBC_PLAN = staticmethod(cl.whole_body_plan)
    SCENARIO_CONFIG = staticmethod(cl.scenario_config)
    CONTROLLER_MODEL = staticmethod(controller_model)

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        cfg, self.error_model, _, _ = node_controller(params, self.SCENARIO_CONFIG, self.CONTROLLER_MODEL)
        self.wbc = cl.make_wbc(cfg)
        q0 = self.start_configuration(cfg)
        self.arm_q0 = self.wbc.hold_plan(0.0, q0).arm_q.copy()
        self.obj = self.OBJECT(cfg)
        # QP solves at the start posture before the run, then forgotten (WholeBodyController.warm_up)
        self.wbc.warm_up(q0, params.integer("warm_up_ticks", 20, min=0))

    start_configuration = staticmethod(LoadMpcNode.start_configuration)

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        est = inputs.get("estimate")
        if est is None:
            return {}
        plan = inputs.get("plan")
        q, v = np.asarray(est["q"]), np.asarray(est["v"])
        wplan = None
        if plan is not None:
            wplan = self.WBC_PLAN(np.asarray(plan["x"]), np.asarray(plan["u"]), float(plan["t0"][0]),
                                  float(plan["dt"][0]), t, self.error_model, np.asarray(plan["k"]), self.obj,
                                  *self.arm_reference(q, v))
        return {"tau": {"tau": self.wbc.step(t, q, v, wplan)}}

    def arm_reference(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(arm_q, arm_v) of the WBC plan: the load is carried in the start posture's arm."""
        return self.arm_q0, None

    def scalars(self) -> dict[str, float]:
        st = self.wbc.status
        sc = self.wbc.self_collision
        return {"solve_ms": 1e3 * st.timings.solve, "wbc_ms": 1e3 * st.timings.total,
                "build_ms": 1e3 * st.timings.build, "qp_iterations": float(st.qp_iterations),
                "collision_rows": float(np.sum(sc.active_pairs >= 0)) if sc is not None else 0.0,
                "qp": float(st.mode == "qp"), "fallback_ticks": float(self.wbc.fallback_ticks)}
