"""Controller-side cart-pole model: mass matrix, bias forces, linearisation about upright, LQR.

State x = [cart position (m), pole angle (rad, 0 upright), cart velocity, pole rate]; input u =
force on the cart (N). Equations of motion M(q) qdd + h(q, qd) = [u, 0] with

    M = [[m_c + m_p, m_p c cos th], [m_p c cos th, m_p c^2 + I]]
    h = [-m_p c sin th thd^2 + d_x xd, -m_p g c sin th + d_th thd]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.linalg

from robot_stack.config import Config, repo_configs_dir
from sim_bridge.cartpole.model import CartPoleParams


def load_cartpole_params(model_file: str) -> tuple[CartPoleParams, Config]:
    """The parameters from a cart-pole TOML (path relative to configs/ unless absolute)."""
    path = Path(model_file)
    if not path.is_absolute():
        path = repo_configs_dir() / path
    cfg = Config.load(path)
    return CartPoleParams.from_config(cfg), cfg


def mass_matrix(p: CartPoleParams, theta: float) -> np.ndarray:
    """M(q) (2, 2)."""
    mc = p.pole_mass * p.pole_com * np.cos(theta)
    return np.array([[p.cart_mass + p.pole_mass, mc], [mc, p.pole_mass * p.pole_com ** 2 + p.pole_inertia]])


def bias_forces(p: CartPoleParams, theta: float, xdot: float, thetadot: float) -> np.ndarray:
    """h(q, qd) (2,): Coriolis, gravity and viscous friction."""
    s = np.sin(theta)
    return np.array([-p.pole_mass * p.pole_com * s * thetadot ** 2 + p.cart_damping * xdot,
                     -p.pole_mass * p.gravity * p.pole_com * s + p.pole_damping * thetadot])


def linearise_upright(p: CartPoleParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous-time (A (4,4), B (4,1)) of xdot = A x + B u at the upright equilibrium."""
    m_inv = np.linalg.inv(mass_matrix(p, 0.0))
    dh_dq = np.array([[0.0, 0.0], [0.0, -p.pole_mass * p.gravity * p.pole_com]])
    dh_dqd = np.diag([p.cart_damping, p.pole_damping])
    a = np.zeros((4, 4))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:2] = -m_inv @ dh_dq
    a[2:4, 2:4] = -m_inv @ dh_dqd
    b = np.zeros((4, 1))
    b[2:4, 0] = m_inv[:, 0]
    return a, b


def discretise(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation with step dt (s)."""
    n, m = b.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = a
    block[:n, n:] = b
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


def lqr_continuous(a: np.ndarray, b: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Gain K (m, n) of u = -K x minimising the integral of x'Qx + u'Ru."""
    s = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ s)


def lqr_discrete(ad: np.ndarray, bd: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Gain K (m, n) of u_k = -K x_k minimising the sum of x'Qx + u'Ru."""
    s = scipy.linalg.solve_discrete_are(ad, bd, q, r)
    return np.linalg.solve(r + bd.T @ s @ bd, bd.T @ s @ ad)
