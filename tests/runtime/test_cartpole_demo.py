"""The demo process set's models: the MuJoCo plant equals the controller's closed-form model, the
linearisation matches finite differences, the tracking QP satisfies the dynamics and the limits."""

import mujoco
import numpy as np
import pytest

from robot_stack.config import Config
from robot_stack.demo_process_set.cartpole_dynamics import (bias_forces, discretise, linearise_upright,
                                                             load_cartpole_params, lqr_continuous, mass_matrix)
from robot_stack.demo_process_set.messages import PLAN, STATE_ESTIMATE
from robot_stack.runtime.messages import decode, encode
from sim_bridge.cartpole.model import build_cartpole_model

P, _ = load_cartpole_params("cartpole.toml")


def _tracker(**over):
    from robot_stack.demo_process_set.qp_tracker_node import CartPoleQpTracker

    params = {"model": "cartpole.toml", "w_force": 1.0, "w_accel": 1e-4, "braking_time_s": 0.5,
              "track_margin": 0.1, "fallback_q_diag": [10.0, 50.0, 1.0, 1.0], "fallback_r": 0.1,
              "eps_abs": 1e-9, "max_iter": 50, **over}
    return CartPoleQpTracker(Config.from_dict(params), np.random.default_rng(0), 400.0)


@pytest.mark.parametrize("q, qd", [([0.1, 0.3], [0.2, -0.5]), ([-0.4, -1.2], [1.0, 3.0]), ([0.0, 0.0], [0.0, 0.0])])
def test_mujoco_plant_matches_closed_form_model(q, qd):
    m = build_cartpole_model(P, 0.001)
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = q, qd
    mujoco.mj_forward(m, d)
    full = np.zeros((2, 2))
    mujoco.mj_fullM(m, d, full)
    np.testing.assert_allclose(full, mass_matrix(P, q[1]), rtol=1e-12, atol=1e-12)
    # MuJoCo's bias excludes joint damping (passive force); ours includes it.
    np.testing.assert_allclose(d.qfrc_bias - d.qfrc_passive, bias_forces(P, q[1], *qd), atol=1e-12)


def test_linearisation_matches_finite_differences():
    def f(x, u):
        qdd = np.linalg.solve(mass_matrix(P, x[1]), np.array([u, 0.0]) - bias_forces(P, x[1], x[2], x[3]))
        return np.concatenate([x[2:], qdd])

    a, b = linearise_upright(P)
    eps = 1e-6
    a_fd = np.column_stack([(f(eps * e, 0.0) - f(-eps * e, 0.0)) / (2 * eps) for e in np.eye(4)])
    b_fd = (f(np.zeros(4), eps) - f(np.zeros(4), -eps)) / (2 * eps)
    np.testing.assert_allclose(a, a_fd, atol=1e-7)
    np.testing.assert_allclose(b[:, 0], b_fd, atol=1e-7)
    k = lqr_continuous(a, b, np.diag([10.0, 50.0, 1.0, 1.0]), np.array([[0.1]]))
    assert np.all(np.linalg.eigvals(a - b @ k).real < 0)
    ad, bd = discretise(a, b, 1e-4)
    np.testing.assert_allclose(ad, np.eye(4) + a * 1e-4, atol=1e-6)


def _plan(k):
    return decode(PLAN, encode(PLAN, 0, 0.0, 0.0, {"t0": np.array([0.0]), "dt": np.array([0.02]),
                                                 "x_ref": np.zeros((51, 4)), "u_ref": np.zeros((50, 1)),
                                                 "K": np.array([k])}))


def test_tracking_qp_satisfies_dynamics_and_returns_the_desired_force_inside_the_limits():
    tr = _tracker()
    x = np.array([0.05, 0.1, 0.3, -0.2])
    est = decode(STATE_ESTIMATE, encode(STATE_ESTIMATE, 0, 0.0, 0.0, {"x_hat": x}))
    out = tr.step(0.0, {"estimate": est, "plan": _plan([1.0, 20.0, 2.0, 3.0])})
    z = tr.qp.results.x
    u_des = -(1.0 * 0.05 + 20.0 * 0.1 + 2.0 * 0.3 + 3.0 * -0.2)
    assert tr.u_des == pytest.approx(u_des)
    np.testing.assert_allclose(mass_matrix(P, x[1]) @ z[:2] + bias_forces(P, x[1], x[2], x[3]), [z[2], 0.0],
                               atol=1e-7)
    # The equalities make qdd affine in u, qdd = a0 + a1 u: the optimum in closed form.
    m_inv = np.linalg.inv(mass_matrix(P, x[1]))
    a0 = -m_inv @ bias_forces(P, x[1], x[2], x[3])
    a1 = m_inv[:, 0]
    u_star = (1.0 * u_des - 1e-4 * a1 @ a0) / (1.0 + 1e-4 * a1 @ a1)
    assert out["force"]["force"][0] == pytest.approx(u_star, abs=1e-7)


def test_tracking_qp_saturates_at_the_force_limit_and_brakes_before_the_track_end():
    loose = _tracker(braking_time_s=0.1)  # a short braking time leaves the force limit as the binding one
    est = decode(STATE_ESTIMATE, encode(STATE_ESTIMATE, 0, 0.0, 0.0, {"x_hat": np.array([0.0, 0.3, 0.0, 0.0])}))
    out = loose.step(0.0, {"estimate": est, "plan": _plan([0.0, -1000.0, 0.0, 0.0])})
    assert out["force"]["force"][0] == pytest.approx(P.force_max, abs=1e-6)
    tr = _tracker()
    # Near the end of the track, moving outwards: the cart acceleration bound forces braking.
    x = np.array([0.85, 0.0, 1.0, 0.0])
    est = decode(STATE_ESTIMATE, encode(STATE_ESTIMATE, 1, 0.0, 0.0, {"x_hat": x}))
    tr.step(0.0, {"estimate": est, "plan": _plan([0.0, 0.0, 0.0, -1.0])})  # u_des > 0: push further out
    a_max = 2.0 * ((P.track_half_length - 0.1) - 0.85 - 1.0 * 0.5) / 0.5 ** 2
    assert tr.qp.results.x[0] <= a_max + 1e-6
    assert tr.force < 0.0


def test_tracker_with_no_estimate_commands_zero_force():
    tr = _tracker()
    assert tr.step(0.0, {})["force"]["force"][0] == 0.0 and tr.fallback == 1.0


def test_tracker_interpolates_the_plan_between_knots_and_holds_it_at_the_ends():
    tr = _tracker()
    rng = np.random.default_rng(3)
    x_ref, u_ref = rng.normal(size=(51, 4)), rng.normal(size=(50, 1))
    plan = decode(PLAN, encode(PLAN, 0, 0.0, 0.0, {"t0": np.array([0.5]), "dt": np.array([0.02]),
                                                 "x_ref": x_ref, "u_ref": u_ref, "K": np.zeros((1, 4))}))
    x, u = tr.reference(0.5 + 0.02 * 7.25, plan)   # a quarter of the way from knot 7 to knot 8
    np.testing.assert_allclose(x, 0.75 * x_ref[7] + 0.25 * x_ref[8], rtol=0, atol=1e-14)
    assert u == u_ref[7, 0]
    x, u = tr.reference(0.0, plan)                  # before the plan: its first knot
    np.testing.assert_allclose(x, x_ref[0], rtol=0, atol=0)
    assert u == u_ref[0, 0]
    x, u = tr.reference(10.0, plan)                 # after it: its last knot, the last input
    np.testing.assert_allclose(x, x_ref[50], rtol=0, atol=0)
    assert u == u_ref[49, 0]
