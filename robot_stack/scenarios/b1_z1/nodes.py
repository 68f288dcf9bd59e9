"""A B1 + Z1 manipulation scenario's closed loop as runtime nodes (configs/launch/b1_z1_*.toml):

    plant --sensors--> estimator --estimate--> mpc --plan--> wbc --tau--> plant
                          ^------------------------plan-------'  (estimate -> wbc too)

The nodes run the same pieces as the lockstep loop (loop.py), split at the topics. Common
params: `scenario` (b1_z1_load, b1_z1_door, ...: the object and its config), `controller`
(nominal, ground_truth, offset, singletask, multitask, nn; a learned model must be trained
already, e.g. by one lockstep `robot-stack run`), `task` (the plant task), `overrides` (the
scenario's `--set KEY=VALUE` strings).

- `ManipulationPlantNode`: the B1 + Z1 plant node with the object's plant overrides (e.g. the
  door's arm posture, so the scene puts the handle at the stretched arm's tool point).
- `ManipulationEstimatorNode` (param `state_source` = ground_truth | estimator): the robot
  state from the FloatingBaseEstimator on the noisy IMU and encoders (or the plant's true
  state), the object's acceleration from its filter, and the error sample y = a_hat -
  f_n(x_o, u_o) with u_o the object input the newest plan applies now. Fallbacks: no fresh
  sensors (or no newer reading) -> nothing published; a reading with NaN / inf -> skipped and
  counted (scalar `rejected_readings`), the filters unchanged.
- `ManipulationMpcNode`: the Kalman adapter takes the estimate's error sample (after settle_s),
  K goes to the OCP, one RTI step from the estimate; the plan (knots from the estimate's
  stamp, and K) is published. Param `prepare`: `with_measurement` (default: the parameters
  from this estimate, then preparation and QP, as the lockstep loop does) or `after_publish`
  (the real-time scheme: the tick solves the QP prepared after the previous tick, whose
  parameters (feet, CoM offset, object parameters, K) come from the previous estimate and
  its reference from the time this tick was expected; the next QP is prepared once the plan
  is out, so the estimate-to-plan latency is the QP alone). The reference is anchored at the first estimate; before the node
  is ready the OCP is solved to convergence at the start posture (a warm first tick).
  Fallback: no fresh estimate -> no plan this tick (the WBC's plan goes stale -> its fallback).
  Walking ([walking] of the scenario): every node builds the gait's schedule from the same
  settings (a function of the clock); the plan carries the footholds, the WBC follows the
  swing curves to them, the estimator takes leg kinematics from the stance feet only.
  Scalars per tick: object_q_i, object_v_i, object_ref_i, f_ee_plan_{x,y,z}, f_ee_applied_{x,y,z},
  error_y, error_z<i>, e_pred, k_i, rti_ms (prep_ms + feedback_ms: the last preparation and
  this tick's QP), qp_iterations, plan_ok, base_plan_z, state_t.
- `ManipulationWbcNode`: the plan interpolated at the tick time as a WholeBodyPlan, the proxsuite
  QP's torques. Before the node is ready, `warm_up_ticks` (param, default 20) QP solves at the
  start posture, then forgotten. Fallbacks: no fresh plan -> the WBC's posture hold (counted
  by the WBC: scalar `fallback_ticks`); no fresh estimate -> the WBC goes on on the last
  estimate (q, v) for at most `estimate_hold_s` (param, default 0.05 s) of tick time after the
  last fresh one (scalar `estimate_hold_active` 1 meanwhile): the QP on the fresh plan at the
  tick time (it keeps carrying the weight: a posture hold at a frozen state would give the
  legs no torque), its posture hold without one; then nothing is published, and the plant's
  joint drivers hold their position once the command is stale (B1Z1PlantNode).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.runtime.messages import Message
from robot_stack.locomotion import ContactSchedule
from robot_stack.scenarios.b1_z1.loop import (Controller, applied_input, apply_gait, error_mean, estimator_config,
                                              make_adapter, make_wbc, solver_options, whole_body_plan)
from robot_stack.scenarios.b1_z1.planner import ObjectPlanner
from robot_stack.scenarios.b1_z1.rigid_body import IDX_EE_FORCE, foot_frame_ids
from robot_stack.scenarios.b1_z1.walking import feet_positions, load_gait, make_walking, walking_at
from robot_stack.schemas.b1_z1 import B1Z1_ESTIMATE, B1Z1_SENSORS, B1Z1_TAU, OBJECT_PLAN
from sim_bridge.b1_z1_plant_node import B1Z1PlantNode

_NO_FOOTHOLDS = np.zeros(0)   # the plan's footholds while standing
_SENSOR_KEYS = ("imu_quat_wxyz", "imu_gyro_body", "imu_accel_body", "joint_q", "joint_v")
_CHECKED_KEYS = _SENSOR_KEYS + ("object_q", "object_v", "q_pin", "v_pin")


def _scenario_of(params: Config):
    """(the scenario object, its settings with the node's overrides) named by params.scenario."""
    from robot_stack.scenarios import scenario

    sc = scenario(params.string("scenario"))
    return sc, sc.settings(params.get("overrides", [], type=list))


def _no_training(names: list[str]) -> list[str]:
    raise RuntimeError(f"no task data / trained model for {names}: train it first (a lockstep "
                       "`robot-stack run SCENARIO --controller NAME` collects and trains)")


def node_controller(params: Config) -> tuple[object, object, Controller]:
    """(scenario, its settings, the controller) from a node's params; never trains."""
    from robot_stack.scenarios.b1_z1.controllers import make_controller

    sc, settings = _scenario_of(params)
    task = params.string("task", settings.default_task)
    controller = make_controller(params.string("controller", "nominal"), sc.object_type(settings), task, Path.cwd(),
                                 _no_training, lambda s: None)
    return sc, settings, controller


class ManipulationPlantNode(B1Z1PlantNode):
    """B1Z1PlantNode with the scenario object's plant overrides (params: scenario, task, seed, overrides)."""

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        sc, settings = _scenario_of(params)
        d = params.to_dict()
        for key in ("overrides", "scenario"):
            d.pop(key, None)
        d["task"] = params.string("task", settings.default_task)
        d["task_overrides"] = sc.object_type(settings).plant_overrides()
        super().__init__(Config.from_dict(d), rng, rate_hz)


class ManipulationEstimatorNode:
    INPUTS = {"sensors": B1Z1_SENSORS, "plan": OBJECT_PLAN}
    OUTPUTS = {"estimate": B1Z1_ESTIMATE}
    STAMP_FROM = "sensors"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        from robot_stack.estimation import FloatingBaseEstimator

        sc, settings = _scenario_of(params)
        self.source = params.string("state_source", "ground_truth", choices=("ground_truth", "estimator"))
        self.obj = sc.object_type(settings)
        self.filter = self.obj.acceleration_filter()
        self.meas = self.obj.measurement(list(self.obj.input_names))
        self.rest = self.obj.rest_input()
        self.estimator = None
        self.schedule = None   # walking: the gait's contact schedule (the stance feet's leg kinematics only)
        gait = load_gait(settings.walking, settings.ocp.T_s / settings.ocp.N)
        if gait.walks:
            self.schedule = ContactSchedule(gait)
            self.schedule.start(settings.walking.start_s)
            if np.isfinite(settings.walking.stop_s):
                self.schedule.stop(settings.walking.stop_s)
        if self.source == "estimator":
            self.estimator = FloatingBaseEstimator.from_config(estimator_config(self.schedule is not None))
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
            if self.schedule is not None:
                data = {**data, "stance_mask": self.schedule.stance(ts)}
            est = self.estimator.step(ts, data)   # the decoded float64 fields, read as they are
            q, v = est["q"], est["v"]
        else:
            q, v = np.array(data["q_pin"]), np.array(data["v_pin"])
        plan = inputs.get("plan")
        if plan is None:
            u_obj = self.rest
        else:
            p = plan.data
            u_obj = applied_input(np.asarray(p["u"]), float(p["t0"][0]), float(p["dt"][0]), ts, self.rest)
        sample = self.meas.measure(ts, self.obj.acceleration_of_interest(acc), np.concatenate([obj_q, obj_v]), u_obj)
        self._y = float(sample.y[0])
        return {"estimate": {"q": q, "v": v, "object_q": obj_q, "object_v": obj_v, "object_acc": acc,
                             "error_z": sample.z, "error_y": sample.y}}

    def scalars(self) -> dict[str, float]:
        return {"error_y": self._y, "rejected_readings": float(self.rejected)}


class ManipulationMpcNode:
    INPUTS = {"estimate": B1Z1_ESTIMATE}
    OUTPUTS = {"plan": OBJECT_PLAN}
    STAMP_FROM = "estimate"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        sc, settings, self.controller = node_controller(params)
        self.error_model = self.controller.error_model
        self.k = np.asarray(self.controller.k0, float)
        self.obj = sc.object_type(settings)
        q0 = self.obj.start_configuration()
        self.planner = ObjectPlanner(self.obj, self.error_model, q0, solver_options(settings))
        self.planner.walking = make_walking(settings, self.planner, q0)   # None: standing
        self.odometry = self.planner.walking is not None and settings.closed_loop.state_source == "estimator"
        self.adapter = make_adapter(settings, self.controller)
        self.settle_s = settings.closed_loop.settle_s
        self.rest = self.obj.rest_input()
        self.prepare_after_publish = params.string("prepare", "with_measurement",
                                                   choices=("with_measurement", "after_publish")) == "after_publish"
        self.period_s = 1.0 / rate_hz
        self._anchored = False
        self._last_plan: tuple[np.ndarray, float] | None = None   # (u, t0) of the previous plan
        self._last_state: tuple[float, np.ndarray, np.ndarray] | None = None   # (ts, q, v) of this tick
        n_ref = self.planner.ocp.nx - 12
        nq = self.obj.n_object_q
        self._object_keys = [(f"object_q_{i}", f"object_v_{i}") for i in range(nq)]
        self._ref_keys = [f"object_ref_{i}" for i in range(n_ref)]
        self._force_keys = [(f"f_ee_plan_{a}", f"f_ee_applied_{a}") for a in "xyz"]
        self._z_keys = [f"error_z{i}" for i in range(self.error_model.input_dim)]
        self._k_keys = [f"k_{i}" for i in range(self.k.size)]
        self._scalar_names = ([p[0] for p in self._object_keys] + [p[1] for p in self._object_keys]
                              + self._ref_keys + [p[0] for p in self._force_keys] + [p[1] for p in self._force_keys]
                              + ["error_y", "e_pred", "rti_ms", "prep_ms", "feedback_ms", "qp_iterations", "plan_ok",
                                 "base_plan_z", "state_t"] + self._z_keys + self._k_keys)
        self._s: dict[str, float] = dict.fromkeys(self._scalar_names, np.nan)
        # Before the node reports ready: the OCP converged at the start posture, so that the
        # first real-time tick is a warm RTI step (~4 QP iterations) and not a cold one (~35).
        self.warm_up_plan = self.planner.warm_up_at_start(q0, self.k)

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        msg = inputs.get("estimate")
        if msg is None:
            self._last_state = None
            return {}
        ts = float(msg.stamp_s)  # the time the state was measured (plan x[0])
        data = msg.data
        q, v = np.asarray(data["q"]), np.asarray(data["v"])
        obj_q, obj_v = np.asarray(data["object_q"]), np.asarray(data["object_v"])
        if not self._anchored:
            self.planner.set_origin(q, v, obj_q)
            self._anchored = True
        z, y = np.asarray(data["error_z"]), np.asarray(data["error_y"])
        if self.controller.adapt and ts >= self.settle_s:
            self.adapter.update(z, y)
            self.k = self.adapter.stacked_mean()
        f_now = self.rest if self._last_plan is None else applied_input(
            self._last_plan[0], self._last_plan[1], self.planner.dt, ts, self.rest)
        solve = self.planner.feedback if self.prepare_after_publish else self.planner.step
        if self.odometry:   # the object in the estimate's odometry frame (ManipulatedObject.odometry_frame_state)
            obj_q, obj_v = self.obj.odometry_frame_state(obj_q, obj_v, q, v)
        plan, ref = solve(ts, q, v, obj_q, obj_v, self.k)
        self._last_plan = (plan.u, ts)
        self._last_state = (ts, q, v)
        s = self._s
        for (kq, kv), a, b in zip(self._object_keys, obj_q, obj_v):
            s[kq], s[kv] = float(a), float(b)
        for key, r in zip(self._ref_keys, ref[0, 12:]):
            s[key] = float(r)
        f_plan = plan.u[0, IDX_EE_FORCE]
        for (kp, ka), fp, fa in zip(self._force_keys, f_plan, f_now):
            s[kp], s[ka] = float(fp), float(fa)
        for key, zi in zip(self._z_keys, z):
            s[key] = float(zi)
        s["error_y"] = float(y[0])
        s["e_pred"] = error_mean(self.error_model, z, self.k)
        s["rti_ms"], s["plan_ok"], s["base_plan_z"] = plan.total_ms, float(plan.status == "ok"), plan.x[1, 2]
        s["prep_ms"], s["feedback_ms"] = plan.preparation_ms, plan.feedback_ms
        s["qp_iterations"] = float(plan.qp_iterations)
        s["state_t"] = ts
        for key, k in zip(self._k_keys, self.k):
            s[key] = float(k)
        walking = self.planner.walking
        return {"plan": {"t0": np.array([ts]), "dt": np.array([self.planner.dt]), "x": plan.x, "u": plan.u,
                         "k": self.k, "footholds": _NO_FOOTHOLDS if walking is None else walking.footholds.reshape(-1)}}

    def after_publish(self, t: float) -> None:
        """With `prepare = after_publish`: prepare the next tick's QP now that the plan is out."""
        if not self.prepare_after_publish or self._last_state is None:
            return
        ts, q, v = self._last_state
        self.planner.prepare_next(ts + self.period_s, q, v, self.k)

    def scalars(self) -> dict[str, float]:
        return self._s


class ManipulationWbcNode:
    INPUTS = {"estimate": B1Z1_ESTIMATE, "plan": OBJECT_PLAN}
    OUTPUTS = {"tau": B1Z1_TAU}
    STAMP_FROM = "estimate"

    def __init__(self, params: Config, rng: np.random.Generator, rate_hz: float) -> None:
        sc, settings, controller = node_controller(params)
        self.error_model = controller.error_model
        self.wbc = make_wbc(settings)
        self.obj = sc.object_type(settings)
        q0 = self.obj.start_configuration()
        self.arm_q0 = self.wbc.hold_plan(0.0, q0).arm_q.copy()
        self._wplan = None   # the WholeBodyPlan refilled every tick (whole_body_plan's out)
        model = self.wbc.model
        self._foot_ids = foot_frame_ids(model)
        self._fk_data = model.createData()
        # walking: the same schedule as the MPC's (a function of the clock), swing curves to its footholds
        self.walking = walking_at(settings, model, self._foot_ids, q0, settings.ocp.T_s / settings.ocp.N, 0.0)
        # QP solves at the start posture before the run, then forgotten (WholeBodyController.warm_up)
        self.wbc.warm_up(q0, params.integer("warm_up_ticks", 20, min=0))
        self.estimate_hold_s = params.number("estimate_hold_s", 0.05, min=0.0)
        self._last_estimate: tuple[float, np.ndarray, np.ndarray] | None = None   # (tick t, q, v)
        self.estimate_hold_active = False

    def step(self, t: float, inputs: dict[str, Message]) -> dict[str, dict[str, np.ndarray]]:
        est = inputs.get("estimate")
        if est is None:
            # on the last estimate, for at most estimate_hold_s
            last = self._last_estimate
            self.estimate_hold_active = last is not None and t - last[0] <= self.estimate_hold_s + 1e-9
            if not self.estimate_hold_active:
                return {}
            q, v = last[1], last[2]
        else:
            self.estimate_hold_active = False
            q, v = np.asarray(est.data["q"]), np.asarray(est.data["v"])
            self._last_estimate = (t, q, v)
        plan = inputs.get("plan")
        wplan = None
        if plan is not None:
            p = plan.data
            wplan = self._wplan = whole_body_plan(p["x"], p["u"], float(p["t0"][0]), float(p["dt"][0]), t, self.obj,
                                                  self.error_model, p["k"], *self.obj.arm_reference(q, v, self.arm_q0),
                                                  out=self._wplan)
            if self.walking is not None:
                if p["footholds"].size == 12:
                    self.walking.footholds = np.asarray(p["footholds"], float).reshape(4, 3)
                apply_gait(wplan, self.walking, t, feet_positions(self.wbc.model, self._fk_data, self._foot_ids, q))
        return {"tau": {"tau": self.wbc.step(t, q, v, wplan)}}

    def scalars(self) -> dict[str, float]:
        st = self.wbc.status
        sc = self.wbc.self_collision
        return {"solve_ms": 1e3 * st.timings.solve, "wbc_ms": 1e3 * st.timings.total,
                "build_ms": 1e3 * st.timings.build, "qp_iterations": float(st.qp_iterations),
                "collision_rows": float(np.sum(sc.active_pairs >= 0)) if sc is not None else 0.0,
                "qp": float(st.mode == "qp"), "fallback_ticks": float(self.wbc.fallback_ticks),
                "estimate_hold_active": float(self.estimate_hold_active),
                "stance_feet": float(np.sum(self._wplan.stance)) if self._wplan is not None else 4.0}
