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
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ErrorModel
from robot_stack.mpc.ocp import Ocp

FEET = ("FR", "FL", "RR", "RL")
BASE_STATES = ["px", "py", "pz", "thx", "thy", "thz", "vx", "vy", "vz", "wx", "wy", "wz"]
LOAD_STATES = ["pox", "poy", "poz", "vox", "voy", "voz"]
STATES = BASE_STATES + LOAD_STATES
INPUTS = [f"f{foot}_{a}" for foot in FEET for a in "xyz"] + ["fee_x", "fee_y", "fee_z"]
NX, NU = len(STATES), len(INPUTS)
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


def build_ocp(cfg: Config, body: RigidBody, error_model: ErrorModel) -> Ocp:
    """The load-carrying OCP from the scenario config's [model], [ocp], [cost], [bounds] tables.

    Parameters per stage: feet (12, m, world), com_offset (3, m), x_ref (18), u_ref (15),
    q (18), r (15), q_N (18), K (the error model's coefficients).
    """
    m_cfg, o_cfg, b_cfg = cfg.table("model"), cfg.table("ocp"), cfg.table("bounds")
    m_load, g = m_cfg.positive("load_mass_kg"), m_cfg.positive("gravity_m_s2")
    ocp = Ocp(o_cfg.string("name"), STATES, INPUTS)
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
    # Foot forces are priced against the static share; f_ee against zero (paper Eq. 11).
    u_res = ca.vertcat(u[0:12] - u_ref[0:12], u[12:15])
    ocp.set_stage_cost(ca.vertcat(x - x_ref, u_res), ca.vertcat(q, r))
    ocp.set_terminal_cost(x - x_ref, q_N)
    mu, l1, l2 = b_cfg.positive("mu"), b_cfg.number("soft_l1", min=0.0), b_cfg.number("soft_l2", min=0.0)
    cone = []
    for i in range(4):
        fx, fy, fz = u[3 * i], u[3 * i + 1], u[3 * i + 2]
        cone += [mu * fz - fx, mu * fz + fx, mu * fz - fy, mu * fz + fy]
    ocp.add_constraint(ca.vertcat(*cone), 0.0, np.inf, soft=True, l1=l1, l2=l2, name="friction_pyramids")
    ocp.bound_inputs([f"f{f}_z" for f in FEET], [b_cfg.positive("fz_min_n")] * 4, [np.inf] * 4,
                     soft=True, l1=l1, l2=l2)
    f_max = b_cfg.positive("ee_force_max_n")
    ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-f_max] * 3, [f_max] * 3)
    ocp.add_constraint(x[12:15] - x[0:3], b_cfg.vector("reach_min_m", length=3), b_cfg.vector("reach_max_m", length=3),
                       soft=True, l1=l1, l2=l2, name="arm_reach")
    ocp.set_horizon(o_cfg)
    return ocp
