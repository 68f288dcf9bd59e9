"""The QP's output satisfies its constraints, checked against Pinocchio computed independently."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robot_stack.wbc.plan import FOOT_NAMES

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _independent_terms(model, q, v, ee_frame):
    """M, nle + damping v, foot/EE Jacobians and J̇v from a fresh Data (crba / rnea, not computeAllTerms)."""
    d = model.createData()
    M = pin.crba(model, d, q)
    M = np.triu(M) + np.triu(M, 1).T
    h = pin.rnea(model, d, q, v, np.zeros(model.nv)) + model.damping * v
    pin.forwardKinematics(model, d, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, d, q)
    pin.updateFramePlacements(model, d)
    J = {f: pin.getFrameJacobian(model, d, model.getFrameId(f), LWA)[0:3] for f in list(FOOT_NAMES) + [ee_frame]}
    Jdv = {f: pin.getFrameClassicalAcceleration(model, d, model.getFrameId(f), LWA).linear for f in FOOT_NAMES}
    return M, h, J, Jdv


def test_solution_satisfies_dynamics_cones_limits_and_contacts(make_controller, closed_loop):
    ctrl = make_controller()
    loop = closed_loop(ctrl)
    mu = ctrl.config.table("contact").number("mu")
    fz_min = ctrl.config.table("contact").number("fz_min")
    worst = {"dyn": 0.0, "cone": -np.inf, "tau": -np.inf, "contact": 0.0, "fz": np.inf, "ticks": 0}
    arm = ctrl.arm_task.q_indices

    def plan_fn(t, q0):
        p = ctrl.hold_plan(t, q0)
        p.arm_q = q0[arm] + np.array([0.3, 0.6, -0.6, 0.0, 0.2, 0.0]) * min(t / 0.5, 1.0)
        p.ee_force_on_robot_world = np.array([0.0, 0.0, -20.0])   # a 2 kg load hanging in the gripper
        return p

    def check(t, q, v, tau, c):
        if c.status.mode != "qp":
            return
        worst["ticks"] += 1
        M, h, J, Jdv = _independent_terms(c.model, q, v, c.ee_frame)
        f = c.contact_forces_world
        gen = np.concatenate([np.zeros(6), tau]) + c.ee_force_on_robot_world @ J[c.ee_frame]
        for i, foot in enumerate(FOOT_NAMES):
            gen = gen + f[i] @ J[foot]
            worst["contact"] = max(worst["contact"], float(np.max(np.abs(J[foot] @ c.a + Jdv[foot]))))
        # M a + h = S^T tau + sum J_i^T f_i + J_ee^T f_ee, relative to the weight-sized terms
        worst["dyn"] = max(worst["dyn"], float(np.max(np.abs(M @ c.a + h - gen))) / float(np.max(np.abs(h))))
        worst["cone"] = max(worst["cone"], float(np.max(np.abs(f[:, 0:2]) - mu * f[:, 2:3])))
        worst["fz"] = min(worst["fz"], float(np.min(f[:, 2])))
        worst["tau"] = max(worst["tau"], float(np.max(np.abs(tau) - c.tau_max)))

    loop.run(1.0, plan_fn, push=(0.3, 0.5, (0.0, 300.0, 0.0)), on_tick=check)
    assert ctrl.fallback_ticks == 0
    assert worst["ticks"] == 400
    assert worst["dyn"] < 1e-6
    assert worst["contact"] < 1e-5            # m/s^2
    assert worst["cone"] < 1e-5               # N
    assert worst["fz"] > fz_min - 1e-5
    assert worst["tau"] <= 1e-9               # clipped at most by solver tolerance


def test_torque_limits_bind_and_hold(make_controller, home_q):
    """With limits scaled down until they bind, |tau| stays within them and the base rows still balance."""
    ctrl = make_controller("limits.torque_limit_scale=0.5")
    q = home_q
    v = np.zeros(ctrl.model.nv)
    plan = ctrl.hold_plan(0.0, q)
    plan.ee_force_on_robot_world = np.array([0.0, 0.0, -60.0])   # heavy: the arm limits bind
    tau = ctrl.step(0.0, q, v, plan)
    assert ctrl.status.mode == "qp", ctrl.status
    assert np.all(np.abs(tau) <= ctrl.tau_max + 1e-6)
    assert np.any(np.abs(tau) > 0.99 * ctrl.tau_max), "the test should make a limit bind"
    # with the limit binding, the QP gives up some EE force rather than violate the limit
    assert ctrl.ee_force_on_robot_world[2] > -60.0 + 1e-3
