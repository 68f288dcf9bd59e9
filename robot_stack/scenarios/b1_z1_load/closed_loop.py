"""The lockstep closed loop: plant 1 kHz, MPC (RTI) 70 Hz, whole-body QP 400 Hz, in one process.

Per physics tick (1 ms): the plant advances; the load's acceleration filter takes the
measured load position and velocity. On an MPC tick: the error sample y = a_hat - f_n
(f_n with the f_ee the plan applies now) goes to the Kalman adapter, its K to the MPC
(`set_parameter("K")`), then one RTI step from the measured state. On a WBC tick: the
plan interpolated at t becomes a WholeBodyPlan and the QP gives the torques.
Robot state: the plant's ground truth (`state_source = "ground_truth"`) or the
FloatingBaseEstimator on the noisy IMU/encoders (`"estimator"`); the load state is
always the noisy `object_q`, `object_v` sensors.
"""

from __future__ import annotations

import math

import time
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.models import robot
from robot_stack.models.object_models import PointMassLoad
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.scenarios.b1_z1_load import joint_limits as jl
from robot_stack.scenarios.b1_z1_load import mpc_model as mm
from robot_stack.wbc import WholeBodyController, WholeBodyPlan
from robot_stack.wbc.plan import FOOT_NAMES


def scenario_config(overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """configs/scenarios/b1_z1_load.toml with `--set` overrides."""
    return Config.load(repo_configs_dir() / "scenarios" / "b1_z1_load.toml").with_overrides(list(overrides))


def rigid_body(model: pin.Model, q: np.ndarray) -> tuple[mm.RigidBody, np.ndarray]:
    """Mass, composite inertia about the CoM (world axes) and CoM - base origin (world), at q."""
    data = model.createData()
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = pin.centerOfMass(model, data, q)
    return mm.RigidBody(float(data.Ig.mass), np.array(data.Ig.inertia)), com - q[0:3]


def height_reference(cfg: Config, t: np.ndarray, key: str = "height_reference") -> np.ndarray:
    """Piecewise-constant load offset (m) from its initial position, [closed_loop].<key> rows
    [start time s, offset m]: height_reference (world z) or lateral_reference (world y)."""
    rows = cfg.table("closed_loop").get(key, type=list)
    if not rows or any(not isinstance(r, list) or len(r) != 2 for r in rows):
        raise ValueError(f"closed_loop.{key} must be a non-empty list of [start time s, offset m] rows")
    starts = np.array([float(r[0]) for r in rows])
    dz = np.array([float(r[1]) for r in rows])
    idx = np.searchsorted(starts, np.asarray(t, float), side="right") - 1
    return dz[np.clip(idx, 0, len(dz) - 1)]


@dataclass
class LoopResult:
    """Logged closed loop (arrays per MPC tick unless noted)."""

    t: np.ndarray
    load_pos: np.ndarray          # (n, 3) m, measured
    load_vel: np.ndarray          # (n, 3) m/s
    load_ref: np.ndarray          # (n, 3) m
    f_ee: np.ndarray              # (n, 3) N applied plan input
    base_height: np.ndarray       # (n,) m, true
    base_height0: float
    k: np.ndarray                 # (n, n_parameters)
    y: np.ndarray                 # (n,) measured error m/s^2
    z: np.ndarray                 # (n, d) error-model inputs
    e_pred: np.ndarray            # (n,) the model's prediction at z with the current K
    rti_ms: np.ndarray            # (n,) preparation + feedback
    statuses: list[str] = field(default_factory=list)
    wbc_fallbacks: int = 0
    true_disturbance: np.ndarray | None = None  # (n,) N
    base_plan_height: np.ndarray | None = None  # (n,) m, the plan's base height one stage ahead
    tau_plan: np.ndarray | None = None          # (n, 18) N m, joint_limits.joint_torques of the applied plan input
    tau_max: np.ndarray | None = None           # (18,) N m, the MPC's torque bounds (None: no limit rows)


class LoadMpc:
    """The RTI solver of the load OCP with the per-tick parameters (feet, CoM, references)."""

    def __init__(self, cfg: Config, body: mm.RigidBody, error_model: ErrorModel,
                 limits: jl.JointLimits | None = None) -> None:
        self.cfg = cfg
        self.ocp = mm.build_ocp(cfg, body, error_model, limits)
        self.solver = RTISolver(self.ocp, SolverOptions.from_config(cfg.table("solver")))
        self.error_model = error_model
        self.dt = self.ocp.T / self.ocp.N

    def step(self, x0: np.ndarray, feet: np.ndarray, com_offset: np.ndarray,
             x_ref_stages: np.ndarray, k: np.ndarray, extra: dict[str, np.ndarray] | None = None):
        """One RTI step from x0 with feet (12,), com_offset (3,), x_ref (N+1, 18), K and any
        further parameter blocks in `extra` (the torque map); the Plan."""
        self.set_parameters(feet, com_offset, x_ref_stages, k, extra)
        return self.solver.step(x0)

    def converge(self, x0: np.ndarray, feet: np.ndarray, com_offset: np.ndarray,
                 x_ref_stages: np.ndarray, k: np.ndarray, extra: dict[str, np.ndarray] | None = None):
        """The same parameters as `step`, then full SQP to convergence from x0 (no shift): a
        warm iterate for the first RTI step. The Plan."""
        self.set_parameters(feet, com_offset, x_ref_stages, k, extra)
        return self.solver.solve_to_convergence(x0)

    def set_parameters(self, feet: np.ndarray, com_offset: np.ndarray, x_ref_stages: np.ndarray,
                       k: np.ndarray, extra: dict[str, np.ndarray] | None = None) -> None:
        """The per-tick parameter blocks of the OCP (see `step`)."""
        s = self.solver
        for name, value in (extra or {}).items():
            s.set_parameter(name, value)
        s.set_parameter("feet", feet)
        s.set_parameter("com_offset", com_offset)
        s.set_parameter("x_ref", x_ref_stages)
        s.set_parameter("K", k)


def interpolate(traj: np.ndarray, s: float) -> np.ndarray:
    """Linear interpolation of rows of traj at fractional index s (clamped)."""
    s = min(max(s, 0.0), traj.shape[0] - 1.0)
    i = min(int(s), traj.shape[0] - 2)
    a = s - i
    return (1.0 - a) * traj[i] + a * traj[i + 1]


def foot_frame_ids(model: pin.Model) -> list[int]:
    """The Pinocchio frame ids of the four feet (FOOT_NAMES order; the body frame where one exists)."""
    return [model.getFrameId(n, pin.FrameType.BODY) if model.existFrame(n, pin.FrameType.BODY)
            else model.getFrameId(n) for n in FOOT_NAMES]


def mpc_state(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, load_pos: np.ndarray,
              load_vel: np.ndarray, foot_ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (18,), feet (12,) world, com_offset (3,)) from the Pinocchio state and the load's."""
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    x = np.concatenate([q[0:3], pin.log3(R), R @ v[0:3], R @ v[3:6], load_pos, load_vel])
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    feet = np.concatenate([data.oMf[i].translation for i in foot_ids])
    com = pin.centerOfMass(model, data, q, False)
    return x, feet, com - q[0:3]


class LoadObject:
    """The carried object as the loop and the runtime nodes see it (a door scenario swaps this).

    The load is a point mass (configs [model]): its MPC state is (p_o, v_o) (6, world), the
    plan's input on it is f_ee (N, world, `mm.IDX_EE_FORCE`), its acceleration is estimated
    by a ConstantAccelerationFilter on the measured position and velocity
    (configs/estimation/load_acceleration.toml), and the error sample is
    y = a_hat_z - f_n(x_o, f_ee)_z at z = the first `input_dim` of (p_o_z, v_o_z).
    """

    FILTER_CONFIG = "load_acceleration.toml"
    Z_ROWS = (2, 5)   # the error model's input locations in x_o: load height, vertical velocity
    OUTPUT_ROWS = (5,)  # the error acts on the vertical acceleration of x_o_dot = [v_o; v_o_dot]

    def __init__(self, cfg: Config) -> None:
        m_cfg = cfg.table("model")
        self.mass, self.g = m_cfg.positive("load_mass_kg"), m_cfg.positive("gravity_m_s2")

    def acceleration_filter(self) -> ConstantAccelerationFilter:
        est_cfg = Config.load(repo_configs_dir() / "estimation" / self.FILTER_CONFIG)
        return ConstantAccelerationFilter.from_config(est_cfg.table("filter"))

    def measurement(self, input_names: list[str]) -> ErrorMeasurement:
        """y = a_hat - f_n(x_o, f_ee) on the vertical row, z = the named locations (load height first)."""
        rows = list(self.Z_ROWS[:len(input_names)])
        return ErrorMeasurement(PointMassLoad(self.mass, [0.0, 0.0, -self.g]).function("dynamics"),
                                input_names=list(input_names), output_names=["load_acc_z"],
                                locations=lambda x, u: x[rows], output_rows=self.OUTPUT_ROWS)

    @staticmethod
    def acceleration_of_interest(a_hat: np.ndarray) -> list[float]:
        """The filtered accelerations that y compares with f_n (here the vertical one)."""
        return [float(a_hat[2])]

    def rest_input(self) -> np.ndarray:
        """f_ee (3,) N before any plan: the load's weight held."""
        return np.array([0.0, 0.0, self.mass * self.g])

    @staticmethod
    def applied_input(plan_u: np.ndarray | None, plan_t: float, dt: float, t: float, rest: np.ndarray) -> np.ndarray:
        """The object input (f_ee, N) the plan applies at t (linear between its knots), `rest` without a plan."""
        return rest if plan_u is None else interpolate(plan_u, (t - plan_t) / dt)[mm.IDX_EE_FORCE]


class LoadPlanner:
    """One RTI step per MPC tick from the robot's and the load's state: the MPC state, the
    feet and CoM parameters, the load reference (set-point changes of [closed_loop]) and K."""

    def __init__(self, cfg: Config, error_model: ErrorModel, q0: np.ndarray, v0: np.ndarray,
                 load_pos0: np.ndarray) -> None:
        """The OCP's rigid body (mass, inertia) from q0; the references from (q0, v0, load_pos0)
        until `set_origin` moves them."""
        self.cfg = cfg
        self.model = robot("b1_z1")
        self.data = self.model.createData()
        body, _ = rigid_body(self.model, q0)
        self.foot_ids = foot_frame_ids(self.model)
        b_cfg = cfg.table("bounds")
        self.limits = (jl.limits_from_config(b_cfg, self.model, q0) if b_cfg.get("joint_limits", True, type=bool)
                       else None)
        self.torque_map = jl.TorqueMap(self.model) if self.limits is not None else None
        self.torque_parameters: dict[str, np.ndarray] | None = None  # of the last step (torque rows' maps)
        self.mpc = LoadMpc(cfg, body, error_model, self.limits)
        self.dt = self.mpc.dt
        self.n_stages = self.mpc.ocp.N + 1
        self.horizon_t = np.arange(self.n_stages) * self.dt
        self.set_origin(q0, v0, load_pos0)

    def set_origin(self, q: np.ndarray, v: np.ndarray, load_pos: np.ndarray) -> None:
        """Reference = the base pose of q standing still, the load's set points offset from load_pos (m)."""
        self.load_pos0 = np.array(load_pos, float)
        x0, _, _ = mpc_state(self.model, self.data, q, v, self.load_pos0, np.zeros(3), self.foot_ids)
        self.x_ref_base = x0.copy()
        self.x_ref_base[6:12] = 0.0
        self.x_ref_base[15:18] = 0.0

    def reference(self, t: float) -> np.ndarray:
        """x_ref (N+1, 18) over the horizon from t: standing base, load at its offset reference."""
        ref = np.tile(self.x_ref_base, (self.n_stages, 1))
        ref[:, 13] = self.load_pos0[1] + height_reference(self.cfg, t + self.horizon_t, "lateral_reference")
        ref[:, 14] = self.load_pos0[2] + height_reference(self.cfg, t + self.horizon_t)
        return ref

    def step(self, t: float, q: np.ndarray, v: np.ndarray, load_pos: np.ndarray, load_vel: np.ndarray,
             k: np.ndarray):
        """(Plan, x_ref) of one RTI step at t from the state (Pinocchio q, v; load p_o, v_o) with K = k."""
        return self._solve(self.mpc.step, t, q, v, load_pos, load_vel, k)

    def start_object_state(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The object's MPC state (position m, velocity m/s) at the start posture q0: the load
        at the tool point (configs/scenes/b1_z1_load.toml), at rest."""
        pin.framesForwardKinematics(self.model, self.data, q0)
        return self.data.oMf[self.model.getFrameId(jl.EE_FRAME)].translation.copy(), np.zeros(3)

    def warm_up_at_start(self, q0: np.ndarray, k: np.ndarray):
        """Re-anchor at the start posture q0 (at rest, the object at `start_object_state`) and
        solve the OCP there to convergence (no shift): the Plan. Run before the first tick
        (a cold first RTI step takes ~35 QP iterations, a warm one ~4); the caller re-anchors
        at the first measured state (`set_origin`)."""
        v0 = np.zeros(self.model.nv)
        obj_q, obj_v = self.start_object_state(q0)
        self.set_origin(q0, v0, obj_q)
        return self._solve(self.mpc.converge, 0.0, q0, v0, obj_q, obj_v, k)[0]

    def _solve(self, solve, t, q, v, load_pos, load_vel, k):
        x0, feet, com_off = mpc_state(self.model, self.data, q, v, load_pos, load_vel, self.foot_ids)
        ref = self.reference(t)
        if self.torque_map is not None:  # the joint-torque rows' maps at this q (joint_limits.TorqueMap)
            self.torque_parameters = self.torque_map.parameters(q)
            self.torque_parameters["base_pose0"] = self.x_ref_base[0:6]
        return solve(x0, feet, com_off, ref, k, self.torque_parameters), ref


def whole_body_plan(plan_x: np.ndarray, plan_u: np.ndarray, plan_t: float, dt: float, t: float,
                    error_model: ErrorModel, k: np.ndarray, load: LoadObject, arm_q: np.ndarray,
                    arm_v: np.ndarray | None = None) -> WholeBodyPlan:
    """The MPC plan (knots every dt s from plan_t) interpolated at t as the WBC's WholeBodyPlan:
    base pose / velocity, finite-difference base acceleration, foot forces, the load's
    position / velocity as the end effector's, its acceleration f_ee / m + g + e(z; K), and
    -f_ee on the robot; the arm joints' reference arm_q (rad, at rest unless arm_v)."""
    s = (t - plan_t) / dt
    xs, us = interpolate(plan_x, s), interpolate(plan_u, s)
    x_next = interpolate(plan_x, s + 1.0)
    acc_base = (x_next[6:12] - xs[6:12]) / dt
    R = pin.exp3(xs[3:6])
    quat_xyzw = pin.Quaternion(R).coeffs()
    a_load = us[mm.IDX_EE_FORCE] / load.mass + np.array([0.0, 0.0, -load.g])
    a_load[2] += error_mean(error_model, xs[[14, 17]][:error_model.input_dim], k)
    return WholeBodyPlan(stamp=plan_t, base_pos_world=xs[0:3], base_quat_xyzw=quat_xyzw,
                         base_vel_world=xs[6:12], base_acc_world=acc_base, arm_q=arm_q,
                         **({} if arm_v is None else {"arm_v": np.asarray(arm_v, float)}),
                         contact_forces_world=us[0:12].reshape(4, 3),
                         ee_force_on_robot_world=-us[mm.IDX_EE_FORCE],
                         ee_pos_world=xs[12:15], ee_vel_world=xs[15:18], ee_acc_world=a_load)


def make_wbc(cfg: Config) -> WholeBodyController:
    """The whole-body QP with the scenario's [wbc] overrides."""
    return WholeBodyController.from_config_file(overrides=list(cfg.table("wbc").get("overrides", type=list)))


def make_adapter(cfg: Config, error_model: ErrorModel) -> KalmanAdapter:
    """The Kalman adapter of K with the scenario's [adaptation] tuning."""
    a_cfg = cfg.table("adaptation")
    gate = a_cfg.number("innovation_gate_std", 0.0, min=0.0)   # 0: no gate
    return KalmanAdapter(error_model, sigma_q=a_cfg.positive("sigma_q"), sigma_r=a_cfg.positive("sigma_r"),
                         innovation_gate=gate if gate > 0 else math.inf)


@dataclass
class LoopEnd:
    """How `drive_loop` ended: the MPC statuses, whether the robot fell (stopped early), the
    WBC (its fallback counter) and the plant's last output."""

    statuses: list[str]
    fell: bool
    wbc: WholeBodyController
    last_output: dict


def drive_loop(cfg: Config, plant, out0: dict, obj, planner, wbc: WholeBodyController, wbc_plan, arm_reference,
               error_model: ErrorModel, k0: np.ndarray, adapt: bool, duration_s: float, on_mpc_tick,
               progress_line, say) -> LoopEnd:
    """The lockstep closed loop of an object scenario (load or door), plant period by plant
    period, from the plant's output at t = 0 (`out0`, of its first `step(0.0, {})`).

    Every period: the plant steps, the object's acceleration filter takes its measured state,
    the robot state is the plant's truth or the FloatingBaseEstimator's (closed_loop.state_source).
    On an MPC tick (mpc_rate_hz): the error sample y at the object input the plan applies now
    goes to the Kalman adapter (after settle_s), then one RTI step of `planner` (the caller
    warmed it up); `on_mpc_tick(t, sensors, truth, plan, ref, sample, k, f_now)` logs it, and a
    base height off its start by 4 fall tolerances stops the run. On a WBC tick (wbc_rate_hz):
    `wbc_plan(plan.x, plan.u, plan_t, dt, t, error_model, k, obj, *arm_reference(q, v))`, the
    QP's torques to the plant. Every simulated second: say(progress_line(t, sensors, truth, k)).
    """
    from robot_stack.estimation import FloatingBaseEstimator

    cl = cfg.table("closed_loop")
    dt = plant.dt
    out = out0
    acc_filter = obj.acceleration_filter()
    meas = obj.measurement(list(error_model.input_names))
    adapter = make_adapter(cfg, error_model)
    k = np.asarray(k0, float).copy()
    estimator = None
    if cl.string("state_source", choices=["ground_truth", "estimator"]) == "estimator":
        estimator = FloatingBaseEstimator.from_config(repo_configs_dir() / "estimation" / "b1_z1_base.toml")
    base_z0 = out["ground_truth"]["q_pin"][2]
    settle_s = cl.number("settle_s", min=0.0)
    fall_tol = cl.positive("fall_height_tolerance_m")
    mpc_period, wbc_period = 1.0 / cl.positive("mpc_rate_hz"), 1.0 / cl.positive("wbc_rate_hz")
    n_steps = int(round(duration_s / dt))
    next_mpc, next_wbc = 0.0, 0.0
    plan, plan_t = None, 0.0
    statuses: list[str] = []
    fell = False
    for step in range(n_steps + 1):
        t = step * dt
        if step > 0:
            out = plant.step(t, {})
        sens, gt = out["sensors"], out["ground_truth"]
        obj_q, obj_v = sens["object_q"], sens["object_v"]
        a_hat = obj.acceleration_of_interest(acc_filter.update(t, obj_q, obj_v).acceleration)
        if estimator is not None:
            est = estimator.step(t, sens)
            q, v = est["q"], est["v"]
        else:
            q, v = gt["q_pin"], gt["v_pin"]
        if t + 1e-9 >= next_mpc:
            next_mpc += mpc_period
            f_now = obj.applied_input(None if plan is None else plan.u, plan_t, planner.dt, t, obj.rest_input())
            sample = meas.measure(t, a_hat, np.concatenate([obj_q, obj_v]), f_now)
            if adapt and t >= settle_s:
                adapter.update(sample.z, sample.y)
                k = adapter.stacked_mean()
            plan, ref = planner.step(t, q, v, obj_q, obj_v, k)
            plan_t = t
            statuses.append(plan.status)
            on_mpc_tick(t, sens, gt, plan, ref, sample, k, f_now)
            if abs(gt["q_pin"][2] - base_z0) > 4 * fall_tol:
                say(f"t={t:.2f}s: the robot fell (base height {gt['q_pin'][2]:.3f} m); stopping")
                fell = True
                break
        if t + 1e-9 >= next_wbc:
            next_wbc += wbc_period
            q_w = gt["q_pin"] if estimator is None else q
            v_w = gt["v_pin"] if estimator is None else v
            wplan = wbc_plan(plan.x, plan.u, plan_t, planner.dt, t, error_model, k, obj, *arm_reference(q_w, v_w))
            out = plant.step(t, {"tau": wbc.step(t, q_w, v_w, wplan)})
        if step % 1000 == 0 and step > 0:
            say(progress_line(t, sens, gt, k))
    return LoopEnd(statuses, fell, wbc, out)


def run_loop(cfg: Config, task: str, error_model: ErrorModel, k0: np.ndarray, adapt: bool,
             duration_s: float, seed: int = 0, progress=None, task_overrides: dict | None = None) -> LoopResult:
    """One closed-loop run of `task` with the MPC's error model (K = k0, adapted if `adapt`);
    `task_overrides` are deep-merged over the task file (sim_bridge.tasks.load_task)."""
    from sim_bridge.plant import Plant  # heavy (MuJoCo)

    say = progress or (lambda s: None)
    plant = Plant(task, seed=seed, **(task_overrides or {}))
    out = plant.step(0.0, {})
    q, v = out["ground_truth"]["q_pin"].copy(), out["ground_truth"]["v_pin"].copy()
    wbc = make_wbc(cfg)
    arm_q0 = wbc.hold_plan(0.0, q).arm_q.copy()
    load = LoadObject(cfg)
    load_pos0 = out["sensors"]["object_q"].copy()
    planner = LoadPlanner(cfg, error_model, q, v, load_pos0)
    planner.warm_up_at_start(q, np.asarray(k0, float))   # as the MPC node does before its first tick
    planner.set_origin(q, v, load_pos0)
    log: dict[str, list] = {k_: [] for k_ in ("t", "p", "v", "ref", "f", "zb", "k", "y", "z", "e", "ms", "d", "bz", "tau")}
    wall0 = time.perf_counter()

    def on_mpc_tick(t, sens, gt, plan, ref, sample, k, f_now):
        log["t"].append(t)
        log["p"].append(sens["object_q"].copy())
        log["v"].append(sens["object_v"].copy())
        log["ref"].append(ref[0, 12:15].copy())
        log["f"].append(plan.u[0, mm.IDX_EE_FORCE].copy())
        log["zb"].append(float(gt["q_pin"][2]))
        log["k"].append(k.copy())
        log["y"].append(float(sample.y[0]))
        log["z"].append(sample.z.copy())
        log["e"].append(error_mean(error_model, sample.z, k))
        log["ms"].append(plan.total_ms)
        log["bz"].append(float(plan.x[1, 2]))
        if planner.torque_parameters is not None:
            log["tau"].append(jl.joint_torques_numpy(plan.u[0], planner.torque_parameters))
        log["d"].append(float(gt["disturbance"][0]) if gt["disturbance"].size else 0.0)

    def progress_line(t, sens, gt, k):
        return (f"t={t:.1f}s load z={sens['object_q'][2]:.3f} ref={log['ref'][-1][2]:.3f} "
                f"base z={gt['q_pin'][2]:.3f} K={np.round(k, 2).tolist()} wall={time.perf_counter() - wall0:.1f}s")

    end = drive_loop(cfg, plant, out, load, planner, wbc, whole_body_plan, lambda q_, v_: (arm_q0,), error_model,
                     k0, adapt, duration_s, on_mpc_tick, progress_line, say)
    return LoopResult(t=np.array(log["t"]), load_pos=np.array(log["p"]), load_vel=np.array(log["v"]),
                      load_ref=np.array(log["ref"]), f_ee=np.array(log["f"]), base_height=np.array(log["zb"]),
                      base_height0=float(q[2]), k=np.array(log["k"]), y=np.array(log["y"]),
                      z=np.array(log["z"]), e_pred=np.array(log["e"]), rti_ms=np.array(log["ms"]),
                      statuses=end.statuses, wbc_fallbacks=int(end.wbc.fallback_ticks),
                      true_disturbance=np.array(log["d"]), base_plan_height=np.array(log["bz"]),
                      tau_plan=np.array(log["tau"]) if log["tau"] else None,
                      tau_max=None if planner.limits is None else planner.limits.tau_max.copy())


def error_mean(model: ErrorModel, z: np.ndarray, k: np.ndarray) -> float:
    """e(z; K) of the (single-output) model with coefficients k: phi(z) . K."""
    phi = model.components[0].features.numpy(np.asarray(z, float).reshape(1, -1)).reshape(-1)
    return float(phi @ np.asarray(k, float)[: phi.size])
