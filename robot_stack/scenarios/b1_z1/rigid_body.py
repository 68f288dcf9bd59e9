"""The robot part of the B1 + Z1 manipulation MPC: one rigid body on four stance feet.

Why a reduction: a full centroidal OCP of this robot (32 states, 33 inputs) takes 6-10 ms
median and up to 19 ms p99 per RTI step at N = 20 with the HPIPM of the casadi wheel, at or
over the 14 ms budget of a 70 Hz loop that shares two cores with the plant, the estimator and
the 400 Hz whole-body QP; QP cost grows with the cube of the state size. Standing
manipulation keeps the base near its pose, so the plan needs the base and the contact forces
and leaves the joints to the whole-body QP, which tracks the plan's base pose, foot forces,
end-effector position and force.

State (12): base position p_b, small-angle rotation vector theta (world axes; theta_dot =
omega, the gyroscopic term omega x I omega dropped), base linear velocity v_b and angular
velocity omega (world). Inputs: the ground forces f_i on the four feet (FR, FL, RR, RL,
world) and the gripper's force f_ee on the object, which pushes back with -f_ee at the
contact point p_c:

    M v_b_dot = sum_i f_i - f_ee + M g
    I omega_dot = sum_i (r_i - p_b - c) x f_i + (p_c - p_b - c) x (-f_ee)

M, I from Pinocchio at the start posture; the CoM offset c and the feet r_i are OCP
parameters measured every tick.

Walking: the per-stage parameter `stance` (4,) (1 in stance, 0 in swing; a gait's contact
schedule sets it) multiplies each foot's force wherever it acts (`stance_masked_forces`:
the dynamics, the joint-torque rows), so a swing foot's force variable acts on nothing and
its cost (against its u_ref) keeps it at its floor; the plan's foot forces are read through
the same mask. A swing foot's position r_i at a stage is where it will touch down. Nothing
recompiles when the gait or its phase changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.wbc.plan import FOOT_NAMES

FEET = ("FR", "FL", "RR", "RL")
BASE_STATES = ["px", "py", "pz", "thx", "thy", "thz", "vx", "vy", "vz", "wx", "wy", "wz"]
FORCE_INPUTS = [f"f{foot}_{a}" for foot in FEET for a in "xyz"] + ["fee_x", "fee_y", "fee_z"]
N_BASE = len(BASE_STATES)
IDX_EE_FORCE = slice(12, 15)   # f_ee among the inputs


@dataclass(frozen=True)
class RigidBody:
    """The robot's mass (kg) and composite inertia about its CoM (3, 3) kg m^2, world axes."""

    mass: float
    inertia: np.ndarray


def rigid_body(model: pin.Model, q: np.ndarray) -> tuple[RigidBody, np.ndarray]:
    """Mass, composite inertia about the CoM (world axes) and CoM - base origin (world, m), at q."""
    data = model.createData()
    pin.ccrba(model, data, q, np.zeros(model.nv))
    com = pin.centerOfMass(model, data, q)
    return RigidBody(float(data.Ig.mass), np.array(data.Ig.inertia)), com - q[0:3]


def stance_masked_forces(u: ca.SX, stance: ca.SX | None) -> ca.SX:
    """u with each foot's force (rows 3i..3i+2) times stance[i] (4,); u itself without a stance."""
    if stance is None:
        return u
    rows = [stance[i] * u[3 * i: 3 * i + 3] for i in range(4)]
    return ca.vertcat(*rows, u[12:])


def base_dynamics(x: ca.SX, u: ca.SX, contact_world: ca.SX, feet_world: ca.SX, com_offset: ca.SX,
                  body: RigidBody, g: float, stance: ca.SX | None = None) -> ca.SX:
    """d/dt of the 12 base states (module docstring) with the object's reaction -f_ee at contact_world;
    with `stance` (4,) the foot forces masked by it (stance_masked_forces)."""
    u = stance_masked_forces(u, stance)
    p_b, omega, v_b = x[0:3], x[9:12], x[6:9]
    f_ee = u[12:15]
    gravity = ca.vertcat(0, 0, -g)
    com = p_b + com_offset
    force = -f_ee
    torque = ca.cross(contact_world - com, -f_ee)
    for i in range(4):
        f_i = u[3 * i: 3 * i + 3]
        force = force + f_i
        torque = torque + ca.cross(feet_world[3 * i: 3 * i + 3] - com, f_i)
    v_b_dot = force / body.mass + gravity
    omega_dot = ca.solve(ca.DM(body.inertia), torque)
    return ca.vertcat(v_b, omega, v_b_dot, omega_dot)


@dataclass(frozen=True)
class RobotParameters:
    """The per-stage OCP parameters every B1 + Z1 manipulation OCP declares (symbols), in this order:
    feet (12, m, world), com_offset (3, m), x_ref (nx), u_ref (nu, the static foot forces by
    default), the cost weights q (nx), r (nu), q_N (nx), and stance (4, 1 = in stance; all
    ones by default). The planner sets feet, com_offset, x_ref (and K, the error model's
    block) every tick; with a gait also stance and u_ref."""

    feet: ca.SX
    com_offset: ca.SX
    x_ref: ca.SX
    u_ref: ca.SX
    q: ca.SX
    r: ca.SX
    q_N: ca.SX
    stance: ca.SX


def add_robot_parameters(ocp, static_foot_force_n: float, state_weights: np.ndarray, input_weights: np.ndarray,
                         terminal_scale: float) -> RobotParameters:
    """Declare the RobotParameters blocks on `ocp` (inputs: the 15 forces first; the foot forces'
    reference is static_foot_force_n on each z row)."""
    nx, nu = len(state_weights), len(input_weights)
    feet = ocp.parameter("feet", 12, np.zeros(12))
    com_offset = ocp.parameter("com_offset", 3, np.zeros(3))
    u_ref_default = np.zeros(nu)
    u_ref_default[2:12:3] = static_foot_force_n
    x_ref = ocp.parameter("x_ref", nx, np.zeros(nx))
    u_ref = ocp.parameter("u_ref", nu, u_ref_default)
    q = ocp.parameter("q", nx, state_weights)
    r = ocp.parameter("r", nu, input_weights)
    q_N = ocp.parameter("q_N", nx, terminal_scale * state_weights)
    stance = ocp.parameter("stance", 4, np.ones(4))
    return RobotParameters(feet, com_offset, x_ref, u_ref, q, r, q_N, stance)


def apply_horizon(ocp, ocp_settings) -> None:
    """The OCP's discretisation from its [ocp] settings: N intervals over T_s seconds, RK4 sub-steps."""
    ocp.N = int(ocp_settings.N)
    ocp.T = float(ocp_settings.T_s)
    ocp.integrator_steps = int(ocp_settings.integrator_steps)


def foot_frame_ids(model: pin.Model) -> list[int]:
    """The Pinocchio frame ids of the four feet (FOOT_NAMES order; the body frame where one exists)."""
    return [model.getFrameId(n, pin.FrameType.BODY) if model.existFrame(n, pin.FrameType.BODY)
            else model.getFrameId(n) for n in FOOT_NAMES]


def base_vector(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """x_base (12,): position m, rotation vector rad (log3 of world <- base), world linear and
    angular velocity, m/s, rad/s, from the Pinocchio state (q, v) (no kinematics)."""
    R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    return np.concatenate([q[0:3], pin.log3(R), R @ v[0:3], R @ v[3:6]])


def base_state(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray,
               foot_ids: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x_base (12,), feet (12,) world m, com_offset (3,) m) from the Pinocchio state (q, v)."""
    x = base_vector(q, v)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    feet = np.concatenate([data.oMf[i].translation for i in foot_ids])
    com = pin.centerOfMass(model, data, q, False)
    return x, feet, com - q[0:3]


def interpolate(traj: np.ndarray, s: float) -> np.ndarray:
    """Linear interpolation of the rows of traj at fractional index s (clamped to its ends)."""
    s = min(max(s, 0.0), traj.shape[0] - 1.0)
    i = min(int(s), traj.shape[0] - 2)
    a = s - i
    return (1.0 - a) * traj[i] + a * traj[i + 1]
