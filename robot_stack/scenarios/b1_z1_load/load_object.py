"""The load of b1_z1_load as a ManipulatedObject: a point mass in the gripper (paper Sec. IV-A).

MPC object state x_o = (p_o, v_o) (world, m, m/s); the gripper's force f_ee acts on it:

    v_o_dot = f_ee / m + g + B_e e(z; K)

with the learned error on the vertical row at z = the load's height (and, for the sin + exp
tasks, its vertical velocity). The end effector stays on the load by construction (its
planned position is p_o; the whole-body QP tracks it), and the arm's workspace is a soft box
on p_o - p_b. Joint limits without joint states: joint_limits.py of the core (torques linear
in the foot and gripper forces, leg joints as a box on the base pose).

Cost l = l_r + l_o: l_r on the base pose and velocity and on the foot forces (to the static
share (M + m) g / 4); l_o = 1/2 (x_o - x_o_des)' Q_o (x_o - x_o_des) + 1/2 f_ee' R_ee f_ee
(paper Eq. 11). The soft rows are grouped and each group shares one slack input (s_friction,
N, for the 20 friction and minimum-normal-force rows; s_limits for the reach, torque and
base-pose rows as fractions of their range): the group's largest violation is priced, an
infinity-norm exact penalty; one slack per row made the HPIPM step 1.7-3x slower.

The reference: the load's height (and lateral position) offset from where it was at the
first tick, piecewise constant ([closed_loop] height_reference / lateral_reference rows
[start time s, offset m]; the training sweep's [collect] height_reference in phase "collect").
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorMeasurement
from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel, TrigFeatures
from robot_stack.models import robot
from robot_stack.models.object_models import PointMassLoad
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1 import joint_limits as jl
from robot_stack.scenarios.b1_z1.heading_frame import rotate_base_states, rotate_vectors
from robot_stack.scenarios.b1_z1.loop import error_mean
from robot_stack.scenarios.b1_z1.object_model import EndEffectorTarget, ManipulatedObject
from robot_stack.scenarios.b1_z1.rigid_body import (BASE_STATES, FORCE_INPUTS, IDX_EE_FORCE, RigidBody,
                                                    add_robot_parameters, apply_horizon, base_dynamics,
                                                    stance_masked_forces)
from robot_stack.scenarios.b1_z1_load.load_settings import LoadCostSettings, LoadScenarioSettings
from robot_stack.scenarios.b1_z1_load.sin_exp_features import SinExpFeatures

LOAD_STATES = ["pox", "poy", "poz", "vox", "voy", "voz"]
STATES = BASE_STATES + LOAD_STATES
INPUTS = list(FORCE_INPUTS)
NX, NU = len(STATES), len(INPUTS)
SLACK_INPUTS = ["s_friction", "s_limits"]   # the soft rows' shared slacks (N; fraction of range)
INPUT_NAMES = ["load_z"]
INPUT_NAMES_2D = ["load_z", "load_vz"]       # the sin + exp task's error depends on the vertical velocity too
OUTPUT_NAMES = ["load_acc_z"]


def nominal_dynamics(x, u, feet_world, com_offset, body: RigidBody, load_mass: float, g: float,
                     stance: ca.SX | None = None) -> ca.SX:
    """x_dot = f_n(x, u) (18,) of the module docstring (CasADi or numpy inputs -> CasADi column);
    `stance` (4,) masks the foot forces (rigid_body.stance_masked_forces)."""
    x, u = ca.SX(x) if not isinstance(x, ca.SX) else x, ca.SX(u) if not isinstance(u, ca.SX) else u
    p_o, v_o = x[12:15], x[15:18]
    base = base_dynamics(x, u, p_o, feet_world, com_offset, body, g, stance)
    v_o_dot = u[12:15] / load_mass + ca.vertcat(0, 0, -g)
    return ca.vertcat(base, v_o, v_o_dot)


def static_foot_force(body: RigidBody, load_mass: float, g: float) -> float:
    """N: the vertical force per foot that holds robot and load still (equal shares)."""
    return (body.mass + load_mass) * g / 4.0


def state_weights(c: LoadCostSettings) -> np.ndarray:
    """Q (18,) of the stage cost: base pose and velocity, then the load's position and velocity."""
    return np.concatenate([c.q_base_pos, c.q_base_rot, c.q_base_vel, c.q_base_omega, c.q_load_pos, c.q_load_vel])


def input_weights(c: LoadCostSettings) -> np.ndarray:
    """R (15,) of the stage cost: the foot forces (against their static share), then f_ee."""
    return np.concatenate([np.full(12, c.r_foot_force), c.r_ee])


def box_fraction(v: ca.SX, center: ca.SX | np.ndarray, lo: np.ndarray, hi: np.ndarray) -> ca.SX:
    """Where v - center sits in the box [lo, hi]: -1 at lo, +1 at hi (lo < hi elementwise)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if np.any(hi - lo <= 0):
        raise ValueError(f"box bounds need lo < hi, got lo={lo}, hi={hi}")
    return (2.0 * (v - center) - ca.DM(hi + lo)) / ca.DM(hi - lo)


def add_shared_slack_rows(ocp: Ocp, rows: ca.SX, lb: float, ub: float, s: ca.SX, name: str) -> None:
    """Hard QP rows lb - s <= rows <= ub + s (finite sides only) with one slack input s >= 0."""
    if np.isfinite(ub):
        ocp.add_constraint(rows - s, -np.inf, ub, name=f"{name}_upper")
    if np.isfinite(lb):
        ocp.add_constraint(rows + s, lb, np.inf, name=f"{name}_lower")


def joint_limit_fractions(ocp: Ocp, limits: jl.JointLimits, stance: ca.SX | None = None) -> list[ca.SX]:
    """[tau / tau_max (18), base-pose box fraction (6)] with their parameter blocks added; the
    torques of the foot forces masked by `stance` (4,)."""
    tau_max = np.asarray(limits.tau_max, float)
    if tau_max.shape != (jl.N_TAU,) or np.any(tau_max <= 0):
        raise ValueError(f"limits.tau_max must be ({jl.N_TAU},) positive, got {tau_max}")
    lo, hi = np.asarray(limits.base_box_lo, float), np.asarray(limits.base_box_hi, float)
    if lo.shape != (6,) or hi.shape != (6,):
        raise ValueError("limits.base_box_lo / base_box_hi must be (6,)")
    P = {name: ocp.parameter(name, size, np.zeros(size)) for name, size in jl.TORQUE_PARAMETERS.items()}
    tau = jl.joint_torques(stance_masked_forces(ocp.u, stance), P["J_legs"], P["J_arm"], P["tau_gravity"])
    pose0 = ocp.parameter("base_pose0", 6, np.zeros(6))
    return [tau / ca.DM(tau_max), box_fraction(ocp.x[0:6], pose0, lo, hi)]


def build_ocp(settings: LoadScenarioSettings, body: RigidBody, error_model: ErrorModel,
              limits: jl.JointLimits | None = None) -> Ocp:
    """The load-carrying OCP from the scenario's [model], [ocp], [cost], [bounds] settings.

    Inputs: INPUTS (15 forces) then SLACK_INPUTS. Parameters per stage: feet (12, m, world),
    com_offset (3, m), x_ref (18), u_ref (15), q (18), r (15), q_N (18), K; with `limits` also
    J_legs (36), J_arm (18), tau_gravity (18) (joint_limits.TorqueMap) and base_pose0 (6).
    """
    b, c = settings.bounds, settings.cost
    m_load, g = settings.model.load_mass_kg, settings.model.gravity_m_s2
    ocp = Ocp(settings.ocp.name, STATES, INPUTS + SLACK_INPUTS)
    apply_horizon(ocp, settings.ocp)
    x, u = ocp.x, ocp.u
    p = add_robot_parameters(ocp, static_foot_force(body, m_load, g), state_weights(c), input_weights(c),
                             c.terminal_scale)
    ocp.set_dynamics(nominal_dynamics(x, u, p.feet, p.com_offset, body, m_load, g, p.stance))
    ocp.add_error_model(error_model, target_states=["voz"], z_names=["poz", "voz"][:error_model.input_dim], parameter="K")
    s_fric, s_lim = ocp.input("s_friction"), ocp.input("s_limits")
    ocp.bound_inputs(SLACK_INPUTS, [0.0, 0.0], [np.inf, np.inf])
    mu, fz_min = b.mu, b.fz_min_n
    fric = []
    for i in range(4):
        fx, fy, fz = u[3 * i], u[3 * i + 1], u[3 * i + 2]
        fric += [mu * fz - fx, mu * fz + fx, mu * fz - fy, mu * fz + fy, fz - fz_min]
    add_shared_slack_rows(ocp, ca.vertcat(*fric), 0.0, np.inf, s_fric, "friction")
    f_max = b.ee_force_max_n
    ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-f_max] * 3, [f_max] * 3)
    reach_lo, reach_hi = b.reach_min_m, b.reach_max_m
    frac = [box_fraction(x[12:15] - x[0:3], np.zeros(3), reach_lo, reach_hi)]
    if limits is not None:
        frac += joint_limit_fractions(ocp, limits, p.stance)
    add_shared_slack_rows(ocp, ca.vertcat(*frac), -1.0, 1.0, s_lim, "limits")
    # Each slack s is priced l1 s + l2 s^2 / 2 per stage as a least-squares term:
    # dt/2 w (s + c)^2 = dt w c s + dt w s^2 / 2 + const with w = l2 / dt, c = l1 / l2.
    dt = ocp.T / ocp.N
    u_res = ca.vertcat(u[0:12] - p.u_ref[0:12], u[12:15])
    l1f, l2f = b.soft_l1, b.soft_l2
    l1l, l2l = b.limits_l1, b.limits_l2
    residual = ca.vertcat(x - p.x_ref, u_res, s_fric + l1f / l2f, s_lim + l1l / l2l)
    ocp.set_stage_cost(residual, ca.vertcat(p.q, p.r, l2f / dt, l2l / dt))
    ocp.set_terminal_cost(x - p.x_ref, p.q_N)
    return ocp


def step_reference(rows, t: np.ndarray, key: str) -> np.ndarray:
    """Piecewise-constant offsets (m) at times t from rows [start time s, offset m] (`key` names them)."""
    if not rows or any(len(r) != 2 for r in rows):
        raise ValueError(f"{key} must be a non-empty list of [start time s, offset m] rows")
    starts = np.array([float(r[0]) for r in rows])
    offsets = np.array([float(r[1]) for r in rows])
    idx = np.searchsorted(starts, np.asarray(t, float), side="right") - 1
    return offsets[np.clip(idx, 0, len(offsets) - 1)]


class LoadObject(ManipulatedObject):
    """The point-mass load (configs/scenarios/b1_z1_load.toml [model]): see the module docstring."""

    name = "b1_z1_load"
    input_names = INPUT_NAMES
    output_names = OUTPUT_NAMES
    n_object_q = 3
    FILTER_CONFIG = "load_acceleration.toml"
    Z_ROWS = (2, 5)     # the error model's input locations in x_o: load height, vertical velocity
    OUTPUT_ROWS = (5,)  # the error acts on the vertical acceleration of x_o_dot = [v_o; v_o_dot]

    def __init__(self, settings: LoadScenarioSettings, phase: str = "run", q0: np.ndarray | None = None) -> None:
        super().__init__(settings, phase)
        self.mass, self.g = settings.model.load_mass_kg, settings.model.gravity_m_s2
        table = settings.collect if phase == "collect" else settings.closed_loop
        self.height_rows = table.height_reference
        self.lateral_rows = settings.closed_loop.lateral_reference
        self.joint_limits: jl.JointLimits | None = None
        self.torque_map: jl.TorqueMap | None = None
        self.origin = np.zeros(3)
        self._model = robot("b1_z1")
        self._data = self._model.createData()

    # -- error measurement
    def acceleration_filter(self) -> ConstantAccelerationFilter:
        est_cfg = Config.load(repo_configs_dir() / "estimation" / self.FILTER_CONFIG)
        return ConstantAccelerationFilter.from_config(est_cfg.table("filter"))

    def measurement(self, input_names: list[str]) -> ErrorMeasurement:
        """y = a_hat - f_n(x_o, f_ee) on the vertical row, z = the named locations (load height first)."""
        rows = list(self.Z_ROWS[:len(input_names)])
        return ErrorMeasurement(PointMassLoad(self.mass, [0.0, 0.0, -self.g]).function("dynamics"),
                                input_names=list(input_names), output_names=list(OUTPUT_NAMES),
                                locations=lambda x, u: x[rows], output_rows=self.OUTPUT_ROWS)

    def acceleration_of_interest(self, a_hat: np.ndarray) -> list[float]:
        return [float(a_hat[2])]

    def rest_input(self) -> np.ndarray:
        """f_ee (3,) N before any plan: the load's weight held."""
        return np.array([0.0, 0.0, self.mass * self.g])

    # -- MPC
    def build_ocp(self, body: RigidBody, error_model: ErrorModel, q0: np.ndarray) -> Ocp:
        b = self.settings.bounds
        if b.joint_limits:
            self.joint_limits = jl.joint_limits_at(self._model, q0, b.torque_limit_scale, b.leg_joint_margin_rad,
                                                   b.base_box_search)
            self.torque_map = jl.TorqueMap(self._model)
        return build_ocp(self.settings, body, error_model, self.joint_limits)

    def mpc_state(self, x_base: np.ndarray, object_q: np.ndarray, object_v: np.ndarray) -> np.ndarray:
        return np.concatenate([x_base, object_q, object_v])

    def set_origin(self, object_q: np.ndarray) -> None:
        self.origin = np.array(object_q, float)

    def reference(self, t_stages: np.ndarray) -> np.ndarray:
        """(p_o, v_o) references: the start position offset by the height / lateral rows, at rest."""
        ref = np.zeros((t_stages.size, 6))
        ref[:, 0] = self.origin[0]
        ref[:, 1] = self.origin[1] + step_reference(self.lateral_rows, t_stages, "closed_loop.lateral_reference")
        ref[:, 2] = self.origin[2] + step_reference(self.height_rows, t_stages, "height_reference")
        return ref

    def stage_parameters(self, q: np.ndarray, x_base_ref: np.ndarray) -> dict[str, np.ndarray] | None:
        """The joint-torque rows' maps at q and the base-pose box's centre (with joint limits): the
        base reference, (12,) or per stage (N+1, 12)."""
        if self.torque_map is None:
            return None
        params = self.torque_map.parameters(q)
        params["base_pose0"] = x_base_ref[..., 0:6]
        return params

    heading_frame = True

    def odometry_frame_state(self, object_q: np.ndarray, object_v: np.ndarray, q: np.ndarray,
                             v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The load is in the gripper: its x, y and their rates from the arm's kinematics at the
        estimated state (the tool point, as a robot without a world sensor would), its height and
        vertical rate from the sensors (the error model's inputs, unaffected by the drift)."""
        m, d = self._model, self._data
        pin.forwardKinematics(m, d, q, v)
        tool = m.getFrameId(jl.EE_FRAME)
        p = pin.updateFramePlacement(m, d, tool).translation
        vel = pin.getFrameVelocity(m, d, tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).linear
        oq, ov = np.array(object_q, float), np.array(object_v, float)
        oq[0:2], ov[0:2] = p[0:2], vel[0:2]
        return oq, ov

    def rotate_object_states(self, x_o: np.ndarray, R: np.ndarray) -> np.ndarray:
        """p_o, v_o turned (the error model's inputs, height and vertical velocity, are unchanged)."""
        return rotate_vectors(x_o, R)

    def rotate_stage_parameters(self, params: dict[str, np.ndarray], R: np.ndarray) -> dict[str, np.ndarray]:
        """The torque maps J (tau = J^T f, world) become R J; the base-pose box's centre turned."""
        if not params:
            return params
        out = dict(params)
        J_legs = np.concatenate([(R @ params["J_legs"][9 * i: 9 * i + 9].reshape(3, 3, order="F")).ravel(order="F")
                                 for i in range(4)])
        out["J_legs"] = J_legs
        out["J_arm"] = (R @ params["J_arm"].reshape(3, 6, order="F")).ravel(order="F")
        pose = np.asarray(params["base_pose0"], float)
        padded = np.zeros(pose.shape[:-1] + (12,))
        padded[..., 0:6] = pose
        out["base_pose0"] = rotate_base_states(padded, R)[..., 0:6]
        return out

    def carried_reference(self, ref: np.ndarray, base_ref: np.ndarray, anchor: np.ndarray) -> np.ndarray:
        """The load's reference carried by the moving base: its offset from the anchor's position
        turned by the base reference's yaw change and added to its position; its velocity the
        base's at that point (v + w x r)."""
        out = ref.copy()
        dyaw = base_ref[:, 5] - float(anchor[5])
        c, s = np.cos(dyaw), np.sin(dyaw)
        r = ref[:, 0:3] - anchor[0:3]
        r_turned = np.column_stack([c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1], r[:, 2]])
        out[:, 0:3] = base_ref[:, 0:3] + r_turned
        out[:, 3:6] = ref[:, 3:6] + base_ref[:, 6:9] + np.cross(base_ref[:, 9:12], r_turned)
        return out

    def start_object_state(self, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The load at the tool point of q0 (where the scene puts it), at rest."""
        pin.framesForwardKinematics(self._model, self._data, q0)
        return self._data.oMf[self._model.getFrameId(jl.EE_FRAME)].translation.copy(), np.zeros(3)

    def grasp_point(self, object_q_true: np.ndarray) -> np.ndarray:
        return np.asarray(object_q_true, float)

    # -- whole-body QP
    def end_effector_target(self, x: np.ndarray, u: np.ndarray, error_model: ErrorModel,
                            k: np.ndarray) -> EndEffectorTarget:
        """The load's planned position and velocity, its acceleration f_ee / m + g + e(z; K)."""
        f_ee = u[IDX_EE_FORCE]
        a_load = f_ee / self.mass + np.array([0.0, 0.0, -self.g])
        a_load[2] += error_mean(error_model, x[[14, 17]][:error_model.input_dim], k)
        return EndEffectorTarget(x[12:15], x[15:18], a_load, f_ee)

    # -- controllers
    def ground_truth_model(self, task: str, task_overrides: dict | None = None) -> tuple[ErrorModel, np.ndarray]:
        return ground_truth_model(task, self.mass, task_overrides)

    # -- evaluation
    def summarise(self, log) -> dict:
        """Tracking RMSE of the measured load position (m), the closed-loop cost (paper Eq. 11)."""
        c = self.settings.cost
        q_o = np.concatenate([c.q_load_pos, c.q_load_vel])
        r_ee = np.array(c.r_ee)
        dt = 1.0 / self.settings.closed_loop.mpc_rate_hz
        e_pos = log.object_q - log.object_ref[:, 0:3]
        e = np.hstack([e_pos, log.object_v - log.object_ref[:, 3:6]])   # (the velocity reference: 0 standing)
        tracking_cost = float(dt * 0.5 * np.sum(e * e * q_o))
        return {
            "tracking_rmse": float(np.sqrt(np.mean(np.sum(e_pos ** 2, axis=1)))),
            "tracking_rmse_z": float(np.sqrt(np.mean(e_pos[:, 2] ** 2))),
            "final_error": float(np.linalg.norm(e_pos[-1])),
            "closed_loop_cost": tracking_cost + float(dt * 0.5 * np.sum(log.f_ee_plan_n ** 2 * r_ee)),
            "tracking_cost": tracking_cost,
        }

    def plot_tracking(self, ax, log) -> str:
        ax.plot(log.t_s, log.object_q[:, 2], label="load height (measured)")
        ax.plot(log.t_s, log.object_ref[:, 2], "--", label="reference")
        ax.set_ylabel("z [m]")
        return "load_height"


def ground_truth_model(task_name: str, load_mass: float, task_overrides: dict | None = None) -> tuple[ErrorModel, np.ndarray]:
    """The task's disturbance force over the load mass as an error model with its exact K:
    constant (ConstantFeatures); a sin(2 pi w (z - h)) (TrigFeatures(w), K = [a cos(2 pi w h),
    -a sin(2 pi w h)] / m); the sin + exp task a sin(-2 pi wbar z0) + b exp(k . [z0, z0_dot]),
    z0 = z - h (SinExpFeatures with w = [-wbar, 0] on z = [load z, load vz]). ValueError otherwise."""
    from sim_bridge.tasks import load_task

    tables = load_task(task_name, **(task_overrides or {})).disturbance_tables()
    if len(tables) != 1:
        raise ValueError(f"ground_truth: task {task_name!r} has {len(tables)} disturbances; one is supported")
    d = tables[0]
    kind = d.string("type")
    names = INPUT_NAMES
    if kind == "load_force_constant":
        comp = ComponentModel(ConstantFeatures(1), prior_var=[1.0], noise_var=[1.0])
        k = np.array([d.number("value") / load_mass])
    elif kind == "load_force_sine":
        w, a, h = d.number("frequency"), d.number("amplitude"), d.number("height_offset", 0.0)
        comp = ComponentModel(TrigFeatures(np.array([[w]])), prior_var=[1.0, 1.0], noise_var=[1.0])
        k = np.array([a * math.cos(2 * math.pi * w * h), -a * math.sin(2 * math.pi * w * h)]) / load_mass
    elif kind == "load_force_sine_exp":
        a, b, h = d.number("amplitude"), d.number("exp_gain"), d.number("height_offset", 0.0)
        w, k_exp = -d.number("frequency"), d.vector("exponent", length=2)
        comp = ComponentModel(SinExpFeatures([w, 0.0], k_exp), prior_var=[1.0, 1.0, 1.0], noise_var=[1.0])
        k = np.array([a * math.cos(2 * math.pi * w * h), -a * math.sin(2 * math.pi * w * h),
                      b * math.exp(-k_exp[0] * h)]) / load_mass
        names = INPUT_NAMES_2D
    else:
        raise ValueError(f"ground_truth: disturbance type {kind!r} of task {task_name!r} is not representable "
                         "by this scenario's error models (supported: load_force_constant, load_force_sine, "
                         "load_force_sine_exp)")
    return ErrorModel([comp], input_names=names, output_names=OUTPUT_NAMES, method="ground_truth"), k
