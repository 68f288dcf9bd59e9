"""WholeBodyController.warm_up leaves no trace: the torques after it are those of a new controller."""

import numpy as np

from robot_stack.scenarios.b1_z1.standing import standing_configuration
from robot_stack.wbc.controller import WholeBodyController


def test_torques_after_a_warm_up_equal_a_new_controllers_bit_for_bit():
    q0 = standing_configuration()
    fresh, warmed = WholeBodyController.from_config_file(), WholeBodyController.from_config_file()
    warmed.warm_up(q0, 5)
    assert warmed.qp_solves == 0 and warmed.ticks == 0 and warmed.status.mode == "none"
    rng = np.random.default_rng(3)
    plan = fresh.hold_plan(0.0, q0)
    plan.base_pos_world[2] += 0.02          # a plan the start state does not meet: the QP works
    for k in range(6):
        q = q0.copy()
        q[7:] += 0.01 * rng.standard_normal(q0.size - 7)
        v = 0.05 * rng.standard_normal(fresh.model.nv)
        t = 0.0025 * k
        tau_fresh, tau_warmed = fresh.step(t, q, v, plan), warmed.step(t, q, v, plan)
        assert fresh.status.mode == warmed.status.mode == "qp"
        assert fresh.status.qp_iterations == warmed.status.qp_iterations
        np.testing.assert_array_equal(tau_warmed, tau_fresh)


def test_a_warm_started_qp_differs_without_the_reset():
    """The check above can fail: without reset() a warm QP starts from the warm-up's solution."""
    q0 = standing_configuration()
    fresh, warmed = WholeBodyController.from_config_file(), WholeBodyController.from_config_file()
    plan = fresh.hold_plan(0.0, q0)
    v = np.zeros(fresh.model.nv)
    for _ in range(5):
        warmed.step(0.0, q0, v, plan)
    plan.base_pos_world[2] += 0.02
    fresh.step(0.0, q0, v, plan)
    warmed.step(0.0, q0, v, plan)
    assert fresh.status.qp_iterations != warmed.status.qp_iterations or \
        not np.array_equal(fresh.tau, warmed.tau)
