"""Closed-loop RTI on true plants simulated in plain Python (RK4 sub-steps)."""

from __future__ import annotations

import math

import numpy as np

from robot_stack.config import Config, repo_configs_dir
from robot_stack.mpc.problems import load_object as lo
from robot_stack.mpc.problems.cart_pole import CartPolePlant, cart_pole_ocp
from robot_stack.mpc.problems.simulation import rk4_simulate
from robot_stack.mpc.rti_solver import RTISolver
from robot_stack.mpc.solver_options import SolverOptions


def test_rti_swings_up_and_stabilises_cart_pole():
    cfg = Config.load(repo_configs_dir() / "mpc" / "cart_pole.toml")
    solver = RTISolver(cart_pole_ocp(cfg), SolverOptions.from_config(cfg.table("solver")))
    plant = CartPolePlant(cfg)
    cl = cfg.table("closed_loop")
    dt = cl.positive("control_period_s")
    x = np.array(cl.vector("x0", length=4))
    thetas, ps, statuses = [], [], []
    f_max = cfg.table("bounds").positive("force_max_n")
    for _ in range(int(round(cl.positive("duration_s") / dt))):
        plan = solver.step(x)
        statuses.append(plan.status)
        assert np.all(np.abs(plan.u) <= f_max + 1e-6)
        x = rk4_simulate(plant, x, plan.u0, dt, cl.integer("sim_substeps"))
        thetas.append(x[1])
        ps.append(x[0])
    assert all(s == "ok" for s in statuses)
    thetas = np.array(thetas)
    assert np.max(np.abs(thetas)) > 0.9 * math.pi          # it did swing up from hanging
    last = slice(-20, None)                                 # the final second: upright and still
    assert np.max(np.abs(thetas[last] - math.pi)) < 0.02
    assert np.max(np.abs(np.array(ps)[last])) < 0.05
    assert abs(x[2]) < 0.05 and abs(x[3]) < 0.05


def test_load_ground_truth_K_beats_nominal(load_cfg):
    load_cfg = load_cfg.with_overrides(["ocp.N=20"])
    ocp = lo.load_object_ocp(load_cfg)
    model = lo.load_error_model(load_cfg)
    k_true = lo.true_coefficients(load_cfg, model)
    np.testing.assert_array_equal(k_true, [3.0, 0.0])
    options = SolverOptions.from_config(load_cfg.table("solver"))
    truth = lo.run_closed_loop(load_cfg, RTISolver(ocp, options), k_true)
    nominal = lo.run_closed_loop(load_cfg, RTISolver(ocp, options), np.zeros(2))
    assert all(s == "ok" for s in truth["statuses"] + nominal["statuses"])
    assert truth["cost"] < 0.8 * nominal["cost"]
    # The last reference segment (0.6 m): ground truth settles on it, nominal keeps an offset
    # from the unmodelled e(0.6) = 3 sin(2.4 pi) = 2.85 m/s^2.
    final_ref = lo.height_reference(load_cfg, np.array([truth["t"][-1]]))[0]
    assert abs(truth["x"][-1, 2] - final_ref) < 0.01
    assert abs(nominal["x"][-1, 2] - final_ref) > 0.03


def test_casadi_discretisation_equals_numpy_plant_with_true_K(load_cfg):
    """F(x, u, p) with K = K_true is RK4 of the true plant: the error model enters exactly."""
    ocp = lo.load_object_ocp(load_cfg)
    solver = RTISolver(ocp, SolverOptions.from_config(load_cfg.table("solver")))
    solver.set_parameter("K", lo.true_coefficients(load_cfg, lo.load_error_model(load_cfg)))
    plant = lo.LoadObjectPlant(load_cfg)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.normal(size=6)
        u = rng.normal(size=3) * 5 + [0, 0, 9.81]
        x_next = np.asarray(solver.tr.F(x, u, solver.parameters[:, 0])).ravel()
        expected = rk4_simulate(plant, x, u, ocp.dt, ocp.integrator_steps)
        np.testing.assert_allclose(x_next, expected, atol=1e-12)
