"""The paper's 1 kg load (Sec. IV-A): p_dot = v, v_dot = f/m - g e_z + e(p_z) e_z.

State [px, py, pz, vx, vy, vz] (m, m/s, world frame), input f = [fx, fy, fz] (N,
the force applied to the load). The unknown disturbance acts on the vertical
acceleration: e(p_z) = a sin(2 pi w p_z) (m/s^2). The MPC's error model uses
TrigFeatures with the frequency w, so its coefficients K = [a, 0] reproduce the
truth exactly and K = 0 is the nominal model.

Parameters per stage: x_ref (6), u_ref (3), q (6), r (3), q_N (6), K (2E).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from robot_stack.config import Config
from robot_stack.learning.error_model import ComponentModel, ErrorModel
from robot_stack.learning.trig_features import TrigFeatures
from robot_stack.mpc.ocp import Ocp
from robot_stack.mpc.problems.simulation import rk4_simulate

STATES = ["px", "py", "pz", "vx", "vy", "vz"]
INPUTS = ["fx", "fy", "fz"]


def load_error_model(cfg: Config) -> ErrorModel:
    """The [error_model] table: frequencies_cycles_per_m (E,), prior_var, noise_var."""
    t = cfg.table("error_model")
    omega = np.asarray(t.vector("frequencies_cycles_per_m"), dtype=float).reshape(-1, 1)
    feats = TrigFeatures(omega)
    comp = ComponentModel(feats, prior_var=np.full(feats.n_features, t.positive("prior_var")),
                          noise_var=[t.positive("noise_var")])
    return ErrorModel([comp], input_names=["pz"], output_names=["vz"], method="load_object_config")


def true_coefficients(cfg: Config, model: ErrorModel) -> np.ndarray:
    """K that makes `model` equal the [truth] disturbance (needs its frequency among the model's)."""
    t = cfg.table("truth")
    w = t.number("frequency_cycles_per_m")
    omega = model.components[0].features.omega[:, 0]
    hits = np.flatnonzero(np.isclose(omega, w))
    if hits.size == 0:
        raise ValueError(f"the truth's frequency {w} is not among the model's {omega.tolist()}")
    k = np.zeros(model.n_parameters)
    k[hits[0]] = t.number("amplitude_m_s2")  # the sine coefficient; cosines stay 0
    return k


def load_object_ocp(cfg: Config, error_model: ErrorModel | None = None) -> Ocp:
    """The tracking OCP of the load, from [model], [ocp], [cost], [bounds] tables."""
    m_cfg, o_cfg, c_cfg, b_cfg = cfg.table("model"), cfg.table("ocp"), cfg.table("cost"), cfg.table("bounds")
    mass = m_cfg.positive("mass_kg")
    g = m_cfg.positive("gravity_m_s2")
    ocp = Ocp(o_cfg.string("name", "load_object"), STATES, INPUTS)
    x, u = ocp.x, ocp.u
    x_ref = ocp.parameter("x_ref", 6, [0, 0, 0, 0, 0, 0])
    u_ref = ocp.parameter("u_ref", 3, [0.0, 0.0, mass * g])
    q = ocp.parameter("q", 6, c_cfg.vector("q", length=6))
    r = ocp.parameter("r", 3, c_cfg.vector("r", length=3))
    q_N = ocp.parameter("q_N", 6, c_cfg.vector("q_terminal", length=6))
    acc = u / mass - ca.vertcat(0, 0, g)
    ocp.set_dynamics(ca.vertcat(x[3:6], acc))
    ocp.add_error_model(error_model or load_error_model(cfg), target_states=["vz"], parameter="K")
    ocp.set_stage_cost(ca.vertcat(x - x_ref, u - u_ref), ca.vertcat(q, r))
    ocp.set_terminal_cost(x - x_ref, q_N)
    f_max = b_cfg.positive("force_max_n")
    ocp.bound_inputs(INPUTS, [-f_max] * 3, [f_max] * 3)
    ocp.bound_states(["pz"], [b_cfg.number("height_min_m")], [b_cfg.number("height_max_m")], soft=True,
                     l1=b_cfg.number("soft_l1", min=0.0), l2=b_cfg.number("soft_l2", min=0.0))
    ocp.set_horizon(o_cfg)
    return ocp


class LoadObjectPlant:
    """The true load: numpy dynamics with the [truth] disturbance."""

    def __init__(self, cfg: Config) -> None:
        self.mass = cfg.table("model").positive("mass_kg")
        self.g = cfg.table("model").positive("gravity_m_s2")
        t = cfg.table("truth")
        self.a = t.number("amplitude_m_s2")
        self.w = t.number("frequency_cycles_per_m")

    def disturbance(self, pz: float) -> float:
        """e(p_z) in m/s^2."""
        return self.a * math.sin(2.0 * math.pi * self.w * pz)

    def __call__(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        acc = np.asarray(u, float) / self.mass - np.array([0.0, 0.0, self.g])
        acc[2] += self.disturbance(x[2])
        return np.concatenate([x[3:6], acc])


def height_reference(cfg: Config, t: np.ndarray) -> np.ndarray:
    """The piecewise-constant height reference (m) of [closed_loop] at times t (s)."""
    table = cfg.table("closed_loop").get("height_reference", type=list)
    starts = np.array([float(row[0]) for row in table])
    heights = np.array([float(row[1]) for row in table])
    idx = np.searchsorted(starts, np.asarray(t, float), side="right") - 1
    return heights[np.clip(idx, 0, len(heights) - 1)]


def closed_loop_cost(cfg: Config, X: np.ndarray, U: np.ndarray, t: np.ndarray) -> float:
    """sum_k dt 0.5 (|x_k - x_ref,k|_Q^2 + |u_k - u_hover|_R^2) with the [cost] weights."""
    c = cfg.table("cost")
    q, r = np.array(c.vector("q", length=6)), np.array(c.vector("r", length=3))
    mass, g = cfg.table("model").positive("mass_kg"), cfg.table("model").positive("gravity_m_s2")
    dt = cfg.table("closed_loop").positive("control_period_s")
    x_ref = np.zeros((len(t), 6))
    x_ref[:, 2] = height_reference(cfg, t)
    e = X[: len(t)] - x_ref
    du = U - np.array([0.0, 0.0, mass * g])
    return float(dt * 0.5 * (np.sum(e * e * q) + np.sum(du * du * r)))


def run_closed_loop(cfg: Config, solver, k: np.ndarray, plant: LoadObjectPlant | None = None) -> dict:
    """Track the height reference with RTI on the true plant; K fixed to `k`.

    Returns {'t', 'x', 'u', 'cost', 'statuses'}; the reference is previewed over the horizon.
    """
    cl = cfg.table("closed_loop")
    dt = cl.positive("control_period_s")
    steps = int(round(cl.positive("duration_s") / dt))
    substeps = cl.integer("sim_substeps", min=1)
    plant = plant or LoadObjectPlant(cfg)
    x = np.array(cl.vector("x0", length=6))
    solver.set_parameter("K", k)
    horizon_t = np.arange(solver.N + 1) * solver.ocp.dt
    ts, xs, us, statuses = [], [x.copy()], [], []
    for i in range(steps):
        t = i * dt
        ref = np.zeros((solver.N + 1, 6))
        ref[:, 2] = height_reference(cfg, t + horizon_t)
        solver.set_parameter("x_ref", ref)
        plan = solver.step(x)
        statuses.append(plan.status)
        u = plan.u0
        x = rk4_simulate(plant, x, u, dt, substeps)
        ts.append(t)
        us.append(u)
        xs.append(x.copy())
    t_arr = np.array(ts)
    X, U = np.array(xs), np.array(us)
    return {"t": t_arr, "x": X, "u": U, "statuses": statuses, "cost": closed_loop_cost(cfg, X, U, t_arr)}
