"""The door's pieces and its lockstep closed loop: plant 1 kHz, MPC (RTI) 70 Hz, whole-body QP 400 Hz.

`DoorObject`, `DoorPlanner`, `door_whole_body_plan` and `start_configuration` are what the
runtime nodes (nodes.py) and `run_loop` share; `run_loop` drives them with b1_z1_load's
`drive_loop` (the same loop as the load's).

Per physics tick (1 ms): the plant advances; the door's constant-acceleration filter takes
the measured alpha and alpha_dot (`configs/estimation/door_acceleration.toml`). On an MPC
tick: the error sample y = alpha_ddot_hat - f_n(x_o, f_ee) (f_n the nominal DoorHinge,
f_ee the force the plan applies now) goes to the Kalman adapter, its K to the MPC, then
one RTI step from the measured state. On a WBC tick: the plan interpolated at t becomes a
WholeBodyPlan (the handle's planned position, velocity and acceleration as the
end-effector task, -f_ee as the object force on the robot) and the QP gives the torques.
Robot state: ground truth or the FloatingBaseEstimator (`closed_loop.state_source`); the
door state is always the noisy `object_q`, `object_v` sensors.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning.error_model import ErrorModel
from robot_stack.learning.kalman_adapter import KalmanAdapter
from robot_stack.models import robot
from robot_stack.models.numeric_function import NumericFunction
from robot_stack.models.object_models import DoorHinge
from robot_stack.mpc import RTISolver, SolverOptions
from robot_stack.scenarios.b1_z1_door import mpc_model as dm
from robot_stack.scenarios.b1_z1_load.closed_loop import (drive_loop, error_mean, foot_frame_ids, interpolate,
                                                        mpc_state, rigid_body)
from robot_stack.wbc import WholeBodyController, WholeBodyPlan

ARM_Q = slice(19, 25)    # joint1..6 in the Pinocchio q (free-flyer 7 + 12 leg joints)
ARM_V = slice(18, 24)


def scenario_config(overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """configs/scenarios/b1_z1_door.toml with `--set` overrides."""
    return Config.load(repo_configs_dir() / "scenarios" / "b1_z1_door.toml").with_overrides(list(overrides))


def reference_points(cfg: Config, table: str = "reference") -> np.ndarray:
    """The [time s, angle rad] rows of `<table>.points` (times strictly increasing)."""
    rows = cfg.table(table).get("points", type=list)
    if not rows or any(not isinstance(r, list) or len(r) != 2 for r in rows):
        raise ValueError(f"{table}.points must be a non-empty list of [time s, angle rad] rows")
    pts = np.array(rows, dtype=float)
    if not np.all(np.isfinite(pts)) or np.any(np.diff(pts[:, 0]) <= 0.0):
        raise ValueError(f"{table}.points must be finite with strictly increasing times, got {rows}")
    return pts


def door_reference(points: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(alpha_des rad, alpha_dot_des rad/s) at times t: piecewise linear, held outside the points."""
    t = np.asarray(t, float)
    alpha = np.interp(t, points[:, 0], points[:, 1])
    if points.shape[0] < 2:
        return alpha, np.zeros_like(t)
    slopes = np.diff(points[:, 1]) / np.diff(points[:, 0])
    idx = np.searchsorted(points[:, 0], t, side="right") - 1
    inside = (idx >= 0) & (idx < points.shape[0] - 1)
    rate = np.where(inside, slopes[np.clip(idx, 0, slopes.size - 1)], 0.0)
    return alpha, rate


def plant_overrides(cfg: Config) -> dict:
    """Task overrides of the plant: the arm's grasping posture ([plant].arm_home, joint -> rad)."""
    arm = cfg.table("plant").table("arm_home").to_dict()
    return {"scene_overrides": {"robot": {"home": {"joint_q": {k: float(v) for k, v in arm.items()}}}}}


@dataclass
class LoopResult:
    """Logged closed loop (arrays per MPC tick)."""

    t: np.ndarray
    alpha: np.ndarray             # (n,) rad, measured
    alpha_dot: np.ndarray         # (n,) rad/s, measured
    alpha_true: np.ndarray        # (n,) rad, ground truth
    alpha_des: np.ndarray         # (n,) rad
    alpha_dot_des: np.ndarray     # (n,) rad/s
    f_ee: np.ndarray              # (n, 3) N, the plan's gripper force on the handle now
    base_height: np.ndarray       # (n,) m, true
    base_height0: float
    k: np.ndarray                 # (n, n_parameters)
    y: np.ndarray                 # (n,) measured error rad/s^2
    z: np.ndarray                 # (n, 2) error-model inputs
    e_pred: np.ndarray            # (n,) the model's prediction at z with the current K
    rti_ms: np.ndarray            # (n,)
    grasp_error: np.ndarray       # (n,) m, |tool point - handle| (true)
    disturbance: np.ndarray       # (n,) N m, the task's disturbance torque (human pushes)
    statuses: list[str] = field(default_factory=list)
    wbc_fallbacks: int = 0
    fell: bool = False
    q_final: np.ndarray | None = None   # (26,) the robot's true Pinocchio q at the end


class DoorMpc:
    """The RTI solver of the door OCP with the per-tick parameters (feet, CoM, references, K)."""

    def __init__(self, cfg: Config, body, door: DoorHinge, error_model: ErrorModel) -> None:
        self.ocp = dm.build_ocp(cfg, body, door, error_model)
        self.solver = RTISolver(self.ocp, SolverOptions.from_config(cfg.table("solver")))
        self.dt = self.ocp.T / self.ocp.N

    def step(self, x0: np.ndarray, feet: np.ndarray, com_offset: np.ndarray, x_ref_stages: np.ndarray,
             k: np.ndarray):
        """One RTI step from x0 (14,) with feet (12,), com_offset (3,), x_ref (N+1, 14) and K; the Plan."""
        self._set_parameters(feet, com_offset, x_ref_stages, k)
        return self.solver.step(x0)

    def converge(self, x0: np.ndarray, feet: np.ndarray, com_offset: np.ndarray, x_ref_stages: np.ndarray,
                 k: np.ndarray):
        """The same parameters, then full SQP to convergence from x0 (no shift); the Plan."""
        self._set_parameters(feet, com_offset, x_ref_stages, k)
        return self.solver.solve_to_convergence(x0)

    def _set_parameters(self, feet, com_offset, x_ref_stages, k) -> None:
        s = self.solver
        s.set_parameter("feet", feet)
        s.set_parameter("com_offset", com_offset)
        s.set_parameter("x_ref", x_ref_stages)
        s.set_parameter("K", k)


def start_configuration(cfg: Config) -> np.ndarray:
    """The plant's start posture q (26,): the scene's home with the arm stretched to the handle
    ([plant].arm_home); the door is placed at its tool point."""
    from robot_stack.scenarios.b1_z1_load.nodes import standing_configuration

    return standing_configuration(plant_overrides(cfg)["scene_overrides"]["robot"]["home"]["joint_q"])


class DoorObject:
    """The door as the loop and the runtime nodes see it (b1_z1_load's LoadObject interface).

    MPC object state (alpha, alpha_dot) (rad, rad/s); the plan's input on it is the gripper
    force f_ee on the handle (N, world, `dm.IDX_EE_FORCE`); alpha_ddot is estimated by a
    ConstantAccelerationFilter on the measured alpha, alpha_dot
    (configs/estimation/door_acceleration.toml); the error sample is
    y = alpha_ddot_hat - f_n(x_o, f_ee) at z = (alpha, alpha_dot). The door's geometry comes
    from the tool point at the start posture q0 (where the scene puts the handle).
    """

    FILTER_CONFIG = "door_acceleration.toml"

    def __init__(self, cfg: Config, q0: np.ndarray | None = None) -> None:
        q0 = start_configuration(cfg) if q0 is None else np.asarray(q0, float)
        model = robot("b1_z1")
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        self.door = dm.door_model(cfg, data.oMf[model.getFrameId("tool_point")].translation.copy())
        # numeric forms (numpy buffers: ~1 us a call instead of ~50 us through DMs; the WBC
        # evaluates both at 400 Hz): (alpha, alpha_dot, alpha_ddot) -> (p, v, a) of the handle,
        # (x_o, f_ee, e) -> x_o_dot
        self.handle_kinematics = NumericFunction(handle_kinematics_function(self.door))
        self.dynamics = NumericFunction(self.door.function("dynamics"))
        self.est_cfg = Config.load(repo_configs_dir() / "estimation" / self.FILTER_CONFIG)

    def acceleration_filter(self) -> ConstantAccelerationFilter:
        return ConstantAccelerationFilter.from_config(self.est_cfg.table("filter"))

    def measurement(self, input_names: list[str] | None = None) -> ErrorMeasurement:
        """y = alpha_ddot_hat - f_n(x_o, f_ee) (row 1 of the nominal DoorHinge), z = (alpha, alpha_dot)."""
        return door_error_measurement(self.door, self.est_cfg)

    @staticmethod
    def acceleration_of_interest(a_hat: np.ndarray) -> list[float]:
        return [float(a_hat[0])]

    @staticmethod
    def rest_input() -> np.ndarray:
        """f_ee (3,) N before any plan: none."""
        return np.zeros(3)

    @staticmethod
    def applied_input(plan_u: np.ndarray | None, plan_t: float, dt: float, t: float, rest: np.ndarray) -> np.ndarray:
        """The gripper force (N) the plan applies at t (linear between its knots), `rest` without a plan."""
        return rest if plan_u is None else interpolate(plan_u, (t - plan_t) / dt)[dm.IDX_EE_FORCE]


class DoorPlanner:
    """One RTI step per MPC tick from the robot's and the door's state (b1_z1_load's
    LoadPlanner interface): the MPC state, feet and CoM parameters, the door-angle reference
    (`reference` points, default [reference].points) and K."""

    def __init__(self, cfg: Config, error_model: ErrorModel, q0: np.ndarray, v0: np.ndarray,
                 door_q0: np.ndarray, reference: np.ndarray | None = None, door: DoorObject | None = None) -> None:
        self.cfg = cfg
        self.model = robot("b1_z1")
        self.data = self.model.createData()
        body, _ = rigid_body(self.model, q0)
        self.foot_ids = foot_frame_ids(self.model)
        self.points = reference_points(cfg) if reference is None else np.asarray(reference, float)
        self.object = door or DoorObject(cfg, q0)
        self.mpc = DoorMpc(cfg, body, self.object.door, error_model)
        self.dt = self.mpc.dt
        self.n_stages = self.mpc.ocp.N + 1
        self.horizon_t = np.arange(self.n_stages) * self.dt
        self.set_origin(q0, v0, door_q0)

    def set_origin(self, q: np.ndarray, v: np.ndarray, door_q: np.ndarray) -> None:
        """Reference base = the base pose of q standing still (the door's reference is absolute)."""
        x18, _, _ = mpc_state(self.model, self.data, q, v, np.zeros(3), np.zeros(3), self.foot_ids)
        self.x_ref_base = np.concatenate([x18[0:12], [0.0, 0.0]])
        self.x_ref_base[6:12] = 0.0

    def reference(self, t: float) -> np.ndarray:
        """x_ref (N+1, 14) over the horizon from t: standing base, door at alpha_des(t), alpha_dot_des(t)."""
        a_des, ad_des = door_reference(self.points, t + self.horizon_t)
        ref = np.tile(self.x_ref_base, (self.n_stages, 1))
        ref[:, 12], ref[:, 13] = a_des, ad_des
        return ref

    def mpc_state(self, q: np.ndarray, v: np.ndarray, door_q: np.ndarray, door_v: np.ndarray):
        """(x0 (14,), feet (12,), com_offset (3,)) from the Pinocchio state and the door's (alpha, alpha_dot)."""
        x18, feet, com_off = mpc_state(self.model, self.data, q, v, np.zeros(3), np.zeros(3), self.foot_ids)
        return np.concatenate([x18[0:12], [float(door_q[0]), float(door_v[0])]]), feet, com_off

    def step(self, t: float, q: np.ndarray, v: np.ndarray, door_q: np.ndarray, door_v: np.ndarray, k: np.ndarray):
        """(Plan, x_ref) of one RTI step at t from the state (Pinocchio q, v; alpha, alpha_dot) with K = k."""
        x0, feet, com_off = self.mpc_state(q, v, door_q, door_v)
        ref = self.reference(t)
        return self.mpc.step(x0, feet, com_off, ref, k), ref

    @staticmethod
    def start_object_state(q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The door at the start: closed, at rest (rad, rad/s)."""
        return np.zeros(1), np.zeros(1)

    def warm_up_at_start(self, q0: np.ndarray, k: np.ndarray):
        """Re-anchor at q0 (at rest, the door closed) and solve the OCP there to convergence (no
        shift): the Plan. Run before the first tick; the caller re-anchors at the first measured state."""
        v0 = np.zeros(self.model.nv)
        door_q, door_v = self.start_object_state(q0)
        self.set_origin(q0, v0, door_q)
        x0, feet, com_off = self.mpc_state(q0, v0, door_q, door_v)
        return self.mpc.converge(x0, feet, com_off, self.reference(0.0), k)


def door_whole_body_plan(plan_x: np.ndarray, plan_u: np.ndarray, plan_t: float, dt: float, t: float,
                         error_model: ErrorModel, k: np.ndarray, door: DoorObject, arm_q: np.ndarray,
                         arm_v: np.ndarray | None = None) -> WholeBodyPlan:
    """The MPC plan (knots every dt s from plan_t) at t as the WBC's WholeBodyPlan: base pose /
    velocity, finite-difference base acceleration, foot forces, the handle's planned position,
    velocity and acceleration (alpha_ddot = f_n + e(z; K)) as the end-effector task, -f_ee on
    the robot; the arm joints' references are the given (measured) ones."""
    s = (t - plan_t) / dt
    xs, us = interpolate(plan_x, s), interpolate(plan_u, s)
    x_next = interpolate(plan_x, s + 1.0)
    acc_base = (x_next[6:12] - xs[6:12]) / dt
    quat_xyzw = pin.Quaternion(pin.exp3(xs[3:6])).coeffs()
    f_ee = us[dm.IDX_EE_FORCE]
    a_s, ad_s = float(xs[12]), float(xs[13])
    add_s = float(door.dynamics((a_s, ad_s), f_ee, 0.0)[0][1]) + error_mean(error_model, [a_s, ad_s], k)
    p_h, v_h, acc_h = door.handle_kinematics(a_s, ad_s, add_s)
    return WholeBodyPlan(stamp=plan_t, base_pos_world=xs[0:3], base_quat_xyzw=quat_xyzw,
                         base_vel_world=xs[6:12], base_acc_world=acc_base,
                         arm_q=np.array(arm_q, float), arm_v=np.zeros(6) if arm_v is None else np.array(arm_v, float),
                         contact_forces_world=us[0:12].reshape(4, 3), ee_force_on_robot_world=-f_ee,
                         ee_pos_world=p_h, ee_vel_world=v_h, ee_acc_world=acc_h)


def handle_kinematics_function(door: DoorHinge) -> ca.Function:
    """(alpha, alpha_dot, alpha_ddot) -> (p, v, a) of the handle (m, m/s, m/s^2, world)."""
    a, ad, add = ca.SX.sym("a"), ca.SX.sym("ad"), ca.SX.sym("add")
    return ca.Function("handle_kinematics", [a, ad, add],
                       [door.handle_position(a), door.handle_velocity(a, ad), door.handle_acceleration(a, ad, add)])


def door_error_measurement(door: DoorHinge, est_cfg: Config) -> ErrorMeasurement:
    """y = alpha_ddot_hat - f_n(x_o, f_ee), f_n = row 1 of the nominal DoorHinge, z = (alpha, alpha_dot)."""
    return ErrorMeasurement.from_config(est_cfg.table("error_measurement"), door.function("dynamics"),
                                        locations=lambda x, u: np.asarray(x, float)[0:2], output_rows=(1,))


def run_loop(cfg: Config, task: str, error_model: ErrorModel, k0: np.ndarray, adapt: bool,
             duration_s: float, seed: int = 0, progress=None, reference: np.ndarray | None = None) -> LoopResult:
    """One closed-loop run of `task` (reference: [time, angle] points, default [reference].points)."""
    from sim_bridge.plant import Plant  # heavy (MuJoCo)

    say = progress or (lambda s: None)
    points = reference_points(cfg) if reference is None else np.asarray(reference, float)
    plant = Plant(task, seed=seed, **plant_overrides(cfg))
    out = plant.step(0.0, {})
    q, v = out["ground_truth"]["q_pin"].copy(), out["ground_truth"]["v_pin"].copy()
    door = DoorObject(cfg, q)
    planner = DoorPlanner(cfg, error_model, q, v, np.zeros(1), reference=points, door=door)
    planner.warm_up_at_start(q, np.asarray(k0, float))   # as the MPC node does before its first tick
    planner.set_origin(q, v, np.zeros(1))
    model, data = planner.model, planner.data
    tool_id = model.getFrameId("tool_point")
    wbc = WholeBodyController.from_config_file(overrides=list(cfg.table("wbc").get("overrides", type=list)))
    base_z0 = q[2]
    keys = ("t", "a", "ad", "at", "ades", "addes", "f", "zb", "k", "y", "z", "e", "ms", "g", "d")
    log: dict[str, list] = {k_: [] for k_ in keys}
    wall0 = time.perf_counter()

    def on_mpc_tick(t, sens, gt, plan, ref, sample, k, f_now):
        pin.framesForwardKinematics(model, data, gt["q_pin"])
        p_h_true = door.handle_kinematics(float(gt["object_q"][0]), 0.0, 0.0)[0]
        log["t"].append(t)
        log["a"].append(float(sens["object_q"][0]))
        log["ad"].append(float(sens["object_v"][0]))
        log["at"].append(float(gt["object_q"][0]))
        log["ades"].append(float(ref[0, 12]))
        log["addes"].append(float(ref[0, 13]))
        log["f"].append(f_now.copy())
        log["zb"].append(float(gt["q_pin"][2]))
        log["k"].append(k.copy())
        log["y"].append(float(sample.y[0]))
        log["z"].append(sample.z.copy())
        log["e"].append(error_mean(error_model, sample.z, k))
        log["ms"].append(plan.total_ms)
        log["g"].append(float(np.linalg.norm(data.oMf[tool_id].translation - p_h_true)))
        log["d"].append(float(gt["disturbance"][0]) if gt["disturbance"].size else 0.0)

    def progress_line(t, sens, gt, k):
        return (f"t={t:.1f}s alpha={float(sens['object_q'][0]):.3f} ref={log['ades'][-1]:.3f} "
                f"base z={gt['q_pin'][2]:.3f} K={np.round(k, 2).tolist()} wall={time.perf_counter() - wall0:.1f}s")

    def arm_reference(q_w, v_w):
        return q_w[ARM_Q].copy(), v_w[ARM_V].copy()

    end = drive_loop(cfg, plant, out, door, planner, wbc, door_whole_body_plan, arm_reference, error_model,
                     k0, adapt, duration_s, on_mpc_tick, progress_line, say)
    out, statuses, fell = end.last_output, end.statuses, end.fell
    return LoopResult(t=np.array(log["t"]), alpha=np.array(log["a"]), alpha_dot=np.array(log["ad"]),
                      alpha_true=np.array(log["at"]), alpha_des=np.array(log["ades"]),
                      alpha_dot_des=np.array(log["addes"]), f_ee=np.array(log["f"]),
                      base_height=np.array(log["zb"]), base_height0=float(base_z0), k=np.array(log["k"]),
                      y=np.array(log["y"]), z=np.array(log["z"]), e_pred=np.array(log["e"]),
                      rti_ms=np.array(log["ms"]), grasp_error=np.array(log["g"]), disturbance=np.array(log["d"]),
                      statuses=statuses, wbc_fallbacks=int(wbc.fallback_ticks), fell=fell,
                      q_final=out["ground_truth"]["q_pin"].copy())
