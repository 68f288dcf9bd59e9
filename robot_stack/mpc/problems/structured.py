"""A random but structured OCP of the quadruped manipulator's size (benchmark).

nx states, nu inputs, n_rows general inequality rows per stage (defaults in the
config: 32, 33, 16, like the B1+Z1 centroidal MPC). Dynamics: a block-structured
linear part (position/velocity pairs driven by the inputs through a random B)
plus a weak smooth nonlinearity, x_dot = A x + B u + eps * sin(C x), with the
random parts of A, B, C (and the rows' D, E) of a given density, as in a
robot's centroidal model where each input drives a few states; rows
lb <= D x + E u + eps * tanh(x_i x_j) <= ub with bounds wide enough to stay
feasible near the reference; a learned error model (TrigFeatures of a few
states) on the last n_e velocity states. Everything random comes from the seed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.trig_features import TrigFeatures
from robot_stack.mpc.ocp import Ocp


def structured_ocp(cfg: Config, N: int | None = None) -> Ocp:
    """From [size] (nx, nu, n_rows, seed), [model] (coupling, nonlinearity, error model) and [ocp]."""
    s, m, o, c = cfg.table("size"), cfg.table("model"), cfg.table("ocp"), cfg.table("cost")
    nx, nu, n_rows = s.integer("nx", min=2), s.integer("nu", min=1), s.integer("n_rows", min=0)
    if nx % 2:
        raise ValueError(f"{cfg.source}: size.nx must be even (position/velocity pairs), got {nx}")
    rng = np.random.default_rng(s.integer("seed", min=0))
    half = nx // 2
    eps = m.number("nonlinearity", min=0.0)
    A = np.zeros((nx, nx))
    A[:half, half:] = np.eye(half)
    A[half:, :half] = -m.positive("stiffness") * np.eye(half)
    A[half:, half:] = -m.positive("damping") * np.eye(half)
    density = m.number("density", min=0.0, max=1.0)
    mask = lambda shape: rng.random(shape) < density  # noqa: E731
    A[half:, :] += m.number("coupling", min=0.0) * mask((half, nx)) * rng.standard_normal((half, nx))
    B = np.zeros((nx, nu))
    B[half:, :] = mask((half, nu)) * rng.standard_normal((half, nu))
    B[half + np.arange(nu) % half, np.arange(nu)] += 1.0  # every input drives at least one velocity
    C = mask((nx, nx)) * rng.standard_normal((nx, nx))
    names_x = [f"x{i}" for i in range(nx)]
    names_u = [f"u{i}" for i in range(nu)]
    ocp = Ocp(o.string("name", "structured"), names_x, names_u)
    x, u = ocp.x, ocp.u
    x_ref = ocp.parameter("x_ref", nx)
    q = ocp.parameter("q", nx, c.number("q"))
    r = ocp.parameter("r", nu, c.number("r"))
    q_N = ocp.parameter("q_N", nx, c.number("q_terminal"))
    ocp.set_dynamics(ca.mtimes(ca.DM(A), x) + ca.mtimes(ca.DM(B), u) + eps * ca.sin(ca.mtimes(ca.DM(C), x)))
    n_e = m.integer("error_outputs", min=1)
    n_z = m.integer("error_inputs", min=1)
    feats = TrigFeatures(rng.uniform(0.2, 1.0, size=(m.integer("error_frequencies", min=1), n_z)))
    comps = [ComponentModel(feats, np.ones(feats.n_features), [1.0]) for _ in range(n_e)]
    targets = names_x[nx - n_e:]
    model = ErrorModel(comps, names_x[:n_z], targets, method="structured_config")
    ocp.add_error_model(model, target_states=targets)
    ocp.set_stage_cost(ca.vertcat(x - x_ref, u), ca.vertcat(q, r))
    ocp.set_terminal_cost(x - x_ref, q_N)
    if n_rows:
        D = mask((n_rows, nx)) * rng.standard_normal((n_rows, nx))
        E = mask((n_rows, nu)) * rng.standard_normal((n_rows, nu))
        i, j = rng.integers(0, nx, n_rows), rng.integers(0, nx, n_rows)
        h = ca.mtimes(ca.DM(D), x) + ca.mtimes(ca.DM(E), u) + eps * ca.tanh(x[i.tolist()] * x[j.tolist()])
        bound = cfg.table("bounds").positive("row_bound")
        ocp.add_constraint(h, -bound, bound, name="rows")
    u_max = cfg.table("bounds").positive("input_max")
    ocp.bound_inputs(names_u, [-u_max] * nu, [u_max] * nu)
    ocp.set_horizon(o, N)
    ocp.expand = o.get("expand", False, type=bool)
    return ocp
