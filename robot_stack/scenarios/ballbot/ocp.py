"""The ballbot MPC's optimal control problem (paper Sec. III-1): full 8-DoF dynamics.

State x = (q, v), 16 entries: q = (ball_x, ball_y [m], base_yaw, base_pitch, base_roll
[rad, ZYX], arm_joint1..3 [rad]) and v = qdot. Input u (6): the three ball motors'
torques about the base axes and the three arm torques [N m] (the plant's input order).

Dynamics: qdd = M(q)^-1 (-nle(q, v) + B(q) u) + e(z; K), transcribed in CasADi
(`CasadiRobot.aba`), with B(q) = [(J_omega_base - J_omega_ball)^T R_base, [0; I]] as in
`robot_stack.models.robots.ballbot_input_map`. The learned error e acts on all eight
acceleration rows; z (13) is the state without ball x, y and the yaw (ERROR_INPUTS).

Cost (weights in configs/scenarios/ballbot.toml [cost]): end-effector position (frame
`end_effector`) to the parameter `ee_target` (3, per stage), base tilt and tilt rates,
yaw, joint-rate damping, arm posture, effort; soft bounds on the arm joints and on all
six torques ([limits]).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from robot_stack.learning.error_model import ErrorModel
from robot_stack.models.casadi_robot import CasadiRobot
from robot_stack.models.robots import BALLBOT_BASE_FRAME
from robot_stack.mpc.ocp import Ocp
from robot_stack.scenarios.ballbot.ballbot_settings import BallbotOcpSettings, BallbotScenarioSettings

Q_NAMES = ["ball_x", "ball_y", "base_yaw", "base_pitch", "base_roll", "arm_joint1", "arm_joint2", "arm_joint3"]
V_NAMES = [f"v_{n}" for n in Q_NAMES]
STATE_NAMES = Q_NAMES + V_NAMES
INPUT_NAMES = ["motor_x", "motor_y", "motor_z", "tau_arm_joint1", "tau_arm_joint2", "tau_arm_joint3"]
#: The error model's inputs: the full state except the planar position and the yaw.
ERROR_INPUTS = [n for n in STATE_NAMES if n not in ("ball_x", "ball_y", "base_yaw")]
#: The error model's outputs: the eight accelerations.
ERROR_OUTPUTS = [f"a_{n}" for n in Q_NAMES]
EE_FRAME = "end_effector"


def input_map(robot: CasadiRobot, q: ca.SX, radius: float) -> ca.SX:
    """B(q) (8 x 6) in CasADi: generalized forces = B u (see robots.ballbot_input_map)."""
    _, R_base = robot.frame_placement(q, BALLBOT_BASE_FRAME)
    J = robot.frame_jacobian(q, BALLBOT_BASE_FRAME, "LOCAL_WORLD_ALIGNED")
    J_omega_base = J[3:6, :]
    J_omega_ball = ca.SX.zeros(3, robot.nv)
    J_omega_ball[0, 1] = -1.0 / radius
    J_omega_ball[1, 0] = 1.0 / radius
    n_arm = robot.nv - 5
    B_motor = ca.mtimes((J_omega_base - J_omega_ball).T, R_base)
    B_arm = ca.vertcat(ca.SX.zeros(5, n_arm), ca.SX.eye(n_arm))
    return ca.horzcat(B_motor, B_arm)


def nominal_acceleration(robot: CasadiRobot, q: ca.SX, v: ca.SX, u: ca.SX, radius: float) -> ca.SX:
    """qdd = M^-1 (B(q) u - nle(q, v)) (8, 1) [m/s^2, rad/s^2]."""
    return robot.aba(q, v, ca.mtimes(input_map(robot, q, radius), u))


def acceleration_function(model: pin.Model, radius: float) -> ca.Function:
    """casadi.Function qdd(q, v, u) of the nominal dynamics of `model` (for tests and data)."""
    robot = CasadiRobot(model)
    q, v, u = ca.SX.sym("q", 8), ca.SX.sym("v", 8), ca.SX.sym("u", 6)
    return ca.Function("ballbot_qdd", [q, v, u], [nominal_acceleration(robot, q, v, u, radius)],
                       ["q", "v", "u"], ["qdd"], {"cse": True})


def ee_position_function(model: pin.Model) -> ca.Function:
    """casadi.Function p_ee(q) [m, world] of the end-effector frame."""
    robot = CasadiRobot(model)
    q = ca.SX.sym("q", 8)
    return ca.Function("ballbot_ee", [q], [robot.frame_placement(q, EE_FRAME)[0]], {"cse": True})


def apply_horizon(ocp: Ocp, settings: BallbotOcpSettings) -> None:
    """The OCP's discretisation from [ocp]: N intervals over T_s seconds, RK4 sub-steps."""
    ocp.N = int(settings.N)
    ocp.T = float(settings.T_s)
    ocp.integrator_steps = int(settings.integrator_steps)


def ballbot_ocp(settings: BallbotScenarioSettings, model: pin.Model, radius: float,
                error_model: ErrorModel | None = None, name_suffix: str = "") -> Ocp:
    """The MPC's OCP from the scenario's [ocp], [cost] and [limits] settings.

    `model`: the controller's Pinocchio ballbot (nominal or perturbed, its torque and joint
    limits used for the soft bounds); `error_model` (13 inputs ERROR_INPUTS, 8 outputs) adds
    e(z; K) with the parameter block "K"; `name_suffix` keeps generated code apart.
    """
    if model.nq != 8 or model.nv != 8:
        raise ValueError(f"model must be the 8-DoF ballbot, got nq={model.nq}, nv={model.nv}")
    o, c, lim = settings.ocp, settings.cost, settings.limits
    ocp = Ocp(o.name + name_suffix, STATE_NAMES, INPUT_NAMES)
    robot = CasadiRobot(model)
    x, u = ocp.x, ocp.u
    q, v = x[0:8], x[8:16]
    ocp.set_dynamics(ca.vertcat(v, nominal_acceleration(robot, q, v, u, radius)))
    if error_model is not None:
        if list(error_model.input_names) != ERROR_INPUTS and error_model.input_dim != len(ERROR_INPUTS):
            raise ValueError(f"error_model needs {len(ERROR_INPUTS)} inputs {ERROR_INPUTS}")
        if error_model.n_outputs != 8:
            raise ValueError(f"error_model needs 8 outputs (the accelerations), got {error_model.n_outputs}")
        ocp.add_error_model(error_model, target_states=V_NAMES, z_names=ERROR_INPUTS, parameter="K")

    target = ocp.parameter("ee_target", 3, [0.0, 0.0, 1.0])
    p_ee = robot.frame_placement(q, EE_FRAME)[0]
    arm_home = np.asarray(c.arm_home, dtype=float)
    residual = ca.vertcat(p_ee - target, x[3:5], v[3:5], x[2] - c.yaw_reference, v, q[5:8] - arm_home)
    # (the settings check every weight >= 0)
    weights = np.concatenate([c.ee_position, c.tilt, c.tilt_rate, [c.yaw], c.velocity, c.arm_posture])
    effort = np.asarray(c.effort, dtype=float)
    ocp.set_stage_cost(ca.vertcat(residual, u), np.concatenate([weights, effort]))
    ocp.set_terminal_cost(residual, weights * c.terminal_scale)

    l1, l2 = lim.soft_l1, lim.soft_l2
    margin = lim.joint_margin
    lo, hi = model.lowerPositionLimit[5:8] + margin, model.upperPositionLimit[5:8] - margin
    ocp.bound_states(Q_NAMES[5:8], lo, hi, soft=True, l1=l1, l2=l2)
    from robot_stack.models.ballbot_description import BallbotParameters  # the motor limit is a parameter
    params = BallbotParameters.from_config()
    tau_max = np.concatenate([np.full(3, params.motor_torque_limit), model.effortLimit[5:8]]) * lim.torque_scale
    ocp.bound_inputs(INPUT_NAMES, -tau_max, tau_max, soft=True, l1=l1, l2=l2)

    apply_horizon(ocp, o)
    ocp.expand = o.expand
    return ocp
