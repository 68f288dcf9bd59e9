"""The lockstep closed loop of a B1 + Z1 manipulation scenario: plant 1 kHz, RTI MPC 70 Hz,
whole-body QP 400 Hz, in one process on simulated time.

Every plant period: the plant steps; the object's acceleration filter takes its measured
state; the robot state is the plant's truth or the FloatingBaseEstimator's on the noisy IMU
and encoders (`closed_loop.state_source`); the object's state is always the noisy sensors'.
On an MPC tick: the error sample y = a_hat - f_n(x_o, u_o) at the object input the newest
plan applies now goes to the Kalman adapter (after settle_s), its K to the MPC, then one RTI
step. On a WBC tick: the plan interpolated at t becomes a WholeBodyPlan and the QP's torques
go to the plant. The run stops early if the base height leaves its start by four fall
tolerances.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from robot_stack.config import repo_configs_dir
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.mpc import SolverOptions
from robot_stack.scenarios.b1_z1.loop_log import LoopLog
from robot_stack.scenarios.b1_z1.object_model import ManipulatedObject
from robot_stack.scenarios.b1_z1.planner import ObjectPlanner
from robot_stack.scenarios.b1_z1.gait_log import GaitRecorder
from robot_stack.scenarios.b1_z1.heading_frame import yaw_of_quaternion_xyzw
from robot_stack.scenarios.b1_z1.rigid_body import IDX_EE_FORCE, base_vector, interpolate
from robot_stack.scenarios.b1_z1 import joint_limits as jl
from robot_stack.scenarios.b1_z1.settings import B1Z1ScenarioSettings
from robot_stack.scenarios.b1_z1.walking import feet_positions, make_walking
from robot_stack.wbc import WholeBodyController, WholeBodyPlan
from robot_stack.wbc.plan import FOOT_NAMES

TOOL_FRAME = "tool_point"


@dataclass(frozen=True)
class Controller:
    """The MPC's error model e(z; K), its initial coefficients and whether K adapts online."""

    name: str
    error_model: ErrorModel
    k0: np.ndarray
    adapt: bool


def error_mean(model: ErrorModel, z: np.ndarray, k: np.ndarray) -> float:
    """e(z; K) of a single-output model with coefficients k: phi(z) . K."""
    phi = model.components[0].features.numpy(np.asarray(z, float).reshape(1, -1)).reshape(-1)
    return float(phi @ np.asarray(k, float)[: phi.size])


def make_wbc(settings: B1Z1ScenarioSettings) -> WholeBodyController:
    """The whole-body QP with the scenario's [wbc] overrides of configs/wbc/b1_z1.toml."""
    return WholeBodyController.from_config_file(overrides=list(settings.wbc.overrides))


# ErrorModel.info key: the variance of measured minus true error y on the model's training data
NOISE_VAR_INFO = "measurement_noise_var"


def kalman_sigma_r(settings: B1Z1ScenarioSettings, error_model: ErrorModel) -> float | None:
    """The Kalman filter's measurement variance of y per [adaptation] sigma_r_mode: the training
    data's true noise variance (the model's info[NOISE_VAR_INFO]), None (estimated online by
    the adapter) or the fixed sigma_r."""
    a = settings.adaptation
    if a.sigma_r_mode == "fixed":
        return a.sigma_r
    if a.sigma_r_mode == "estimated":
        return None
    var = error_model.info.get(NOISE_VAR_INFO)
    if var is None or not math.isfinite(float(var)) or float(var) <= 0:
        raise ValueError(f"sigma_r_mode 'true_variance': the {error_model.method} model has no positive "
                         f"{NOISE_VAR_INFO} of its training data (got {var!r}); recollect its tasks "
                         "(robot-stack collect) or set adaptation.sigma_r_mode")
    return float(var)


def make_adapter(settings: B1Z1ScenarioSettings, controller: Controller) -> KalmanAdapter | None:
    """The Kalman adapter of K with the scenario's [adaptation] tuning (variances); None for a
    controller that does not adapt."""
    if not controller.adapt:
        return None
    a = settings.adaptation
    gate = a.innovation_gate_std   # 0: no gate
    return KalmanAdapter(controller.error_model, sigma_q=a.sigma_q, sigma_r=kalman_sigma_r(settings, controller.error_model),
                         init_batch=a.sigma_r_batch, innovation_gate=gate if gate > 0 else math.inf,
                         inflation_level=a.inflation_level or None)


def estimator_config(walking: bool):
    """configs/estimation/b1_z1_base.toml; walking, with the stance feet from the gait's schedule
    (contact.rule "input": only feet in stance give leg-kinematics measurements)."""
    from robot_stack.config import Config

    cfg = Config.load(repo_configs_dir() / "estimation" / "b1_z1_base.toml")
    return cfg.with_overrides(['base_estimator.contact.rule="input"']) if walking else cfg


def solver_options(settings: B1Z1ScenarioSettings) -> SolverOptions:
    """The RTI solver's options from the [solver] table."""
    return SolverOptions.from_config(settings.solver)


def whole_body_plan(plan_x: np.ndarray, plan_u: np.ndarray, plan_t: float, dt: float, t: float,
                    obj: ManipulatedObject, error_model: ErrorModel, k: np.ndarray, arm_q: np.ndarray,
                    arm_v: np.ndarray | None = None, out: WholeBodyPlan | None = None) -> WholeBodyPlan:
    """The MPC plan (knots every dt s from plan_t) interpolated at t as the WBC's WholeBodyPlan:
    base pose / velocity, finite-difference base acceleration, foot forces, the object's
    end-effector target and -f_ee on the robot; the arm joints' reference (arm_q, arm_v).
    With `out` (a plan this function made before) its fields are written in place and it is
    returned: a 400 Hz caller builds no new plan a tick (its arrays are views into its packed
    parameter vector, which the WBC then reads without copying)."""
    s = (t - plan_t) / dt
    xs, us = interpolate(plan_x, s), interpolate(plan_u, s)
    x_next = interpolate(plan_x, s + 1.0)
    acc_base = (x_next[6:12] - xs[6:12]) / dt
    quat_xyzw = pin.Quaternion(pin.exp3(xs[3:6])).coeffs()
    ee = obj.end_effector_target(xs, us, error_model, k)
    if out is None:
        return WholeBodyPlan(stamp=plan_t, base_pos_world=xs[0:3], base_quat_xyzw=quat_xyzw,
                             base_vel_world=xs[6:12], base_acc_world=acc_base, arm_q=np.array(arm_q, float),
                             arm_v=np.zeros(6) if arm_v is None else np.array(arm_v, float),
                             contact_forces_world=us[0:12].reshape(4, 3), ee_force_on_robot_world=-ee.force_on_object,
                             ee_pos_world=ee.pos, ee_vel_world=ee.vel, ee_acc_world=ee.acc)
    out.stamp = plan_t
    out.base_pos_world[:] = xs[0:3]
    out.base_quat_xyzw[:] = quat_xyzw
    out.base_vel_world[:] = xs[6:12]
    out.base_acc_world[:] = acc_base
    out.arm_q[:] = arm_q
    out.arm_v[:] = 0.0 if arm_v is None else arm_v
    out.contact_forces_world[:] = us[0:12].reshape(4, 3)
    np.negative(ee.force_on_object, out=out.ee_force_on_robot_world)
    out.ee_pos_world[:] = ee.pos
    out.ee_vel_world[:] = ee.vel
    out.ee_acc_world[:] = ee.acc
    return out


def apply_gait(plan: WholeBodyPlan, walking, t: float, feet_now: np.ndarray) -> np.ndarray:
    """The gait's part of a WholeBodyPlan at t (s), in place: the schedule's stance (returned,
    (4,) bool), the swing feet's targets (walking.Walking.swing_targets from the measured feet
    (4, 3) m) and no force planned on a swing foot."""
    stance, pos, vel, acc = walking.swing_targets(t, feet_now)
    plan.stance = stance
    plan.contact_forces_world[~stance] = 0.0
    plan.foot_pos_world, plan.foot_vel_world, plan.foot_acc_world = pos, vel, acc
    return stance


def applied_input(plan_u: np.ndarray | None, plan_t: float, dt: float, t: float, rest: np.ndarray) -> np.ndarray:
    """The gripper force (N) the plan applies at t (linear between its knots), `rest` without a plan."""
    return rest if plan_u is None else interpolate(plan_u, (t - plan_t) / dt)[IDX_EE_FORCE]


class ManipulationLoop:
    """One lockstep run: the plant, the object, the planner, the WBC, the adapter and the estimator."""

    def __init__(self, settings: B1Z1ScenarioSettings, object_type: type[ManipulatedObject], task: str,
                 controller: Controller, seed: int = 0, phase: str = "run", task_overrides: dict | None = None) -> None:
        """The plant of `task` (noise seed `seed`, `task_overrides` merged over the object's own),
        the object in `phase` ("run" or "collect"), the MPC warmed up at the plant's start."""
        from sim_bridge.plant import Plant  # heavy (MuJoCo)

        self.timing = settings.closed_loop
        self.settings = settings
        self.controller = controller
        probe = object_type(settings, phase)
        self.plant = Plant(task, seed=seed, **{**probe.plant_overrides(), **(task_overrides or {})})
        self.out0 = self.plant.step(0.0, {})
        q, v = self.out0["ground_truth"]["q_pin"].copy(), self.out0["ground_truth"]["v_pin"].copy()
        self.q0 = q
        self.object = object_type(settings, phase, q0=q)
        self.wbc = make_wbc(settings)
        self.arm_q0 = self.wbc.hold_plan(0.0, q).arm_q.copy()
        self.planner = ObjectPlanner(self.object, controller.error_model, q, solver_options(settings))
        self.planner.warm_up_at_start(q, np.asarray(controller.k0, float))   # as the MPC node does
        self.planner.set_origin(q, v, self.out0["sensors"]["object_q"])
        self.walking = make_walking(settings, self.planner, q)   # None: standing
        self.planner.walking = self.walking
        self.gait_recorder = None   # a walking run's GaitLog rows (every WBC tick)
        if self.walking is not None:
            from sim_bridge.foot_contacts import FootContacts

            self.gait_recorder = GaitRecorder()
            self._foot_contacts = FootContacts(self.plant.model, FOOT_NAMES)   # MuJoCo's foot bodies
            self._gait_data = self.planner.model.createData()
        self.adapter = make_adapter(settings, controller)
        self.planner.attach_adapter(self.adapter)   # a cautious row's P: the adapter's
        self.estimator = None
        if self.timing.state_source == "estimator":
            from robot_stack.estimation import FloatingBaseEstimator

            self.estimator = FloatingBaseEstimator.from_config(estimator_config(self.walking is not None))
        self._tool_id = self.planner.model.getFrameId(TOOL_FRAME)
        self._fk_data = self.planner.model.createData()

    def run(self, duration_s: float, say=None) -> LoopLog:
        """Run for duration_s (s) of simulated time; `say` gets a progress line every simulated second."""
        say = say or (lambda s: None)
        tm, obj, planner, wbc, plant = self.timing, self.object, self.planner, self.wbc, self.plant
        em = self.controller.error_model
        acc_filter = obj.acceleration_filter()
        meas = obj.measurement(list(em.input_names))
        meas_true = obj.measurement(list(em.input_names))   # y at the plant's true object state (LoopLog.y_true)
        rest = obj.rest_input()
        k = np.asarray(self.controller.k0, float).copy()
        out = self.out0
        base_z0 = out["ground_truth"]["q_pin"][2]
        mpc_period, wbc_period = 1.0 / tm.mpc_rate_hz, 1.0 / tm.wbc_rate_hz
        n_steps = int(round(duration_s / plant.dt))
        next_mpc, next_wbc = 0.0, 0.0
        plan, plan_t = None, 0.0
        wplan = None   # the WBC's plan, refilled every WBC tick
        rows = _Rows()
        fell = False
        wall0 = time.perf_counter()
        for step in range(n_steps + 1):
            t = step * plant.dt
            if step > 0:
                out = plant.step(t, {})
            sens, gt = out["sensors"], out["ground_truth"]
            obj_q, obj_v = sens["object_q"], sens["object_v"]
            a_hat = obj.acceleration_of_interest(acc_filter.update(t, obj_q, obj_v).acceleration)
            if self.estimator is not None:
                if self.walking is not None:   # leg kinematics from the schedule's stance feet only
                    sens = {**sens, "stance_mask": self.walking.schedule.stance(t)}
                est = self.estimator.step(t, sens)
                q, v = est["q"], est["v"]
            else:
                q, v = gt["q_pin"], gt["v_pin"]
            if t + 1e-9 >= next_mpc:
                next_mpc += mpc_period
                f_now = applied_input(None if plan is None else plan.u, plan_t, planner.dt, t, rest)
                sample = meas.measure(t, a_hat, np.concatenate([obj_q, obj_v]), f_now)
                if self.controller.adapt and t >= tm.settle_s:
                    self.adapter.update(sample.z, sample.y)
                    k = self.adapter.stacked_mean()
                mpc_q, mpc_v = obj_q, obj_v
                if self.walking is not None and self.estimator is not None:   # the estimate's odometry frame
                    mpc_q, mpc_v = obj.odometry_frame_state(obj_q, obj_v, q, v)
                plan, ref = planner.step(t, q, v, mpc_q, mpc_v, k)
                plan_t = t
                true = meas_true.measure(t, obj.acceleration_of_interest(gt["object_acc"]),
                                         np.concatenate([gt["object_q"], gt["object_v"]]), f_now)
                logged = sens if mpc_q is obj_q else {**sens, "object_q": mpc_q, "object_v": mpc_v}   # as the MPC saw it
                rows.add(self, t, logged, gt, plan, ref, sample, k, f_now, float(true.y[0]))
                if abs(gt["q_pin"][2] - base_z0) > 4 * tm.fall_height_tolerance_m:
                    say(f"t={t:.2f}s: the robot fell (base height {gt['q_pin'][2]:.3f} m); stopping")
                    fell = True
                    break
            if t + 1e-9 >= next_wbc:
                next_wbc += wbc_period
                q_w = gt["q_pin"] if self.estimator is None else q
                v_w = gt["v_pin"] if self.estimator is None else v
                wplan = whole_body_plan(plan.x, plan.u, plan_t, planner.dt, t, obj, em, k,
                                        *obj.arm_reference(q_w, v_w, self.arm_q0), out=wplan)
                stance = None
                if self.walking is not None:
                    stance = apply_gait(wplan, self.walking, t, feet_positions(planner.model, self._fk_data,
                                                                               planner.foot_ids, q_w))
                out = plant.step(t, {"tau": wbc.step(t, q_w, v_w, wplan)})
                if stance is not None:
                    self._record_gait(t, out["ground_truth"], stance)
            if step % 1000 == 0 and step > 0:
                say(f"t={t:.1f}s object={np.round(sens['object_q'], 3).tolist()} "
                    f"ref={np.round(rows.ref[-1][:obj.n_object_q], 3).tolist()} base z={gt['q_pin'][2]:.3f} "
                    f"K={np.round(k, 2).tolist()} wall={time.perf_counter() - wall0:.1f}s")
        limits = getattr(obj, "joint_limits", None)
        log = rows.log(base_z0, fell, wbc.fallback_ticks, out["ground_truth"]["q_pin"].copy(),
                       None if limits is None else limits.tau_max.copy())
        log.gait = None if self.gait_recorder is None else self.gait_recorder.log()
        return log

    def _record_gait(self, t: float, gt: dict, stance: np.ndarray) -> None:
        """One GaitLog row after the plant's step at t: the true base, MuJoCo's foot contacts."""
        q, v = gt["q_pin"], gt["v_pin"]
        reading = self._foot_contacts.measure(self.plant.data)
        feet = feet_positions(self.planner.model, self._gait_data, self.planner.foot_ids, q)
        self.gait_recorder.add(t, base_vector(q, v), yaw_of_quaternion_xyzw(q[3:7]), float(self.planner.x_ref_base[2]),
                               stance, reading.contact, reading.slip_m_s, feet[:, 2])

    def grasp_error(self, q_true: np.ndarray, object_q_true: np.ndarray) -> float:
        """|tool point - the object's grasp point| (m) at the true state."""
        model, data = self.planner.model, self._fk_data
        pin.framesForwardKinematics(model, data, q_true)
        return float(np.linalg.norm(data.oMf[self._tool_id].translation - self.object.grasp_point(object_q_true)))


class _Rows:
    """The per-tick rows of a LoopLog while the loop runs."""

    def __init__(self) -> None:
        self.t, self.oq, self.ov, self.oq_true, self.ref, self.f_plan, self.f_now = [], [], [], [], [], [], []
        self.zb, self.k, self.y, self.z, self.e, self.ms, self.d, self.g, self.bz, self.tau = ([] for _ in range(10))
        self.y_true: list[float] = []
        self.statuses: list[str] = []

    def add(self, loop: ManipulationLoop, t, sens, gt, plan, ref, sample, k, f_now, y_true: float) -> None:
        em = loop.controller.error_model
        self.t.append(t)
        self.oq.append(np.array(sens["object_q"], float))
        self.ov.append(np.array(sens["object_v"], float))
        self.oq_true.append(np.array(gt["object_q"], float))
        self.ref.append(ref[0, 12:].copy())
        self.f_plan.append(plan.u[0, IDX_EE_FORCE].copy())
        self.f_now.append(np.array(f_now, float))
        self.zb.append(float(gt["q_pin"][2]))
        self.k.append(k.copy())
        self.y.append(float(sample.y[0]))
        self.y_true.append(y_true)
        self.z.append(sample.z.copy())
        self.e.append(error_mean(em, sample.z, k))
        self.ms.append(plan.total_ms)
        self.d.append(float(gt["disturbance"][0]) if gt["disturbance"].size else 0.0)
        self.g.append(loop.grasp_error(gt["q_pin"], gt["object_q"]))
        self.bz.append(float(plan.x[1, 2]))
        params = loop.planner.stage_parameters
        if params is not None and all(name in params for name in jl.TORQUE_PARAMETERS):
            self.tau.append(jl.joint_torques_numpy(plan.u[0], params))
        self.statuses.append(plan.status)

    def log(self, base_z0: float, fell: bool, fallbacks: int, q_final: np.ndarray,
            tau_max: np.ndarray | None) -> LoopLog:
        return LoopLog(t_s=np.array(self.t), object_q=np.array(self.oq), object_v=np.array(self.ov),
                       object_q_true=np.array(self.oq_true), object_ref=np.array(self.ref),
                       f_ee_plan_n=np.array(self.f_plan), f_ee_applied_n=np.array(self.f_now),
                       base_height_m=np.array(self.zb), base_height0_m=float(base_z0), k=np.array(self.k),
                       y=np.array(self.y), z=np.array(self.z), e_pred=np.array(self.e), rti_ms=np.array(self.ms),
                       disturbance=np.array(self.d), grasp_error_m=np.array(self.g),
                       base_plan_height_m=np.array(self.bz), statuses=self.statuses,
                       wbc_fallback_ticks=int(fallbacks), fell=fell,
                       tau_plan=np.array(self.tau) if self.tau else None, tau_max=tau_max, q_final=q_final,
                       y_true=np.array(self.y_true))
