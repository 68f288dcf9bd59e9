"""The MPC of B1 + Z1 pulling a door: the load scenario's single rigid body plus the door.

The robot part is b1_z1_load's (see robot_stack/scenarios/b1_z1_load/mpc_model.py for
why a single rigid body): base position p_b, small-angle rotation theta, v_b, omega
(world), the four stance-foot forces f_i as inputs. The object is the door
(robot_stack.models.object_models.DoorHinge), paper Sec. IV-C:

- state x_o = (alpha, alpha_dot): door angle (rad, + = open, toward the robot) and rate;
- nominal model with zero stiffness and damping (and no friction):
      I alpha_ddot = axis . ((p_h(alpha) - o) x f_ee) + I e(z; K),
  I the door's inertia about the hinge (without the dragged box), f_ee (world, N) the
  force of the gripper on the handle, p_h(alpha) the handle on its circle about the
  hinge axis, e the learned error on alpha_ddot (rad/s^2) at z = (alpha, alpha_dot);
- the end effector stays on the handle by construction: the end-effector position of
  the plan is p_h(alpha) (the WBC tracks it; the plant holds it by the grasp), so the
  contact constraint is the handle's circle itself; the door pushes the robot with
  -f_ee at p_h(alpha):
      M v_b_dot = sum_i f_i - f_ee + M g,
      I_b omega_dot = sum_i (r_i - p_b - c) x f_i + (p_h(alpha) - p_b - c) x (-f_ee)
  (these rows are b1_z1_load's nominal_dynamics with the load at the handle);
- the arm's workspace: a soft box on p_h(alpha) - p_b (it is what limits the opening
  angle when standing, see the scenario README).

Cost l = l_r + l_o: l_r on base pose / velocity and the foot forces (to the static share
M g / 4), l_o = 1/2 (x_o - x_o_des)' Q_o (x_o - x_o_des) + 1/2 f_ee' R_ee f_ee (paper
Eq. 11) with x_o_des = (alpha_des(t), alpha_dot_des(t)). Soft friction pyramids on the
feet, a hard box on f_ee.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ErrorModel
from robot_stack.models.object_models import DoorHinge
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.b1_z1_load import mpc_model as load_mm
from robot_stack.scenarios.b1_z1_load.mpc_model import BASE_STATES, FEET, RigidBody

DOOR_STATES = ["alpha", "alpha_dot"]
STATES = BASE_STATES + DOOR_STATES
INPUTS = list(load_mm.INPUTS)          # f_FR, f_FL, f_RR, f_RL (xyz each), fee_x, fee_y, fee_z
NX, NU = len(STATES), len(INPUTS)
IDX_DOOR = slice(12, 14)
IDX_EE_FORCE = slice(12, 15)
Z_NAMES = ["alpha", "alpha_dot"]       # the error model's input locations


def door_model(cfg: Config, handle_position_at_zero: np.ndarray) -> DoorHinge:
    """The MPC's nominal door from [door] (inertia, geometry; zero stiffness, damping, friction),
    with the handle (m, world) where the gripper holds it at alpha = 0."""
    d = cfg.table("door")
    side = {"left": 1.0, "right": -1.0}[d.string("hinge_side", choices=["left", "right"])]
    h0 = np.asarray(handle_position_at_zero, float).reshape(3)
    hinge = np.array([h0[0] + d.positive("handle_standoff_m"), h0[1] + side * d.positive("handle_lever_m"), 0.0])
    return DoorHinge(d.positive("inertia_kg_m2"), hinge, [0.0, 0.0, -side], h0)


def robot_dynamics(x: ca.SX, u: ca.SX, contact_world: ca.SX, feet_world: ca.SX, com_offset: ca.SX,
                   body: RigidBody, g: float) -> ca.SX:
    """d/dt of the 12 base states (b1_z1_load's rigid body) with the object force -f_ee at contact_world."""
    x_load = ca.vertcat(x[0:12], contact_world, ca.SX.zeros(3))
    # rows 0:12 of the load model do not depend on the load's mass or velocity
    return load_mm.nominal_dynamics(x_load, u, feet_world, com_offset, body, 1.0, g)[0:12]


def nominal_dynamics(x: ca.SX, u: ca.SX, door: DoorHinge, feet_world: ca.SX, com_offset: ca.SX,
                     body: RigidBody, g: float) -> ca.SX:
    """x_dot = f_n(x, u) (14, 1) of the module docstring."""
    alpha = x[12]
    f_ee = u[IDX_EE_FORCE]
    base = robot_dynamics(x, u, door.handle_position(alpha), feet_world, com_offset, body, g)
    return ca.vertcat(base, door.dynamics(x[IDX_DOOR], f_ee))


def state_weights(cfg: Config) -> np.ndarray:
    c = cfg.table("cost")
    return np.concatenate([c.vector("q_base_pos", length=3), c.vector("q_base_rot", length=3),
                           c.vector("q_base_vel", length=3), c.vector("q_base_omega", length=3),
                           [c.positive("q_alpha"), c.positive("q_alpha_dot")]])


def input_weights(cfg: Config) -> np.ndarray:
    c = cfg.table("cost")
    return np.concatenate([np.full(12, c.positive("r_foot_force")), c.vector("r_ee", length=3)])


def build_ocp(cfg: Config, body: RigidBody, door: DoorHinge, error_model: ErrorModel) -> Ocp:
    """The door OCP from the scenario config's [model], [ocp], [cost], [bounds] tables.

    Parameters per stage: feet (12, m, world), com_offset (3, m), x_ref (14), u_ref (15),
    q (14), r (15), q_N (14), K (the error model's coefficients).
    """
    m_cfg, o_cfg, b_cfg = cfg.table("model"), cfg.table("ocp"), cfg.table("bounds")
    g = m_cfg.positive("gravity_m_s2")
    ocp = Ocp(o_cfg.string("name"), STATES, INPUTS)
    x, u = ocp.x, ocp.u
    feet = ocp.parameter("feet", 12, np.zeros(12))
    com_offset = ocp.parameter("com_offset", 3, np.zeros(3))
    u_ref_default = np.zeros(NU)
    u_ref_default[2:12:3] = body.mass * g / 4.0
    x_ref = ocp.parameter("x_ref", NX, np.zeros(NX))
    u_ref = ocp.parameter("u_ref", NU, u_ref_default)
    q = ocp.parameter("q", NX, state_weights(cfg))
    r = ocp.parameter("r", NU, input_weights(cfg))
    q_N = ocp.parameter("q_N", NX, cfg.table("cost").positive("terminal_scale") * state_weights(cfg))
    ocp.set_dynamics(nominal_dynamics(x, u, door, feet, com_offset, body, g))
    ocp.add_error_model(error_model, target_states=["alpha_dot"], z_names=Z_NAMES, parameter="K")
    u_res = ca.vertcat(u[0:12] - u_ref[0:12], u[12:15])   # f_ee priced against zero (Eq. 11)
    ocp.set_stage_cost(ca.vertcat(x - x_ref, u_res), ca.vertcat(q, r))
    ocp.set_terminal_cost(x - x_ref, q_N)
    mu, l1, l2 = b_cfg.positive("mu"), b_cfg.number("soft_l1", min=0.0), b_cfg.number("soft_l2", min=0.0)
    # shared_slacks: one slack per foot's pyramid, one for the feet's normal-force floors, one
    # for the reach box (its largest violation) instead of one per row: 7 slack variables per
    # stage instead of 24 (the QP's stage size 36 instead of 53)
    shared = b_cfg.get("shared_slacks", True, type=bool)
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
    ocp.bound_inputs([f"f{f}_z" for f in FEET], [b_cfg.positive("fz_min_n")] * 4, [np.inf] * 4,
                     soft=True, l1=l1, l2=l2, shared_slack=shared)
    f_max = b_cfg.positive("ee_force_max_n")
    ocp.bound_inputs(["fee_x", "fee_y", "fee_z"], [-f_max] * 3, [f_max] * 3)
    ocp.add_constraint(door.handle_position(x[12]) - x[0:3], b_cfg.vector("reach_min_m", length=3),
                       b_cfg.vector("reach_max_m", length=3), soft=True, l1=l1, l2=l2, name="arm_reach",
                       shared_slack=shared)
    ocp.bound_states(["alpha"], [b_cfg.number("alpha_min_rad")], [b_cfg.number("alpha_max_rad")],
                     soft=True, l1=l1, l2=l2)
    ocp.set_horizon(o_cfg)
    return ocp
