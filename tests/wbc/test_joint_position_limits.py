"""Joint position-limit rows of the whole-body QP: the bounds against their closed form, a
simulation-free rollout that drives joints past their range (stopped with the rows, past it
without), and the standing hold in MuJoCo with the rows on."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from robot_stack.config import ConfigError
from robot_stack.wbc import WholeBodyController
from robot_stack.wbc.qp_layout import QP_INFINITY

DT = 1.0 / 400.0    # s, the controller's tick


@pytest.fixture(scope="module")
def ctrl() -> WholeBodyController:
    return WholeBodyController.from_config_file()


def _limits(ctrl: WholeBodyController) -> tuple[float, float, float]:
    """(margin rad, horizon s, a_max rad/s^2) from the config."""
    t = ctrl.config.table("limits")
    return t.number("position_margin_rad"), t.number("position_horizon_s"), t.number("position_max_acceleration")


def _joint(ctrl: WholeBodyController, name: str) -> tuple[int, int, int, float, float]:
    """(row k, q index, v index, q_min, q_max) of joint `name`."""
    m = ctrl.model
    j = m.joints[m.getJointId(name)]
    return (ctrl.joint_names.index(name), j.idx_q, j.idx_v, float(m.lowerPositionLimit[j.idx_q]),
            float(m.upperPositionLimit[j.idx_q]))


def _upper_bound(q: float, v: float, hi: float, T: float, a_max: float) -> float:
    """The closed form of a row's upper bound u (rad/s^2), written out (no bound: QP_INFINITY)."""
    look_ahead = 2.0 * (hi - q - v * T) / T ** 2
    damper = (math.sqrt(2.0 * a_max * max(hi - q - v * T, 0.0)) - v) / T
    u = max(min(look_ahead, damper), -a_max)
    return QP_INFINITY if u >= a_max else u


def _step(ctrl: WholeBodyController, q: np.ndarray, v: np.ndarray, plan=None):
    plan = plan if plan is not None else ctrl.hold_plan(0.0, q)
    ctrl.step(plan.stamp, q, v, plan)
    assert ctrl.status.mode == "qp", ctrl.status
    rows = ctrl.position_rows
    return ctrl.qp.l[rows].copy(), ctrl.qp.u[rows].copy(), ctrl.qp.C[rows].copy()


def test_rows_are_the_closed_form_at_a_hand_made_state(ctrl, home_q):
    """joint1 (arm yaw) 0.05 rad inside its upper bound, moving toward it at 0.6 rad/s, its
    target beyond the range: the QP's a_1 is held at the hand-computed bound (the task asks
    for ~114 rad/s^2); a hip joint at 0 (range +-0.75) has inactive rows."""
    margin, T, a_max = _limits(ctrl)
    k, iq, iv, q_min, q_max = _joint(ctrl, "joint1")
    hi = q_max - margin
    q, v = home_q.copy(), np.zeros(ctrl.model.nv)
    q[iq], v[iv] = hi - 0.05, 0.6
    plan = ctrl.hold_plan(0.0, q)
    plan.arm_q[0] = 3.0
    l, u, C = _step(ctrl, q, v, plan)
    # one row per joint: a unit entry on its acceleration where a side is bounded, else zero
    want_C = np.zeros_like(C)
    bounded = (l > -QP_INFINITY) | (u < QP_INFINITY)
    want_C[np.flatnonzero(bounded), ctrl._v_joints[bounded]] = 1.0
    assert np.array_equal(C, want_C) and bounded[k] and bounded.sum() < len(bounded)
    by_hand = 2.0 * (0.05 - 0.6 * T) / T ** 2                     # the look-ahead term is the smaller here
    assert by_hand < (math.sqrt(2.0 * a_max * (0.05 - 0.6 * T)) - 0.6) / T and by_hand > -a_max
    assert u[k] == pytest.approx(by_hand, rel=1e-12)
    a1 = ctrl.a[iv]
    assert a1 <= by_hand + 1e-6 and a1 == pytest.approx(by_hand, abs=1e-4)   # active: the task wants more
    # far from its limits: the hip's rows leave its acceleration free by a wide slack
    k_hip, _, iv_hip, *_ = _joint(ctrl, "FR_hip_joint")
    assert l[k_hip] < ctrl.a[iv_hip] - 100.0 and ctrl.a[iv_hip] < u[k_hip] - 100.0
    # without the rows, the same tick accelerates joint1 far past that bound
    free = WholeBodyController.from_config_file(overrides=["limits.position_limits=false"])
    free.step(0.0, q, v, plan)
    assert free.status.mode == "qp" and free.a[iv] > by_hand + 50.0


@pytest.mark.parametrize("dq, v, term", [
    (0.0, 0.0, "at the bound at rest: may stay"),
    (0.1, 0.0, "outside: comes back at a_max"),
    (-0.5, 4.0, "fast toward the bound: the braking damper"),
    (-0.2, 8.0, "too fast: brakes at a_max"),
    (-0.05, -1.0, "moving away: no bound"),
    (-0.3, 0.0, "far at rest: no bound"),
])
def test_upper_bound_branches(ctrl, home_q, dq, v, term):
    """u of joint1 at hi + dq with velocity v, against the closed form, and which term it is."""
    margin, T, a_max = _limits(ctrl)
    k, iq, iv, q_min, q_max = _joint(ctrl, "joint1")
    hi = q_max - margin
    q, vel = home_q.copy(), np.zeros(ctrl.model.nv)
    q[iq], vel[iv] = hi + dq, v
    l, u, _ = _step(ctrl, q, vel)
    assert u[k] == pytest.approx(_upper_bound(hi + dq, v, hi, T, a_max), rel=1e-12, abs=1e-9)
    assert l[k] <= u[k]
    if term.startswith("at the bound"):
        assert u[k] == pytest.approx(0.0, abs=1e-9)
    elif term.startswith("outside") or term.startswith("too fast"):
        assert u[k] == -a_max
    elif term.startswith("fast"):
        assert u[k] == pytest.approx((math.sqrt(2.0 * a_max * (0.5 - 4.0 * T)) - 4.0) / T, rel=1e-12)
        assert u[k] < 2.0 * (0.5 - 4.0 * T) / T ** 2
    else:
        assert u[k] == QP_INFINITY


def test_rest_stops_are_free_and_far_sides_unbounded(ctrl, home_q):
    """At the home posture: the Z1's rest stops (joint2 lower, joint3 upper, gripper closed)
    have no bound, their other sides and every leg joint (far from its limits, at rest) none
    either; with position_free_rest_stops = false the rest stops are bounded at the posture."""
    l, u, _ = _step(ctrl, home_q, np.zeros(ctrl.model.nv))
    pl = ctrl.position_limits
    names = ctrl.joint_names
    assert [names[i] for i in np.flatnonzero(pl.free_lower)] == ["joint2"]
    assert [names[i] for i in np.flatnonzero(pl.free_upper)] == ["joint3", "jointGripper"]
    assert np.all(l == -QP_INFINITY) and np.all(u == QP_INFINITY)
    assert not ctrl.qp.C[ctrl.position_rows].any()             # far from every limit: zero rows
    strict = WholeBodyController.from_config_file(overrides=["limits.position_free_rest_stops=false"])
    l, u, _ = _step(strict, home_q, np.zeros(strict.model.nv))
    k3, k_g = names.index("joint3"), names.index("jointGripper")
    assert u[k3] == pytest.approx(0.0, abs=1e-12) and u[k_g] == pytest.approx(0.0, abs=1e-12)   # may stay
    assert l[names.index("joint2")] == pytest.approx(0.0, abs=1e-12)


def test_numpy_bounds_equal_the_generated_rows(ctrl, home_q):
    """JointPositionLimits.bounds (numpy) gives the generated function's l, u at random states."""
    rng = np.random.default_rng(7)
    pl = ctrl.position_limits
    for _ in range(5):
        q = home_q.copy()
        q[pl.q_indices] = rng.uniform(pl.q_min - 0.1, pl.q_max + 0.1)
        v = np.zeros(ctrl.model.nv)
        v[pl.v_indices] = rng.normal(scale=3.0, size=pl.n_rows)
        ctrl.cfg_pin.q[:], ctrl.cfg_pin.v[:] = q, v
        ctrl.qp_data.update()
        want_l, want_u = pl.bounds(q, v)
        np.testing.assert_allclose(ctrl.qp.l[ctrl.position_rows], want_l, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(ctrl.qp.u[ctrl.position_rows], want_u, rtol=1e-12, atol=1e-9)
        assert np.all(want_l <= want_u)


def _rollout(ctrl: WholeBodyController, q0: np.ndarray, plan, seconds: float) -> np.ndarray:
    """Integrate q, v with the QP's a at 400 Hz (no simulator); every tick must be a QP tick.
    Returns q per tick (ticks, nq)."""
    m = ctrl.model
    q, v = q0.copy(), np.zeros(m.nv)
    qs = []
    for i in range(int(round(seconds / DT))):
        t = i * DT
        plan.stamp = t
        ctrl.step(t, q, v, plan)
        assert ctrl.status.mode == "qp", (t, ctrl.status)
        v = v + ctrl.a * DT
        q = pin.integrate(m, q, v * DT)
        qs.append(q.copy())
    return np.array(qs)


@pytest.mark.parametrize("joint, target", [("joint1", 3.2), ("FR_calf_joint", -0.2)])
def test_rollout_stops_a_joint_driven_past_its_range(home_q, joint, target):
    """An arm joint (plan.arm_q) or the calf of a lifted leg (plan.leg_q, its foot out of
    stance) asked to go past its upper limit: with the rows it stops inside [q_min, q_max],
    within the margin of q_max; without them it goes past q_max."""
    finals = {}
    for rows_on in (True, False):
        ctrl = WholeBodyController.from_config_file(
            overrides=[] if rows_on else ["limits.position_limits=false"])
        margin, T, a_max = _limits(ctrl)
        k, iq, iv, q_min, q_max = _joint(ctrl, joint)
        if joint.startswith("joint"):
            plan = ctrl.hold_plan(0.0, home_q)
            plan.arm_q[ctrl.arm_task.q_indices.tolist().index(iq)] = target
        else:
            plan = ctrl.hold_plan(0.0, home_q, stance=np.array([False, True, True, True]))
            plan.leg_q[ctrl._leg_q.tolist().index(iq)] = target
        qs = _rollout(ctrl, home_q, plan, 1.5)
        finals[rows_on] = qs[:, iq]
    with_rows, without = finals[True], finals[False]
    assert without.max() > q_max + 0.1                          # the task alone drives it past
    assert with_rows.max() <= q_max + 1e-9 and with_rows.min() >= q_min
    tail = with_rows[-40:]                                     # the last 0.1 s: stopped in the margin band
    assert np.ptp(tail) < 1e-4
    assert q_max - margin - 1e-3 <= tail[-1] <= q_max


@pytest.mark.parametrize("free_rest_stops", [True, False])
def test_standing_hold_is_feasible_with_the_rows(closed_loop, make_controller, free_rest_stops):
    """MuJoCo closed loop, 1 s on the hold plan with the rows on: every tick a QP tick; with the
    rest stops free no row binds (the arm rests on them, the legs are far from their limits),
    with them bounded only rest-stop rows may bind."""
    ctrl = make_controller(f"limits.position_free_rest_stops={str(free_rest_stops).lower()}")
    assert ctrl.position_limits is not None
    loop = closed_loop(ctrl)
    pl = ctrl.position_limits
    binding = set()

    def on_tick(t, q, v, tau, c):
        assert c.status.mode == "qp", (t, c.status)
        l, u = pl.bounds(q, v)
        a = c.a[pl.v_indices]
        binding.update(c.joint_names[k] for k in np.flatnonzero((a - l < 1e-6) | (u - a < 1e-6)))

    log = loop.run(1.0, lambda t, q0: ctrl.hold_plan(t, q0), on_tick=on_tick)
    assert log.mode.count("qp") == len(log.mode) == 400
    if free_rest_stops:
        assert not binding, binding
    else:
        assert binding <= {"joint2", "joint3", "jointGripper"}, binding
    q = np.array(log.q)
    assert abs(q[-1, 2] - loop.q0[2]) < 5e-3                    # still standing


def test_config_errors_name_their_key(wbc_config):
    with pytest.raises(ConfigError, match="limits.position_margin_rad"):
        WholeBodyController(wbc_config.with_overrides(["limits.position_margin_rad=0.8"]))
    with pytest.raises(ConfigError, match="position_horizon_s"):
        WholeBodyController(wbc_config.with_overrides(["limits.position_horizon_s=0.0"]))
    off = WholeBodyController(wbc_config.with_overrides(["limits.position_limits=false"]))
    assert off.position_limits is None and off.position_rows.stop == off.position_rows.start
