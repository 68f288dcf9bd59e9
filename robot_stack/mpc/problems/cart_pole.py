"""Cart-pole swing-up: a cart (mass M) on a rail with a pole (point mass m at length l).

State [p, theta, v, omega] (m, rad, m/s, rad/s), theta = 0 hanging down, pi upright;
input F (N) on the cart. With D = M + m sin^2(theta):
    p_ddot     = (F + m sin(theta) (l omega^2 + g cos(theta))) / D
    theta_ddot = -(F cos(theta) + m l omega^2 sin(theta) cos(theta) + (M + m) g sin(theta)) / (l D)
The cart position is softly bounded (the rail), the force hard-bounded.
Parameters per stage: p_ref (1), q (4), r (1), q_N (4).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.mpc.ocp import Ocp

STATES = ["p", "theta", "v", "omega"]
INPUTS = ["F"]


def _accelerations(x, F, M: float, m: float, l: float, g: float, sin, cos):
    th, om = x[1], x[3]
    D = M + m * sin(th) ** 2
    p_dd = (F + m * sin(th) * (l * om ** 2 + g * cos(th))) / D
    th_dd = -(F * cos(th) + m * l * om ** 2 * sin(th) * cos(th) + (M + m) * g * sin(th)) / (l * D)
    return p_dd, th_dd


def _params(cfg: Config) -> tuple[float, float, float, float]:
    m = cfg.table("model")
    return m.positive("cart_mass_kg"), m.positive("pole_mass_kg"), m.positive("pole_length_m"), m.positive("gravity_m_s2")


def cart_pole_ocp(cfg: Config) -> Ocp:
    """The swing-up OCP from [model], [ocp], [cost], [bounds]."""
    M, m, l, g = _params(cfg)
    o, c, b = cfg.table("ocp"), cfg.table("cost"), cfg.table("bounds")
    ocp = Ocp(o.string("name", "cart_pole"), STATES, INPUTS)
    x, u = ocp.x, ocp.u
    p_ref = ocp.parameter("p_ref", 1, 0.0)
    q = ocp.parameter("q", 4, c.vector("q", length=4))
    r = ocp.parameter("r", 1, c.vector("r", length=1))
    q_N = ocp.parameter("q_N", 4, c.vector("q_terminal", length=4))
    p_dd, th_dd = _accelerations(x, u[0], M, m, l, g, ca.sin, ca.cos)
    ocp.set_dynamics(ca.vertcat(x[2], x[3], p_dd, th_dd))
    err = ca.vertcat(x[0] - p_ref, x[1] - math.pi, x[2], x[3])
    ocp.set_stage_cost(ca.vertcat(err, u), ca.vertcat(q, r))
    ocp.set_terminal_cost(err, q_N)
    f_max = b.positive("force_max_n")
    ocp.bound_inputs(["F"], [-f_max], [f_max])
    rail = b.positive("rail_half_length_m")
    ocp.bound_states(["p"], [-rail], [rail], soft=True, l1=b.number("soft_l1", min=0.0),
                     l2=b.number("soft_l2", min=0.0))
    ocp.set_horizon(o)
    return ocp


class CartPolePlant:
    """The true cart-pole in numpy (same physics; the controller's model is exact here)."""

    def __init__(self, cfg: Config) -> None:
        self.M, self.m, self.l, self.g = _params(cfg)

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        p_dd, th_dd = _accelerations(x, float(u[0]), self.M, self.m, self.l, self.g, math.sin, math.cos)
        return np.array([x[2], x[3], p_dd, th_dd])
