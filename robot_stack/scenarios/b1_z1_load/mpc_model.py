"""The MPC of B1 + Z1 carrying a load: a single rigid body of the robot plus a point-mass load.

Why a reduction. A quadruped-manipulator-sized OCP (full centroidal dynamics with the
joint kinematics: 32 states, 33 inputs) takes 6-10 ms median and 11-19 ms p99 per RTI
step at N = 20 with the HPIPM of the casadi wheel (generic BLASFEO; FIELD-NOTES, "MPC"):
over or at the 14 ms budget of a 70 Hz loop that shares two cores with the plant, the
estimator and the 400 Hz whole-body QP. QP cost grows with the cube of the state size,
and OCS2's legged default is likewise a single rigid body. The task is standing
manipulation (four feet in contact, small base motion), so the model keeps what the plan
needs and leaves the joint kinematics to the whole-body QP (robot_stack.wbc), which
tracks the plan's base pose, foot forces, end-effector position and force:

- robot: one rigid body of total mass M and composite inertia I (both from Pinocchio at
  the standing configuration), state base position p_b, small-angle rotation vector
  theta (world axes; standing keeps it within a few degrees, so theta_dot = omega and
  the gyroscopic term omega x I omega, second order in omega, are dropped), base linear
  velocity v_b and angular velocity omega (world). The CoM sits at p_b + c (c a
  parameter, measured every tick), the stance feet at r_i (parameters, measured).
- load: point mass m, state p_o, v_o (world); v_o_dot = f_ee / m + g + B_e e(z; K), the
  learned error on the vertical row, z = load height.
- inputs: the ground forces on the four feet f_i (FR, FL, RR, RL, world) and the force
  f_ee of the gripper on the load (world); the load pushes the robot with -f_ee at p_o.
- the end effector stays on the object by construction: the arm's end-effector position
  is p_o (the WBC tracks it), and the arm's workspace is a soft box on p_o - p_b.

    M v_b_dot = sum_i f_i - f_ee + M g
    I omega_dot = sum_i (r_i - p_b - c) x f_i + (p_o - p_b - c) x (-f_ee)

Cost l = l_r + l_o with l_r on base pose and velocity and the foot forces (to the static
share M g / 4 + m g / 4) and l_o = 1/2 (x_o - x_o_des)' Q_o (x_o - x_o_des) + 1/2 f_ee' R_ee f_ee
(paper Eq. 11). Soft friction pyramids on the stance feet, a hard box on f_ee.

Joint limits without joint states (joint_limits.py). The reduction has no joint angles,
but with the stance feet fixed and the motion quasi-static both limits map onto its
variables:

- torques are linear in the inputs, tau_leg_i = g_leg_i(q) - J_foot_i(q)^T f_i and
  tau_arm = g_arm(q) + J_ee(q)^T f_ee; the Jacobian blocks and g come from Pinocchio at the
  estimated q every MPC tick (parameters J_legs, J_arm, tau_gravity) and soft rows keep
  |tau| <= torque_limit_scale * the URDF effort on all 18 leg and arm joints. Dropped: the
  joint inertial terms and the change of J over the horizon (the base moves millimetres).
- leg joint angles are a function of the base pose alone: a soft box on (p_b, theta)
  around the standing pose, sized by the legs' inverse kinematics so that every leg
  joint stays `leg_joint_margin_rad` inside its range on the whole box (corners checked).
- the arm's six joints reach a 3D target redundantly; their proxy is the soft reach box on
  p_o - p_b (the WBC resolves the redundancy inside the joint limits).

The soft rows are grouped and each group shares one slack input (s_friction in N for the
20 friction / minimum-normal-force rows; s_limits for the reach, torque and base-pose rows,
all as fractions of their range): the slack is the group's largest violation (an
infinity-norm exact penalty). With one slack per row, as before, the 24 new rows tripled
the HPIPM step; shared, the step with the limits costs about what it did without them.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ErrorModel
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1_load import joint_limits as jl

FEET = ("FR", "FL", "RR", "RL")
BASE_STATES = ["px", "py", "pz", "thx", "thy", "thz", "vx", "vy", "vz", "wx", "wy", "wz"]
LOAD_STATES = ["pox", "poy", "poz", "vox", "voy", "voz"]
STATES = BASE_STATES + LOAD_STATES
INPUTS = [f"f{foot}_{a}" for foot in FEET for a in "xyz"] + ["fee_x", "fee_y", "fee_z"]
NX, NU = len(STATES), len(INPUTS)
SLACK_INPUTS = ["s_friction", "s_limits"]   # the soft rows' shared slacks (N; fraction of range)
IDX_LOAD_POS = slice(12, 15)
IDX_LOAD_VEL = slice(15, 18)
IDX_EE_FORCE = slice(12, 15)


@dataclass(frozen=True)
class RigidBody:
    """The robot's mass (kg) and composite inertia about its CoM (3, 3) kg m^2, world axes."""

    mass: float
    inertia: np.ndarray


def skew(a: ca.SX) -> ca.SX:
    """The cross-product matrix of a 3-vector."""
    return ca.vertcat(ca.horzcat(0, -a[2], a[1]), ca.horzcat(a[2], 0, -a[0]), ca.horzcat(-a[1], a[0], 0))


def nominal_dynamics(x, u, feet_world, com_offset, body: RigidBody, load_mass: float, g: float):
    """x_dot = f_n(x, u) of the module docstring (CasADi or numpy inputs -> CasADi column)."""
    x, u = ca.SX(x) if not isinstance(x, ca.SX) else x, ca.SX(u) if not isinstance(u, ca.SX) else u
    p_b, omega, v_b = x[0:3], x[9:12], x[6:9]
    p_o, v_o = x[12:15], x[15:18]
    f_ee = u[12:15]
    gravity = ca.vertcat(0, 0, -g)
    com = p_b + com_offset
    force = -f_ee
    torque = ca.cross(p_o - com, -f_ee)
    for i in range(4):
        f_i = u[3 * i: 3 * i + 3]
        force = force + f_i
        torque = torque + ca.cross(feet_world[3 * i: 3 * i + 3] - com, f_i)
    v_b_dot = force / body.mass + gravity
    omega_dot = ca.solve(ca.DM(body.inertia), torque)
    v_o_dot = f_ee / load_mass + gravity
    return ca.vertcat(v_b, omega, v_b_dot, omega_dot, v_o, v_o_dot)


def static_foot_force(body: RigidBody, load_mass: float, g: float) -> float:
    """N: the vertical force per foot that holds robot and load still (equal shares)."""
    return (body.mass + load_mass) * g / 4.0


def state_weights(cfg: Config) -> np.ndarray:
    c = cfg.table("cost")
    return np.concatenate([c.vector("q_base_pos", length=3), c.vector("q_base_rot", length=3),
                           c.vector("q_base_vel", length=3), c.vector("q_base_omega", length=3),
                           c.vector("q_load_pos", length=3), c.vector("q_load_vel", length=3)])


def input_weights(cfg: Config) -> np.ndarray:
    c = cfg.table("cost")
    return np.concatenate([np.full(12, c.positive("r_foot_force")), c.vector("r_ee", length=3)])


def build_ocp(cfg: Config, body: RigidBody, error_model: ErrorModel, limits: jl.JointLimits | None = None) -> Ocp:
    """The load-carrying OCP from the scenario config's [model], [ocp], [cost], [bounds] tables.

    Inputs: INPUTS (15 forces) then SLACK_INPUTS (s_friction N, s_limits fraction).
    Parameters per stage: feet (12, m, world), com_offset (3, m), x_ref (18), u_ref (15),
    q (18), r (15), q_N (18), K (the error model's coefficients); with `limits` also
    J_legs (36), J_arm (18), tau_gravity (18) (joint_limits.TorqueMap) and base_pose0 (6,
    the standing (p_b, theta) the base-pose box is centred on). Without `limits` the OCP
    has no torque or leg-joint rows (the reach box and friction rows stay).
    """
    m_cfg, o_cfg, b_cfg = cfg.table("model"), cfg.table("ocp"), cfg.table("bounds")
    m_load, g = m_cfg.positive("load_mass_kg"), m_cfg.positive("gravity_m_s2")
    ocp = Ocp(o_cfg.string("name"), STATES, INPUTS + SLACK_INPUTS)
    ocp.set_horizon(o_cfg)
    x, u = ocp.x, ocp.u
    feet = ocp.parameter("feet", 12, np.zeros(12))
    com_offset = ocp.parameter("com_offset", 3, np.zeros(3))
    f_static = static_foot_force(body, m_load, g)
    u_ref_default = np.zeros(NU)
    u_ref_default[2:12:3] = f_static
    x_ref = ocp.parameter("x_ref", NX, np.zeros(NX))
    u_ref = ocp.parameter("u_ref", NU, u_ref_default)
    q = ocp.parameter("q", NX, state_weights(cfg))
    r = ocp.parameter("r", NU, input_weights(cfg))
    q_N = ocp.parameter("q_N", NX, cfg.table("cost").positive("terminal_scale") * state_weights(cfg))
    ocp.set_dynamics(nominal_dynamics(x, u, feet, com_offset, body, m_load, g))
    ocp.add_error_model(error_model, target_states=["voz"], z_names=["poz", "voz"][:error_model.input_dim], parameter="K")

    # Soft rows, grouped so that each group shares one slack input s >= 0 (an
    # infinity-norm exact penalty): per-row slacks (one QP input each) made the HPIPM
    # step 1.7-3x slower once the 24 joint-limit rows came in.
    s_fric, s_lim = ocp.input("s_friction"), ocp.input("s_limits")
    ocp.bound_inputs(SLACK_INPUTS, [0.0, 0.0], [np.inf, np.inf])
    # friction pyramids and the minimum normal force (N): one slack for the four feet
    mu, fz_min = b_cfg.positive("mu"), b_cfg.positive("fz_min_n")
    fric = []
    for i in range(4):
        fx, fy, fz = u[3 * i], u[3 * i + 1], u[3 * i + 2]
        fric += [mu * fz - fx, mu * fz + fx, mu * fz - fy, mu * fz + fy, fz - fz_min]
    add_shared_slack_rows(ocp, ca.vertcat(*fric), 0.0, np.inf, s_fric, "friction")
    f_max = b_cfg.positive("ee_force_max_n")
    ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-f_max] * 3, [f_max] * 3)
    # limits as fractions of their range in [-1, 1]: arm reach box on p_o - p_b (the
    # arm's joint-limit proxy), and with `limits` the joint torques and the base-pose box
    reach_lo, reach_hi = b_cfg.vector("reach_min_m", length=3), b_cfg.vector("reach_max_m", length=3)
    frac = [box_fraction(x[12:15] - x[0:3], np.zeros(3), reach_lo, reach_hi)]
    if limits is not None:
        frac += joint_limit_fractions(ocp, limits)
    add_shared_slack_rows(ocp, ca.vertcat(*frac), -1.0, 1.0, s_lim, "limits")

    # Cost. Foot forces are priced against the static share; f_ee against zero (paper
    # Eq. 11). Each slack s is priced l1 s + l2 s^2 / 2 per stage as a least-squares
    # term: dt/2 w (s + c)^2 = dt w c s + dt w s^2 / 2 + const with w = l2 / dt, c = l1 / l2.
    dt = ocp.T / ocp.N
    u_res = ca.vertcat(u[0:12] - u_ref[0:12], u[12:15])
    l1f, l2f = b_cfg.number("soft_l1", min=0.0), b_cfg.positive("soft_l2")
    l1l, l2l = b_cfg.number("limits_l1", min=0.0), b_cfg.positive("limits_l2")
    residual = ca.vertcat(x - x_ref, u_res, s_fric + l1f / l2f, s_lim + l1l / l2l)
    ocp.set_stage_cost(residual, ca.vertcat(q, r, l2f / dt, l2l / dt))
    ocp.set_terminal_cost(x - x_ref, q_N)
    return ocp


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


def joint_limit_fractions(ocp: Ocp, limits: jl.JointLimits) -> list[ca.SX]:
    """[tau / tau_max (18), base-pose box fraction (6)] with their parameter blocks added:
    joint torques from joint_limits.joint_torques; base pose (p_b, theta) - base_pose0 in
    [base_box_lo, base_box_hi]."""
    tau_max = np.asarray(limits.tau_max, float)
    if tau_max.shape != (jl.N_TAU,) or np.any(tau_max <= 0):
        raise ValueError(f"limits.tau_max must be ({jl.N_TAU},) positive, got {tau_max}")
    lo, hi = np.asarray(limits.base_box_lo, float), np.asarray(limits.base_box_hi, float)
    if lo.shape != (6,) or hi.shape != (6,):
        raise ValueError("limits.base_box_lo / base_box_hi must be (6,)")
    P = {name: ocp.parameter(name, size, np.zeros(size)) for name, size in jl.TORQUE_PARAMETERS.items()}
    tau = jl.joint_torques(ocp.u, P["J_legs"], P["J_arm"], P["tau_gravity"])
    pose0 = ocp.parameter("base_pose0", 6, np.zeros(6))
    return [tau / ca.DM(tau_max), box_fraction(ocp.x[0:6], pose0, lo, hi)]
