"""Fallback (posture hold) on stale plans, failed QPs and bad input; clear errors for caller bugs."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.wbc import WholeBodyPlan

SAG_BOUND = 0.025   # m, base height drop allowed under the fallback PD


def test_stale_plan_triggers_fallback_and_holds_posture(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    max_age = ctrl.max_plan_age
    frozen = ctrl.hold_plan(0.0, loop.q0)            # stamp 0: the MPC stops publishing

    log = loop.run(1.5, lambda t, q0: frozen)
    t, q, _, _ = log.arrays()
    modes = np.array(log.mode)
    assert np.all(modes[t <= max_age] == "qp")
    assert np.all(modes[t > max_age + 1e-9] == "fallback")
    assert ctrl.fallback_counts["stale_plan"] == int(np.sum(t > max_age + 1e-9))
    assert ctrl.status.reason == "stale_plan"
    # holds: joints near the last good posture; the pure joint PD (no gravity feedforward)
    # lets the base sag (measured 1.4 cm) but it stays up
    assert np.max(np.abs(q[-1, 7:] - loop.q0[7:])) < 0.05
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < SAG_BOUND

    # a fresh plan brings the QP back
    log2 = loop.run(0.1, lambda tt, q0: ctrl.hold_plan(tt, q0))
    assert log2.mode[-1] == "qp"
    assert ctrl.fallback_counts["stale_plan"] == int(np.sum(t > max_age + 1e-9))


def test_infeasible_qp_from_the_start_falls_back(make_controller, closed_loop):
    # one iteration for a 1e-14 tolerance: proxsuite reports MAX_ITER_REACHED every tick (a genuine solver failure;
    # the QP itself is always feasible: accelerations are free, the robot may "plan" to fall)
    ctrl = make_controller("solver.max_iter=1", "solver.eps_abs=1e-14")
    loop = closed_loop(ctrl)
    log = loop.run(1.0, lambda t, q0: ctrl.hold_plan(t, q0))
    _, q, _, tau = log.arrays()
    assert ctrl.fallback_counts["qp_failed"] == len(log.t)
    assert ctrl.cold_restarts == len(log.t)                     # each failure was retried cold first
    assert ctrl.status.qp_status != "PROXQP_SOLVED"
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < SAG_BOUND     # the PD holds the robot up
    assert np.all(np.isfinite(tau))


def test_an_infeasible_tick_is_solved_without_its_limit_rows(make_controller):
    """A tick recorded in a trot on the estimator's state (data/infeasible_trot_tick.npz: two
    stance feet, the friction and torque rows in conflict, PROXQP_PRIMAL_INFEASIBLE): solved
    again without the torque-limit and joint-position rows, it stays in mode "qp" with its
    torques clipped to the limits, counted once; the friction rows still hold."""
    from pathlib import Path

    d = np.load(Path(__file__).parent / "data" / "infeasible_trot_tick.npz")
    plan = WholeBodyPlan(**{k[5:]: d[k] for k in d.files if k.startswith("plan_")})
    ctrl = make_controller("tasks.arm.weight=0.05", "tasks.end_effector.kp=0.0", "tasks.end_effector.kd=0.0")
    tau = ctrl.step(float(d["t"]), d["q"], d["v"], plan)
    assert ctrl.status.mode == "qp" and ctrl.limit_relaxations == 1, ctrl.status
    assert ctrl.fallback_ticks == 0
    assert np.all(np.abs(tau) <= ctrl.tau_max + 1e-12)
    f = ctrl.contact_forces_world
    mu = ctrl.friction.mu
    for i in np.flatnonzero(plan.stance):
        assert abs(f[i, 0]) <= mu * f[i, 2] + 1e-6 and abs(f[i, 1]) <= mu * f[i, 2] + 1e-6
    np.testing.assert_allclose(f[~plan.stance], 0.0, atol=1e-5)


def test_qp_failure_mid_run_holds_last_good_posture(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    arm = ctrl.arm_task.q_indices
    target = loop.q0[arm] + np.array([0.0, 0.5, -0.5, 0.0, 0.0, 0.0])

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.arm_q = q0[arm] + (target - q0[arm]) * min(t / 0.6, 1.0)
        return p

    def fail_at(t, q, v, tau, c):
        if abs(t - 0.3) < 1e-9:
            c.qp.configure(eps_abs=1e-14, max_iter=1)          # from now on every solve fails
            q_good[:] = q[7:]

    q_good = np.zeros(ctrl.model.nq - 7)
    log = loop.run(1.0, plan_fn, on_tick=fail_at)
    t, q, _, _ = log.arrays()
    modes = np.array(log.mode)
    assert np.all(modes[t < 0.3 - 1e-9] == "qp")
    assert np.all(modes[t > 0.3 + 1e-9] == "fallback")
    assert ctrl.fallback_counts["qp_failed"] == int(np.sum(t > 0.3 + 1e-9))
    # the hold posture is the state of the last successful tick (within one tick of motion)
    assert np.max(np.abs(ctrl.fallback.q_hold - q_good)) < 0.02
    assert np.max(np.abs(q[-1, 7:] - ctrl.fallback.q_hold)) < 0.05
    assert np.max(np.abs(q[:, 2] - loop.q0[2])) < SAG_BOUND


def test_nan_plan_falls_back_wrong_shapes_raise(make_controller, home_q):
    ctrl = make_controller()
    v = np.zeros(ctrl.model.nv)
    plan = ctrl.hold_plan(0.0, home_q)
    assert ctrl.step(0.0, home_q, v, plan) is not None and ctrl.status.mode == "qp"

    bad = ctrl.hold_plan(0.0, home_q)
    bad.contact_forces_world[1, 2] = np.nan
    tau = ctrl.step(0.0025, home_q, v, bad)
    assert ctrl.status.reason == "invalid_plan" and "contact_forces_world" in ctrl.status.detail
    assert np.all(np.isfinite(tau))
    bad = ctrl.hold_plan(0.0, home_q)
    bad.base_quat_xyzw = np.array([0.0, 0.0, 0.0, 2.0])
    ctrl.step(0.005, home_q, v, bad)
    assert ctrl.status.reason == "invalid_plan" and "quat" in ctrl.status.detail
    bad = ctrl.hold_plan(0.0, home_q)
    bad.arm_q = np.zeros(5)                                    # mutated after construction
    ctrl.step(0.0075, home_q, v, bad)
    assert ctrl.status.reason == "invalid_plan" and "arm_q" in ctrl.status.detail
    ctrl.step(0.01, home_q, v, None)
    assert ctrl.status.reason == "no_plan"
    assert ctrl.fallback_counts == {"no_plan": 1, "invalid_plan": 3, "stale_plan": 0, "qp_failed": 0}

    with pytest.raises(ValueError, match="base_pos_world"):
        WholeBodyPlan(stamp=0.0, base_pos_world=[0.0, 0.0], base_quat_xyzw=[0, 0, 0, 1])
    with pytest.raises(ValueError, match="contact_forces_world"):
        WholeBodyPlan(stamp=0.0, base_pos_world=[0, 0, 0.5], base_quat_xyzw=[0, 0, 0, 1],
                      contact_forces_world=np.zeros(12))
    with pytest.raises(ValueError, match="q must have shape"):
        ctrl.step(0.0, home_q[:-1], v, plan)
    with pytest.raises(ValueError, match="v must be finite"):
        ctrl.step(0.0, home_q, np.full(ctrl.model.nv, np.nan), plan)
    with pytest.raises(ValueError, match="t must be finite"):
        ctrl.step(float("nan"), home_q, v, plan)
    q_bad = home_q.copy()
    q_bad[3:7] = [0.0, 0.0, 0.0, 0.5]
    with pytest.raises(ValueError, match="unit quaternion"):
        ctrl.step(0.0, q_bad, v, plan)
    with pytest.raises(TypeError, match="WholeBodyPlan"):
        ctrl.step(0.0, home_q, v, {"stamp": 0.0})


def test_config_errors_name_the_key(make_controller):
    with pytest.raises(ConfigError, match="frames.feet"):
        make_controller('frames.feet=["FL_foot", "FR_foot", "RL_foot", "RR_foot"]')
    with pytest.raises(ConfigError, match="contact.mu"):
        make_controller("contact.mu=-1.0")
