"""A 12-state quadrotor (benchmark): position, ZYX Euler angles, world velocity, body rates.

State [p_world (3), rpy (3), v_world (3), omega_body (3)] (m, rad, m/s, rad/s);
input: the four rotor thrusts (N) in an X configuration with arm length L and
yaw-moment coefficient c (m). A learned vertical-acceleration error of p_z
(TrigFeatures, parameter block K) keeps the benchmark representative of the
paper's MPC. Parameters per stage: x_ref (12), u_ref (4), q (12), r (4), q_N (12), K.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.trig_features import TrigFeatures
from robot_stack.mpc.ocp import Ocp

STATES = ["px", "py", "pz", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz"]
INPUTS = ["f1", "f2", "f3", "f4"]


def _rotation_zyx(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = ca.cos(roll), ca.sin(roll), ca.cos(pitch), ca.sin(pitch), ca.cos(yaw), ca.sin(yaw)
    return ca.vertcat(
        ca.horzcat(cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        ca.horzcat(sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        ca.horzcat(-sp, cp * sr, cp * cr))


def quadrotor_ocp(cfg: Config, N: int | None = None) -> Ocp:
    """The hover/tracking OCP from [model], [error_model], [ocp], [cost], [bounds]."""
    m_cfg, o, c, b = cfg.table("model"), cfg.table("ocp"), cfg.table("cost"), cfg.table("bounds")
    mass, g = m_cfg.positive("mass_kg"), m_cfg.positive("gravity_m_s2")
    J = np.array(m_cfg.vector("inertia_diag_kg_m2", length=3))
    arm, c_yaw = m_cfg.positive("arm_length_m"), m_cfg.positive("yaw_moment_coefficient_m")
    ocp = Ocp(o.string("name", "quadrotor"), STATES, INPUTS)
    x, u = ocp.x, ocp.u
    x_ref = ocp.parameter("x_ref", 12)
    u_ref = ocp.parameter("u_ref", 4, mass * g / 4.0)
    q = ocp.parameter("q", 12, c.vector("q", length=12))
    r = ocp.parameter("r", 4, c.vector("r", length=4))
    q_N = ocp.parameter("q_N", 12, c.vector("q_terminal", length=12))
    rpy, v, w = x[3:6], x[6:9], x[9:12]
    R = _rotation_zyx(rpy[0], rpy[1], rpy[2])
    thrust = ca.sum1(u)
    acc = ca.mtimes(R, ca.vertcat(0, 0, thrust / mass)) - ca.vertcat(0, 0, g)
    d = arm / np.sqrt(2.0)
    tau = ca.vertcat(d * (u[0] - u[1] - u[2] + u[3]), d * (-u[0] - u[1] + u[2] + u[3]),
                     c_yaw * (u[0] - u[1] + u[2] - u[3]))
    Jd = ca.DM(J)
    w_dot = (tau - ca.cross(w, Jd * w)) / Jd
    sr, cr = ca.sin(rpy[0]), ca.cos(rpy[0])
    tp, cp = ca.tan(rpy[1]), ca.cos(rpy[1])
    rpy_dot = ca.vertcat(w[0] + sr * tp * w[1] + cr * tp * w[2], cr * w[1] - sr * w[2], (sr * w[1] + cr * w[2]) / cp)
    ocp.set_dynamics(ca.vertcat(v, rpy_dot, acc, w_dot))
    e = cfg.table("error_model")
    feats = TrigFeatures(np.asarray(e.vector("frequencies_cycles_per_m"), float).reshape(-1, 1))
    model = ErrorModel([ComponentModel(feats, np.full(feats.n_features, e.positive("prior_var")),
                                       [e.positive("noise_var")])], ["pz"], ["vz"], method="quadrotor_config")
    ocp.add_error_model(model, target_states=["vz"])
    ocp.set_stage_cost(ca.vertcat(x - x_ref, u - u_ref), ca.vertcat(q, r))
    ocp.set_terminal_cost(x - x_ref, q_N)
    ocp.bound_inputs(INPUTS, [b.number("thrust_min_n")] * 4, [b.positive("thrust_max_n")] * 4)
    tilt = b.positive("tilt_max_rad")
    ocp.bound_states(["roll", "pitch"], [-tilt] * 2, [tilt] * 2, soft=True,
                     l1=b.number("soft_l1", min=0.0), l2=b.number("soft_l2", min=0.0))
    ocp.set_horizon(o, N)
    return ocp
