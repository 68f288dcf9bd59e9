"""The ballbot MPC's OCP: its dynamics are Pinocchio's, its error term is the model's mean."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from robot_stack.learning import ComponentModel, ErrorModel, TrigFeatures
from robot_stack.models.ballbot_description import BallbotParameters
from robot_stack.models.robots import ballbot_input_map, robot
from robot_stack.scenarios.ballbot.feedback_node import FeedbackNode, lqr_gain
from robot_stack.scenarios.ballbot.ocp import (ERROR_INPUTS, ERROR_OUTPUTS, STATE_NAMES, acceleration_function,
                                              ballbot_ocp, ee_position_function)
from robot_stack.scenarios.ballbot.scenario import SCENARIO
from robot_stack.mpc.rti_solver import Plan
from sim_bridge.tasks import load_task

RADIUS = BallbotParameters.from_config().ball_radius


def _random_states(rng, n):
    for _ in range(n):
        q = rng.uniform(-0.6, 0.6, 8)
        q[0:2] = rng.uniform(-3, 3, 2)
        q[2] = rng.uniform(-np.pi, np.pi)
        yield q, rng.uniform(-2, 2, 8), rng.uniform(-20, 20, 6)


@pytest.mark.parametrize("perturbed", [False, True])
def test_ocp_dynamics_equal_pinocchio_aba(perturbed):
    model = robot("ballbot", perturbation=load_task("ballbot_perturbed").robot_perturbation() if perturbed else None)
    data = model.createData()
    ocp = ballbot_ocp(SCENARIO.settings(), model, RADIUS)
    f = ca.Function("f", [ocp.x, ocp.u], [ocp.dynamics()])
    for q, v, u in _random_states(np.random.default_rng(1), 20):
        expected = pin.aba(model, data, q, v, ballbot_input_map(model, data, q, RADIUS) @ u)
        xdot = np.array(f(np.concatenate([q, v]), u)).ravel()
        np.testing.assert_allclose(xdot[:8], v, atol=0)
        np.testing.assert_allclose(xdot[8:], expected, atol=1e-9, rtol=0)


def test_perturbed_model_has_different_dynamics():
    """The ground-truth controller's model really differs from the nominal one (else the test above is vacuous)."""
    f_nom = acceleration_function(robot("ballbot"), RADIUS)
    f_gt = acceleration_function(robot("ballbot", perturbation=load_task("ballbot_perturbed").robot_perturbation()),
                                 RADIUS)
    q, v, u = np.array([0, 0, 0, 0, 0, 0, 0.2, -0.5]), np.zeros(8), np.zeros(6)
    assert np.max(np.abs(np.array(f_nom(q, v, u)) - np.array(f_gt(q, v, u)))) > 0.1


def test_error_term_adds_model_mean_on_acceleration_rows():
    rng = np.random.default_rng(2)
    comps = [ComponentModel(TrigFeatures(rng.uniform(0, 1, (2, 13))), prior_var=np.ones(4), noise_var=[0.1])
             for _ in range(8)]
    em = ErrorModel(comps, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS)
    model = robot("ballbot")
    ocp = ballbot_ocp(SCENARIO.settings(), model, RADIUS, error_model=em)
    k = ocp.parameter_block("K").symbol
    f = ca.Function("f", [ocp.x, ocp.u, k], [ocp.dynamics() - ocp.f_expl])
    K = rng.normal(size=em.n_parameters)
    zi = [STATE_NAMES.index(n) for n in ERROR_INPUTS]
    for q, v, u in _random_states(rng, 5):
        x = np.concatenate([q, v])
        diff = np.array(f(x, u, K)).ravel()
        np.testing.assert_allclose(diff[:8], 0.0, atol=0)
        expected = np.array(em.casadi_mean(ca.DM(x[zi]), ca.DM(K))).ravel()
        np.testing.assert_allclose(diff[8:], expected, atol=1e-12)
    assert "ball_x" not in ERROR_INPUTS and "base_yaw" not in ERROR_INPUTS and len(ERROR_INPUTS) == 13


def test_error_model_with_wrong_outputs_is_rejected():
    comps = [ComponentModel(TrigFeatures(np.ones((1, 13))), prior_var=np.ones(2), noise_var=[0.1])]
    em = ErrorModel(comps, input_names=ERROR_INPUTS, output_names=["a"])
    with pytest.raises(ValueError, match="8 outputs"):
        ballbot_ocp(SCENARIO.settings(), robot("ballbot"), RADIUS, error_model=em)


def test_ee_position_matches_pinocchio():
    model = robot("ballbot")
    data = model.createData()
    f = ee_position_function(model)
    for q, _, _ in _random_states(np.random.default_rng(3), 5):
        pin.framesForwardKinematics(model, data, q)
        np.testing.assert_allclose(np.array(f(q)).ravel(), data.oMf[model.getFrameId("end_effector")].translation,
                                   atol=1e-12)


def test_lqr_gain_stabilises_the_linearisation():
    model = robot("ballbot")
    f = acceleration_function(model, RADIUS)
    x_eq = np.concatenate([[0, 0, 0, 0, 0, 0, 0.2, -0.5], np.zeros(8)])
    dt = 1.0 / 400.0
    K = lqr_gain(f, x_eq, np.zeros(6), np.eye(16), np.eye(6), dt)
    # Euler-discretised closed loop from finite differences of the dynamics: stable.
    A, B = np.zeros((16, 16)), np.zeros((16, 6))
    h = 1e-6

    def xdot(x, u):
        return np.concatenate([x[8:], np.array(f(x[:8], x[8:], u)).ravel()])
    for i in range(16):
        e = np.zeros(16)
        e[i] = h
        A[:, i] = (xdot(x_eq + e, np.zeros(6)) - xdot(x_eq - e, np.zeros(6))) / (2 * h)
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        B[:, i] = (xdot(x_eq, e) - xdot(x_eq, -e)) / (2 * h)
    open_loop = np.max(np.linalg.eigvals(A).real)
    assert open_loop > 1.0  # the ballbot falls without feedback
    closed = np.linalg.eigvals(np.eye(16) + dt * (A - B @ K))
    assert np.max(np.abs(closed)) < 1.0


def test_feedback_node_interpolates_plan_and_clips():
    N = 3
    x = np.arange(N + 1)[:, None] * np.ones((1, 16))
    u = np.arange(N)[:, None] * np.ones((1, 6))
    gain = np.zeros((6, 16))
    gain[0, 0] = 2.0
    node = FeedbackNode(gain, dt_plan=0.1, u_max=np.full(6, 10.0))
    node.set_plan(1.0, Plan(x, u, np.zeros((N, 0)), "ok"))
    out = node.step(1.15, np.zeros(16))  # halfway through interval 1: x_ref = 1.5, u_plan = 1
    assert out[0] == pytest.approx(1.0 + 2.0 * 1.5)
    np.testing.assert_allclose(out[1:], 1.0)
    assert node.step(5.0, np.full(16, -100.0))[0] == 10.0  # past the horizon: last interval, clipped
    with pytest.raises(ValueError):
        FeedbackNode(gain, dt_plan=0.0, u_max=np.ones(6))


def test_matrix_mode_gives_the_expanded_qp_with_error_model():
    """The config's ocp.expand = false (compact generated code) linearises exactly like the scalar mode:
    the QP data (H, g, A, finite bounds) of one preparation agree to rounding, error term included."""
    from robot_stack.mpc import RTISolver, SolverOptions

    rng = np.random.default_rng(4)
    comps = [ComponentModel(TrigFeatures(rng.uniform(0, 1, (2, 13))), prior_var=np.ones(4), noise_var=[0.1])
             for _ in range(8)]
    em = ErrorModel(comps, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS)
    K = rng.normal(size=em.n_parameters)
    data = []
    for expand in ("true", "false"):
        settings = SCENARIO.settings([f"ocp.expand={expand}", "ocp.N=3", "ocp.T_s=0.15",
                                      "solver.codegen.codegen=false"])
        solver = RTISolver(ballbot_ocp(settings, robot("ballbot"), RADIUS, error_model=em),
                           SolverOptions.from_config(settings.solver))
        assert solver.ocp.expand is (expand == "true")
        solver.set_parameter("K", K)
        solver.w[:] = np.random.default_rng(5).normal(scale=0.3, size=solver.layout.nv)
        solver.prepare()
        qp = solver.qp.inputs
        data.append({k: qp[k][np.isfinite(qp[k])].copy() for k in ("h", "g", "a", "lba", "uba")})
    for key, value in data[0].items():
        assert value.size > 0 and np.any(value != 0)
        np.testing.assert_allclose(data[1][key], value, rtol=1e-10, atol=1e-10, err_msg=key)
