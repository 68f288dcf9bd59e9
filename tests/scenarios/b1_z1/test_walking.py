"""Walking on the B1 + Z1 core: the gait as MPC parameters and WBC swing targets (walking.py),
the stance mask in the OCP, and the whole-body QP's forces under a trot plan."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from robot_stack.config import ConfigError
from robot_stack.scenarios.b1_z1.rigid_body import RigidBody, base_dynamics, stance_masked_forces
from robot_stack.scenarios.b1_z1.settings import WalkingSettings
from robot_stack.scenarios.b1_z1.walking import Walking, load_gait

STAGE_S = 1.0 / 15.0
FEET0 = np.array([[0.35, -0.2, 0.0], [0.35, 0.2, 0.0], [-0.35, -0.2, 0.0], [-0.35, 0.2, 0.0]])
BASE0 = np.array([0.0, 0.0, 0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)
WEIGHT_N = 600.0
FLOOR_N = 10.0


def trot(start_s: float = 0.0, **kw) -> Walking:
    settings = WalkingSettings(gait="trot", start_s=start_s, **kw)
    gait = load_gait(settings, STAGE_S)
    return Walking(settings, gait, FEET0, BASE0, WEIGHT_N, FLOOR_N, 9.81)


def test_stance_mask_removes_a_swing_foots_force_from_the_dynamics():
    """The same forces with foot 2 masked: the base accelerates as if that foot's force were zero."""
    body = RigidBody(50.0, np.diag([1.0, 2.0, 2.5]))
    x = ca.DM(np.r_[0.0, 0.0, 0.5, np.zeros(9)])
    u = np.r_[np.tile([1.0, -2.0, 120.0], 4), [3.0, 0.0, -5.0]]
    feet, com = ca.DM(FEET0.reshape(-1)), ca.DM([0.01, 0.0, 0.02])
    u_zeroed = u.copy()
    u_zeroed[6:9] = 0.0
    masked = ca.evalf(base_dynamics(x, ca.DM(u), ca.DM([0.5, 0, 0.8]), feet, com, body, 9.81, ca.DM([1, 1, 0, 1])))
    want = ca.evalf(base_dynamics(x, ca.DM(u_zeroed), ca.DM([0.5, 0, 0.8]), feet, com, body, 9.81))
    np.testing.assert_allclose(np.array(masked), np.array(want), atol=1e-12)
    ones = ca.evalf(stance_masked_forces(ca.DM(u), ca.DM.ones(4)))
    np.testing.assert_array_equal(np.array(ones).ravel(), u)


def test_horizon_follows_the_schedule_with_the_weight_on_the_stance_feet():
    w = trot()
    t = 0.37
    nodes = t + STAGE_S * np.arange(16)
    h = w.horizon(t, nodes, FEET0.reshape(-1), np.zeros(3), BASE0)
    want = w.schedule.stage_stance(np.append(nodes, nodes[-1] + STAGE_S))
    np.testing.assert_array_equal(h.stance > 0.5, want)
    for k in range(16):
        z = h.u_ref_feet[k, 2::3]
        on = h.stance[k] > 0.5
        np.testing.assert_allclose(z[on].sum(), WEIGHT_N)
        np.testing.assert_allclose(z[~on], FLOOR_N)
    # standing still with zero velocity and command: every foothold is the start footprint
    np.testing.assert_allclose(h.feet.reshape(16, 4, 3), np.broadcast_to(FEET0, (16, 4, 3)), atol=1e-12)
    np.testing.assert_allclose(h.base_ref, np.broadcast_to(BASE0, (16, 12)))


def test_a_foot_moves_to_its_foothold_at_the_stage_of_its_touch_down():
    """Commanded forward at 0.3 m/s: each foot keeps its position until the stage of its next
    touch-down (majority rule), then stands on the Raibert foothold of that touch-down."""
    w = trot(base_velocity=(0.3, 0.0, 0.0))
    t = 1.02
    nodes = t + STAGE_S * np.arange(16)
    v = np.array([0.3, 0.0, 0.0])
    feet_now = FEET0 + np.array([0.01, 0.0, 0.0])
    h = w.horizon(t, nodes, feet_now.reshape(-1), v, BASE0)
    feet = h.feet.reshape(16, 4, 3)
    state = w.schedule.state(t)
    for i in range(4):
        td = state.next_touchdown_s[i]
        k_td = int(np.flatnonzero(nodes + 0.5 * STAGE_S >= td)[0])
        if state.stance[i]:
            np.testing.assert_allclose(feet[:k_td, i], np.broadcast_to(feet_now[i], (k_td, 3)))
        ref_td = np.array([np.interp(td, nodes, h.base_ref[:, j]) for j in range(12)])
        # v = v_cmd: the foothold is the hip's ground projection at mid-stance
        stance_s = w.gait.stance_s
        want = np.array([ref_td[0] + FEET0[i, 0] + 0.3 * stance_s / 2.0, FEET0[i, 1], 0.0])
        np.testing.assert_allclose(feet[k_td, i], want, atol=1e-12)
        np.testing.assert_allclose(h.footholds[i], want, atol=1e-12)
    # the base reference moves at the command from the first lift-off
    t0 = w.schedule.intervals[0][0]
    np.testing.assert_allclose(h.base_ref[:, 0], 0.3 * np.maximum(nodes - t0, 0.0), atol=1e-12)


def test_swing_targets_start_at_the_lift_off_and_end_on_the_foothold():
    w = trot()
    assert w.gait.touchdown_depth_m > 0.0
    feet = FEET0.copy()
    t_lift = w.schedule.intervals[0][0]
    swing_s = w.gait.swing_s
    first = None
    target = FEET0 + np.array([0.05, 0.0, 0.0])
    for t in t_lift + 0.0025 * np.arange(-4, int(round(swing_s / 0.0025)) + 4):
        stance, pos, vel, acc = w.swing_targets(t, feet, target)
        for i in np.flatnonzero(~stance):
            phase = w.schedule.state(t).phase[i]
            if first is None:
                first = (i, pos[i].copy(), vel[i].copy())
            depth = w.gait.touchdown_depth_m
            assert pos[i, 2] >= FEET0[i, 2] - depth - 1e-12
            assert pos[i, 2] <= FEET0[i, 2] + w.gait.swing_height_m + 1e-9
            if phase > 0.999:   # the curve ends touchdown_depth_m below the foothold
                np.testing.assert_allclose(pos[i], target[i] - [0.0, 0.0, depth], atol=1e-4)
    i, p0, v0 = first
    np.testing.assert_allclose(p0, FEET0[i], atol=1e-12)      # from where the foot lifted off
    np.testing.assert_allclose(v0, 0.0, atol=1e-12)


def test_bad_walking_input_is_a_config_error_naming_the_key():
    with pytest.raises(ConfigError, match="walking.base_velocity"):
        load_gait(WalkingSettings(gait="trot", base_velocity=(0.9, 0.0, 0.0)), STAGE_S)
    with pytest.raises(ConfigError, match="walking.gait"):
        load_gait(WalkingSettings(gait="gallop"), STAGE_S)
    with pytest.raises(ConfigError, match="duty_factor"):
        load_gait(WalkingSettings(gait="trot", gait_overrides=("gait.duty_factor=0.4",)), STAGE_S)
    with pytest.raises(ConfigError, match="period_s"):
        load_gait(WalkingSettings(gait="trot", gait_overrides=("gait.period_s=0.1",)), STAGE_S)
    with pytest.raises(ConfigError, match="swing_height_m"):
        load_gait(WalkingSettings(gait="trot", gait_overrides=("gait.swing_height_m=-0.01",)), STAGE_S)
    with pytest.raises(ValueError, match="stop_s"):
        WalkingSettings(gait="trot", start_s=2.0, stop_s=1.0)


def test_wbc_puts_no_force_on_a_swing_foot_and_keeps_stance_forces_in_their_cones():
    """A trot plan (FL and RR in swing, on their curves) on the WBC at the standing posture:
    the solution's swing-foot forces are zero, every stance force is inside its pyramid, and
    the swing feet accelerate toward their targets (upward at lift-off)."""
    from robot_stack.scenarios.b1_z1.standing import standing_configuration
    from robot_stack.scenarios.b1_z1.walking import feet_positions
    from robot_stack.scenarios.b1_z1.rigid_body import foot_frame_ids
    from robot_stack.wbc import WholeBodyController

    wbc = WholeBodyController.from_config_file()
    q = standing_configuration({})
    v = np.zeros(wbc.model.nv)
    stance = np.array([True, False, False, True])
    plan = wbc.hold_plan(0.0, q, stance=stance)
    data = wbc.model.createData()
    feet = feet_positions(wbc.model, data, foot_frame_ids(wbc.model), q)
    target = feet.copy()
    target[~stance, 2] += 0.03
    plan.foot_pos_world = target
    plan.foot_vel_world = np.zeros((4, 3))
    plan.foot_acc_world = np.zeros((4, 3))
    wbc.step(0.0, q, v, plan)
    assert wbc.status.mode == "qp", wbc.status
    f = wbc.contact_forces_world
    np.testing.assert_allclose(f[~stance], 0.0, atol=1e-5)   # N: the QP's tolerance (eps_abs 1e-6)
    mu = wbc.friction.mu
    for i in np.flatnonzero(stance):
        assert f[i, 2] >= wbc.friction.fz_min - 1e-6
        assert abs(f[i, 0]) <= mu * f[i, 2] + 1e-6 and abs(f[i, 1]) <= mu * f[i, 2] + 1e-6
    # the swing feet's vertical acceleration: J a + Jdot v toward the target (kp * 3 cm > 0)
    import pinocchio as pin

    pin.computeJointJacobians(wbc.model, data, q)
    for i, fid in enumerate(foot_frame_ids(wbc.model)):
        if stance[i]:
            continue
        J = pin.getFrameJacobian(wbc.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        assert (J @ wbc.a)[2] > 1.0
    assert math.isfinite(float(np.sum(wbc.tau)))


def test_the_next_touch_down_is_the_schedules_through_a_stop():
    """Walking._touchdown_after (one period on, while lift-offs are scheduled) against the
    schedule's own next touch-down, for every foot over a walk that starts and stops."""
    w = trot(start_s=0.0, stop_s=3.0)
    for i in range(4):
        td = float(w.schedule.state(0.0).next_touchdown_s[i])
        while np.isfinite(td):
            want = float(w.schedule.state(td + 1e-9).next_touchdown_s[i])
            got = w._touchdown_after(i, td)
            assert (np.isinf(want) and np.isinf(got)) or abs(got - want) < 1e-9, (i, td, got, want)
            td = got
        assert td == np.inf
