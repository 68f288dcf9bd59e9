"""The door of b1_z1_door as a ManipulatedObject: a hinged panel pulled open by its handle (paper Sec. IV-C).

MPC object state x_o = (alpha, alpha_dot): door angle (rad, + = open, toward the robot) and
rate. Nominal model with zero stiffness, damping and friction (robot_stack.models.object_models.DoorHinge):

    I alpha_ddot = axis . ((p_h(alpha) - o) x f_ee) + I e(z; K)

with I the door's inertia about the hinge (without the dragged box), f_ee (world, N) the
gripper's force on the handle, p_h(alpha) the handle on its circle about the hinge axis, e
the learned error on alpha_ddot (rad/s^2) at z = (alpha, alpha_dot). The end effector stays
on the handle by construction (the plan's end-effector position is p_h(alpha)); the door
pushes the robot with -f_ee at p_h(alpha). The arm's workspace is a soft box on
p_h(alpha) - p_b: it is what limits the opening angle when standing.

Cost l = l_r + l_o: l_r on the base pose / velocity and the foot forces (to the static share
M g / 4), l_o = 1/2 (x_o - x_o_des)' Q_o (x_o - x_o_des) + 1/2 f_ee' R_ee f_ee (paper Eq. 11)
with x_o_des = (alpha_des(t), alpha_dot_des(t)), piecewise linear through [reference].points
([collect].points in phase "collect"), repeated every [reference].period_s if that is > 0.
Soft friction pyramids on the feet, a hard box on f_ee.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning import ComponentModel, ErrorModel
from robot_stack.learning.feature_map import ArrayOps, FixedFeatureMap
from robot_stack.models import robot
from robot_stack.models.numeric_function import NumericFunction
from robot_stack.models.object_models import DoorHinge
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1.loop import error_mean
from robot_stack.scenarios.b1_z1.object_model import EndEffectorTarget, ManipulatedObject
from robot_stack.scenarios.b1_z1.rigid_body import (BASE_STATES, FEET, FORCE_INPUTS, IDX_EE_FORCE, RigidBody,
                                                    add_robot_parameters, apply_horizon, base_dynamics)
from robot_stack.scenarios.b1_z1_door.door_settings import DoorCostSettings, DoorScenarioSettings, DoorSettings

DOOR_STATES = ["alpha", "alpha_dot"]
STATES = BASE_STATES + DOOR_STATES
INPUTS = list(FORCE_INPUTS)
NX, NU = len(STATES), len(INPUTS)
IDX_DOOR = slice(12, 14)
Z_NAMES = ["alpha", "alpha_dot"]       # the error model's input locations in the MPC state
INPUT_NAMES = ["door_angle", "door_rate"]
OUTPUT_NAMES = ["door_acc"]
ARM_Q = slice(19, 25)    # joint1..6 in the Pinocchio q (free-flyer 7 + 12 leg joints)
ARM_V = slice(18, 24)
STOP_BACKOFF = "stop_backoff"   # the door-stop row's per-stage back-off parameter (rad)
HEADING = "heading"             # walking: the OCP frame's yaw (rad), planner.py's heading frame
STOP_CONTACT_TOL_RAD = math.radians(0.05)   # a true angle this close below the stop counts as at it
CAUTIOUS_CONTROLLERS = ("multitask_cautious", "nominal_cautious")
CAUTION_LOOKAHEAD = 10          # stages: the plot's band is of the plan this far ahead


def door_model(d: DoorSettings, handle_position_at_zero: np.ndarray) -> DoorHinge:
    """The MPC's nominal door from [door] (inertia, geometry; zero stiffness, damping, friction),
    with the handle (m, world) where the gripper holds it at alpha = 0."""
    side = {"left": 1.0, "right": -1.0}[d.hinge_side]
    h0 = np.asarray(handle_position_at_zero, float).reshape(3)
    hinge = np.array([h0[0] + d.handle_standoff_m, h0[1] + side * d.handle_lever_m, 0.0])
    return DoorHinge(d.inertia_kg_m2, hinge, [0.0, 0.0, -side], h0)


def heading_rotation(psi: ca.SX) -> ca.SX:
    """R_z(psi) (3, 3) of a symbolic angle (rad): world axes from the OCP's heading frame."""
    c, s = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def nominal_dynamics(x: ca.SX, u: ca.SX, door: DoorHinge, feet_world: ca.SX, com_offset: ca.SX,
                     body: RigidBody, g: float, stance: ca.SX | None = None, heading: ca.SX | None = None) -> ca.SX:
    """x_dot = f_n(x, u) (14, 1) of the module docstring; `stance` (4,) masks the foot forces;
    with `heading` (rad) the robot's states and forces are in the frame turned by it about z (the
    door, fixed in the world, is turned into it: R^T p_h; the gripper force back out: R f_ee)."""
    if heading is None:
        base = base_dynamics(x, u, door.handle_position(x[12]), feet_world, com_offset, body, g, stance)
        return ca.vertcat(base, door.dynamics(x[IDX_DOOR], u[IDX_EE_FORCE]))
    R = heading_rotation(heading)
    handle = ca.mtimes(R.T, door.handle_position(x[12]))
    base = base_dynamics(x, u, handle, feet_world, com_offset, body, g, stance)
    return ca.vertcat(base, door.dynamics(x[IDX_DOOR], ca.mtimes(R, u[IDX_EE_FORCE])))


def state_weights(c: DoorCostSettings) -> np.ndarray:
    """Q (14,) of the stage cost: base pose and velocity, then the door angle and rate."""
    return np.concatenate([c.q_base_pos, c.q_base_rot, c.q_base_vel, c.q_base_omega, [c.q_alpha, c.q_alpha_dot]])


def input_weights(c: DoorCostSettings) -> np.ndarray:
    """R (15,) of the stage cost: the foot forces (against their static share), then f_ee."""
    return np.concatenate([np.full(12, c.r_foot_force), c.r_ee])


def build_ocp(settings: DoorScenarioSettings, body: RigidBody, door: DoorHinge, error_model: ErrorModel) -> Ocp:
    """The door OCP from the scenario's [model], [ocp], [cost], [bounds] settings.

    Parameters per stage: feet (12, m, world), com_offset (3, m), x_ref (14), u_ref (15),
    q (14), r (15), q_N (14), K (the error model's coefficients).
    """
    b, c = settings.bounds, settings.cost
    g = settings.model.gravity_m_s2
    ocp = Ocp(settings.ocp.name, STATES, INPUTS)
    x, u = ocp.x, ocp.u
    p = add_robot_parameters(ocp, body.mass * g / 4.0, state_weights(c), input_weights(c), c.terminal_scale)
    # walking: the OCP may plan in a heading frame (planner.py), with the door turned into it
    heading = ocp.parameter(HEADING, 1, 0.0) if walks(settings) else None
    ocp.set_dynamics(nominal_dynamics(x, u, door, p.feet, p.com_offset, body, g, p.stance, heading))
    ocp.add_error_model(error_model, target_states=["alpha_dot"], z_names=Z_NAMES, parameter="K")
    u_res = ca.vertcat(u[0:12] - p.u_ref[0:12], u[12:15])   # f_ee priced against zero (Eq. 11)
    ocp.set_stage_cost(ca.vertcat(x - p.x_ref, u_res), ca.vertcat(p.q, p.r))
    ocp.set_terminal_cost(x - p.x_ref, p.q_N)
    mu, l1, l2 = b.mu, b.soft_l1, b.soft_l2
    # shared_slacks: one slack per foot's pyramid, one for the feet's normal-force floors, one
    # for the reach box (its largest violation) instead of one per row: 7 slack variables per
    # stage instead of 24 (the QP's stage size 36 instead of 53)
    shared = b.shared_slacks
    cones = []
    for i in range(4):
        fx, fy, fz = u[3 * i], u[3 * i + 1], u[3 * i + 2]
        cones.append([mu * fz - fx, mu * fz + fx, mu * fz - fy, mu * fz + fy])
    if shared:
        for i, cone in enumerate(cones):
            ocp.add_constraint(ca.vertcat(*cone), 0.0, np.inf, soft=True, l1=l1, l2=l2,
                               name=f"friction_pyramid_{FEET[i]}", shared_slack=True)
    else:
        ocp.add_constraint(ca.vertcat(*sum(cones, [])), 0.0, np.inf, soft=True, l1=l1, l2=l2, name="friction_pyramids")
    ocp.bound_inputs([f"f{f}_z" for f in FEET], [b.fz_min_n] * 4, [np.inf] * 4,
                     soft=True, l1=l1, l2=l2, shared_slack=shared)
    f_max = b.ee_force_max_n
    ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-f_max] * 3, [f_max] * 3)
    handle = door.handle_position(x[12]) if heading is None else ca.mtimes(heading_rotation(heading).T,
                                                                           door.handle_position(x[12]))
    ocp.add_constraint(handle - x[0:3], list(b.reach_min_m), list(b.reach_max_m),
                       soft=True, l1=l1, l2=l2, name="arm_reach", shared_slack=shared)
    ocp.bound_states(["alpha"], [b.alpha_min_rad], [b.alpha_max_rad], soft=True, l1=l1, l2=l2)
    if settings.mpc.stop_enabled:
        # the door stop: alpha + b_k <= alpha_stop, b_k the per-stage back-off (0 unless cautious)
        backoff = ocp.parameter(STOP_BACKOFF, 1, 0.0)
        ocp.add_constraint(x[12] + backoff, -np.inf, stop_angle(settings), soft=True, l1=l1, l2=l2, name="door_stop")
    apply_horizon(ocp, settings.ocp)
    return ocp


def walks(settings: DoorScenarioSettings) -> bool:
    """Whether the scenario's [walking] gait walks (its OCP then takes the heading parameter)."""
    from robot_stack.scenarios.b1_z1.walking import load_gait

    return load_gait(settings.walking, settings.ocp.T_s / settings.ocp.N).walks


def stop_angle(settings: DoorScenarioSettings) -> float:
    """The door stop (rad): [mpc.door_stop] offset_deg above the reference's largest angle (the target)."""
    target = float(np.max(reference_points(settings.reference.points)[:, 1]))
    return target + math.radians(settings.mpc.door_stop.offset_deg)


def stop_figures(alpha_true: np.ndarray, alpha_stop: float, contact_tol_rad: float = STOP_CONTACT_TOL_RAD) -> dict:
    """Door-stop figures of a run's true door angle per MPC tick (rad): ticks above the stop
    (`door_stop_violations`), the largest excess (deg), and impacts: arrivals at the stop
    (within contact_tol_rad below it or beyond) from a tick away from it."""
    a = np.asarray(alpha_true, float)
    over = a > alpha_stop
    at = a >= alpha_stop - contact_tol_rad
    impacts = int(at[0]) + int(np.sum(at[1:] & ~at[:-1])) if a.size else 0
    return {"door_stop_deg": math.degrees(alpha_stop), "door_stop_violations": int(np.sum(over)),
            "door_stop_violation_max_deg": float(math.degrees(max(float(np.max(a - alpha_stop, initial=-np.inf)), 0.0)))
            if a.size else 0.0,
            "door_stop_impacts": impacts}


def reference_points(rows, key: str = "reference.points") -> np.ndarray:
    """[time s, angle rad] rows (times strictly increasing) as an (n, 2) array; `key` names them."""
    if not rows or any(len(r) != 2 for r in rows):
        raise ValueError(f"{key} must be a non-empty list of [time s, angle rad] rows")
    pts = np.array(rows, dtype=float)
    if not np.all(np.isfinite(pts)) or np.any(np.diff(pts[:, 0]) <= 0.0):
        raise ValueError(f"{key} must be finite with strictly increasing times, got {rows}")
    return pts


def periodic_cycle(points: np.ndarray, period_s: float) -> np.ndarray:
    """One period of the repeated reference: the points, then the first angle again period_s
    (s) after the first time (the closing segment); period_s must exceed the points' span."""
    span = float(points[-1, 0] - points[0, 0])
    if not np.isfinite(period_s) or not period_s > span:
        raise ValueError(f"reference.period_s must be longer than the points' span ({span} s), got {period_s}")
    return np.vstack([points, [points[0, 0] + period_s, points[0, 1]]])


def door_reference(points: np.ndarray, t: np.ndarray, period_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(alpha_des rad, alpha_dot_des rad/s) at times t (s): piecewise linear, held outside the
    points; with period_s > 0 (s), from the first point on the points repeat every period_s
    (periodic_cycle: open -> closed -> open ...), held at the first angle before it."""
    t = np.asarray(t, float)
    if period_s > 0.0:
        points = periodic_cycle(points, period_s)
        t0 = points[0, 0]
        t = np.where(t >= t0, t0 + np.mod(t - t0, period_s), t)
    alpha = np.interp(t, points[:, 0], points[:, 1])
    if points.shape[0] < 2:
        return alpha, np.zeros_like(t)
    slopes = np.diff(points[:, 1]) / np.diff(points[:, 0])
    idx = np.searchsorted(points[:, 0], t, side="right") - 1
    inside = (idx >= 0) & (idx < points.shape[0] - 1)
    rate = np.where(inside, slopes[np.clip(idx, 0, slopes.size - 1)], 0.0)
    return alpha, rate


def handle_kinematics_function(door: DoorHinge) -> ca.Function:
    """(alpha, alpha_dot, alpha_ddot) -> (p, v, a) of the handle (m, m/s, m/s^2, world)."""
    a, ad, add = ca.SX.sym("a"), ca.SX.sym("ad"), ca.SX.sym("add")
    return ca.Function("handle_kinematics", [a, ad, add],
                       [door.handle_position(a), door.handle_velocity(a, ad), door.handle_acceleration(a, ad, add)])


class DoorPassiveFeatures(FixedFeatureMap):
    """phi(alpha, alpha_dot) = [alpha, alpha_dot, tanh(alpha_dot / v_c)] (rad, rad/s, 1)."""

    kind = "door_passive"

    def __init__(self, smoothing_velocity: float) -> None:
        super().__init__(2)
        v_c = float(smoothing_velocity)
        if not np.isfinite(v_c) or v_c <= 0.0:
            raise ValueError(f"smoothing_velocity must be finite and > 0 (rad/s), got {smoothing_velocity}")
        self.smoothing_velocity = v_c

    @property
    def n_features(self) -> int:
        return 3

    def _evaluate(self, z: Any, theta: Any, ops: ArrayOps) -> Any:
        pick_alpha = np.array([[1.0], [0.0]])
        pick_rate = np.array([[0.0], [1.0]])
        rate = ops.matmul(z, pick_rate)
        return ops.hcat([ops.matmul(z, pick_alpha), rate, ops.tanh(ops.matmul(z, pick_rate / self.smoothing_velocity))])

    def to_dict(self) -> dict:
        return {"kind": self.kind, "input_dim": 2, "smoothing_velocity": self.smoothing_velocity}


def task_passive_coefficients(task_name: str) -> tuple[float, float, float]:
    """(stiffness N m/rad, damping N m s/rad, Coulomb torque N m) of the task's door hinge."""
    from sim_bridge.scenes import door_friction_torque
    from sim_bridge.tasks import load_task

    scene = load_task(task_name).scene_config()
    if scene.string("scene") != "b1_z1_door":
        raise ValueError(f"task {task_name!r} is not a door task (scene {scene.string('scene')!r})")
    door = scene.table("door")
    g = -scene.table("physics").vector("gravity", length=3)[2]
    return door.number("stiffness", min=0.0), door.number("damping", min=0.0), door_friction_torque(door, g)


class DoorObject(ManipulatedObject):
    """The hinged door (configs/scenarios/b1_z1_door.toml [door]): see the module docstring.
    Its geometry comes from the tool point at the start posture q0 (where the scene puts the handle)."""

    name = "b1_z1_door"
    input_names = INPUT_NAMES
    output_names = OUTPUT_NAMES
    n_object_q = 1
    FILTER_CONFIG = "door_acceleration.toml"

    def __init__(self, settings: DoorScenarioSettings, phase: str = "run", q0: np.ndarray | None = None) -> None:
        super().__init__(settings, phase)
        self.points = (reference_points(settings.collect.points, "collect.points") if phase == "collect"
                       else reference_points(settings.reference.points))
        self.period_s = 0.0 if phase == "collect" else settings.reference.period_s   # s; 0: not repeated
        q0 = self.start_configuration() if q0 is None else np.asarray(q0, float)
        model = robot("b1_z1")
        data = model.createData()
        pin.framesForwardKinematics(model, data, q0)
        self.door = door_model(settings.door, data.oMf[model.getFrameId("tool_point")].translation.copy())
        # numeric forms on numpy buffers (~1 us a call instead of ~50 us through DMs; the WBC
        # evaluates both at 400 Hz)
        self.handle_kinematics = NumericFunction(handle_kinematics_function(self.door))
        self.dynamics = NumericFunction(self.door.function("dynamics"))
        self.est_cfg = Config.load(repo_configs_dir() / "estimation" / self.FILTER_CONFIG)

    def arm_home(self) -> dict[str, float]:
        """The arm stretched to the handle ([plant].arm_home, joint -> rad)."""
        return {k: float(v) for k, v in self.settings.plant.arm_home.items()}

    def plant_overrides(self) -> dict:
        """The arm's home; with [mpc.door_stop] (or cautious) the scene's door stop on the hinge at
        the stop angle (sim_bridge.scenes [door_stop])."""
        out = super().plant_overrides()
        if self.settings.mpc.stop_enabled:
            scene = dict(out.get("scene_overrides", {}))
            scene["door_stop"] = {"angle": stop_angle(self.settings)}
            out = {**out, "scene_overrides": scene}
        return out

    # -- the cautious door stop
    extra_controllers = CAUTIOUS_CONTROLLERS

    @staticmethod
    def controller_overrides(name: str) -> list[str]:
        """--set overrides a controller name implies: the cautious ones switch [mpc.cautious] on."""
        return ["mpc.cautious.enabled=true"] if name in CAUTIOUS_CONTROLLERS else []

    def caution(self, ocp: Ocp):
        """The door-stop row's StageBackoff with [mpc.cautious] on (None otherwise): beta * std of alpha,
        P the model's prior, or constant_variance per feature if that is > 0 (an adapter's P replaces
        it: ObjectPlanner.attach_adapter)."""
        c = self.settings.mpc.cautious
        if not c.enabled:
            return None
        from robot_stack.mpc.backoff import StageBackoff, constant_covariance

        b = StageBackoff(ocp, ocp.x[12], STOP_BACKOFF, c.level, mode=c.mode, max_backoff=math.radians(c.max_backoff_deg))
        if c.constant_variance > 0:
            blocks = constant_covariance(ocp, c.constant_variance)
            b.covariance = lambda: blocks
        b.state_index = 12
        return b

    # -- error measurement
    def acceleration_filter(self) -> ConstantAccelerationFilter:
        return ConstantAccelerationFilter.from_config(self.est_cfg.table("filter"))

    def measurement(self, input_names: list[str]) -> ErrorMeasurement:
        """y = alpha_ddot_hat - f_n(x_o, f_ee) (row 1 of the nominal DoorHinge), z = (alpha, alpha_dot)."""
        return ErrorMeasurement.from_config(self.est_cfg.table("error_measurement"), self.door.function("dynamics"),
                                            locations=lambda x, u: np.asarray(x, float)[0:2], output_rows=(1,))

    def acceleration_of_interest(self, a_hat: np.ndarray) -> list[float]:
        return [float(a_hat[0])]

    def rest_input(self) -> np.ndarray:
        """f_ee (3,) N before any plan: none."""
        return np.zeros(3)

    # -- MPC
    def build_ocp(self, body: RigidBody, error_model: ErrorModel, q0: np.ndarray) -> Ocp:
        return build_ocp(self.settings, body, self.door, error_model)

    def mpc_state(self, x_base: np.ndarray, object_q: np.ndarray, object_v: np.ndarray) -> np.ndarray:
        return np.concatenate([x_base[0:12], [float(object_q[0]), float(object_v[0])]])

    def set_origin(self, object_q: np.ndarray) -> None:
        """The door's reference is absolute: nothing to anchor."""

    def reference(self, t_stages: np.ndarray) -> np.ndarray:
        a_des, ad_des = door_reference(self.points, t_stages, self.period_s)
        return np.stack([a_des, ad_des], axis=1)

    heading_frame = True

    def rotate_object_states(self, x_o: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(alpha, alpha_dot): angles about the hinge, the same in any frame turned about z."""
        return np.array(x_o, float)

    def guided_base_reference(self, base_ref: np.ndarray, ref: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """Walking: the base turns with the door about its hinge, by the reference angle: the
        robot, the handle and the panel keep the pose they had at alpha = 0 relative to each
        other (the arm's start reach, the pull along the same body axis, the panel where it
        was, clear of the robot), the base walking a circle about the hinge."""
        out = base_ref.copy()
        o, axis = self.door.hinge_position, self.door.hinge_axis
        turn = float(axis[2])                           # +-1: the door's axis is vertical
        for k in range(ref.shape[0]):
            alpha, rate = float(ref[k, 0]), float(ref[k, 1])
            c, s_ = math.cos(turn * alpha), math.sin(turn * alpha)
            r = base_ref[k, 0:3] - o
            r_turned = np.array([c * r[0] - s_ * r[1], s_ * r[0] + c * r[1], r[2]])
            out[k, 0:2] = o[0:2] + r_turned[0:2]
            out[k, 5] = base_ref[k, 5] + turn * alpha
            w = np.array([0.0, 0.0, turn * rate])
            out[k, 6:9] = base_ref[k, 6:9] + np.cross(w, r_turned)
            out[k, 9:12] = base_ref[k, 9:12] + w
        return out

    def start_object_state(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The door at the start: closed, at rest (rad, rad/s)."""
        return np.zeros(1), np.zeros(1)

    def grasp_point(self, object_q_true: np.ndarray) -> np.ndarray:
        return self.handle_kinematics(float(object_q_true[0]), 0.0, 0.0)[0]

    # -- whole-body QP
    def end_effector_target(self, x: np.ndarray, u: np.ndarray, error_model: ErrorModel,
                            k: np.ndarray) -> EndEffectorTarget:
        """The handle's planned position, velocity and acceleration (alpha_ddot = f_n + e(z; K))."""
        f_ee = u[IDX_EE_FORCE]
        a_s, ad_s = float(x[12]), float(x[13])
        add_s = float(self.dynamics((a_s, ad_s), f_ee, 0.0)[0][1]) + error_mean(error_model, [a_s, ad_s], k)
        p_h, v_h, acc_h = self.handle_kinematics(a_s, ad_s, add_s)
        return EndEffectorTarget(p_h, v_h, acc_h, f_ee)

    def arm_reference(self, q: np.ndarray, v: np.ndarray, arm_q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The measured arm joints (the end-effector task places the arm on the handle)."""
        return q[ARM_Q].copy(), v[ARM_V].copy()

    # -- controllers
    def ground_truth_model(self, task: str, task_overrides: dict | None = None) -> tuple[ErrorModel, np.ndarray]:
        """The task's passive hinge torques over the nominal inertia, e = (-k alpha - d alpha_dot -
        tau_c tanh(alpha_dot / v_c)) / I, K = -(k, d, tau_c) / I; the human pushes (time, not
        state) and the box's extra inertia are not representable and stay out."""
        k, d, tau_c = task_passive_coefficients(task)
        inertia = self.settings.door.inertia_kg_m2
        v_c = self.settings.ground_truth.coulomb_smoothing_rad_s
        comp = ComponentModel(DoorPassiveFeatures(v_c), prior_var=[1.0] * 3, noise_var=[1.0])
        model = ErrorModel([comp], input_names=INPUT_NAMES, output_names=OUTPUT_NAMES, method="ground_truth")
        return model, -np.array([k, d, tau_c]) / inertia

    # -- evaluation
    def summarise(self, log) -> dict:
        """Door-angle tracking (true angle against alpha_des; rad unless _deg) and the cost (Eq. 11)."""
        c = self.settings.cost
        q_a, q_ad = c.q_alpha, c.q_alpha_dot
        r_ee = np.array(c.r_ee)
        dt = 1.0 / self.settings.closed_loop.mpc_rate_hz
        alpha_true, alpha_des, alpha_dot_des = log.object_q_true[:, 0], log.object_ref[:, 0], log.object_ref[:, 1]
        e = alpha_des - alpha_true
        e_dot = alpha_dot_des - log.object_v[:, 0]
        tracking_cost = float(dt * 0.5 * np.sum(q_a * e ** 2 + q_ad * e_dot ** 2))
        grasp = log.grasp_error_m
        return {
            "tracking_rmse": float(np.sqrt(np.mean(e ** 2))),
            "tracking_rmse_deg": float(np.degrees(np.sqrt(np.mean(e ** 2)))),
            "final_error": float(abs(e[-1])),
            "final_angle_rad": float(alpha_true[-1]),
            "final_angle_deg": float(np.degrees(alpha_true[-1])),
            "max_angle_deg": float(np.degrees(alpha_true.max())),
            "desired_final_angle_deg": float(np.degrees(alpha_des[-1])),
            "closed_loop_cost": tracking_cost + float(dt * 0.5 * np.sum(log.f_ee_applied_n ** 2 * r_ee)),
            "tracking_cost": tracking_cost,
            # (None from a recording: the node set does not log the true grasp error)
            "grasp_error_max": float(np.max(grasp)) if np.isfinite(grasp).any() else None,
            "ee_force_max": float(np.linalg.norm(log.f_ee_applied_n, axis=1).max()),
            **stop_figures(alpha_true, stop_angle(self.settings)),
        }

    def plot_tracking(self, ax, log) -> str:
        """The true angle and the desired; with [mpc.door_stop] the stop; with a cautious run the
        planned angle CAUTION_LOOKAHEAD stages ahead (drawn at its predicted time) with its
        +- beta std band."""
        ax.plot(log.t_s, np.degrees(log.object_q_true[:, 0]), label="door angle")
        ax.plot(log.t_s, np.degrees(log.object_ref[:, 0]), "--", label="desired")
        caution = getattr(log, "caution", None)
        if caution:
            k = min(CAUTION_LOOKAHEAD, caution["backoff"].shape[1] - 1)
            t_ahead = np.asarray(caution["t"]) + k * caution["dt"]
            mid, band = np.degrees(caution["planned"][:, k]), np.degrees(caution["backoff"][:, k])
            ax.plot(t_ahead, mid, ":", label=f"planned {k * caution['dt']:.2f} s ahead")
            ax.fill_between(t_ahead, mid - band, mid + band, alpha=0.25,
                            label=f"+- beta std (beta = {caution['beta']:.2f})")
        if self.settings.mpc.stop_enabled:
            ax.axhline(math.degrees(stop_angle(self.settings)), color="k", lw=0.8, label="door stop")
        ax.set_ylabel("alpha [deg]")
        return "door_angle"
