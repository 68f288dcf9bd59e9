"""FloatingBaseEstimator: against MuJoCo ground truth, and on synthetic sensors with known answers."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from estimation_test_support import BASE_CONFIG, run_standing
from robot_stack.config import Config, ConfigError
from robot_stack.estimation import BaseEstimatorSettings, FloatingBaseEstimator, LowPass
from robot_stack.models import robot
from robot_stack.models.state_conversion import (quat_wxyz_from_rotation, quat_xyzw_to_wxyz, rotation_from_quat_wxyz,
                                                 rotation_from_zyx)
from sim_bridge.tasks import load_task

SETTLE = 0.2  # s: the robot drops onto its soft contacts from the keyframe; errors are judged after


def _noise(channel: str) -> float:
    return load_task("b1_z1_stand").noise_table().number(channel)


# -- MuJoCo ground truth -------------------------------------------------------------------
@pytest.fixture(scope="module")
def pushed_run():
    """3 s of swaying (2.5 cm height, 2 cm lateral) with a 100 N, 0.2 s lateral push at 1.5 s."""
    return run_standing(3.0, sway=True, push_force=100.0)


def test_base_position_tracks_ground_truth_up_to_foot_slip(pushed_run):
    r = pushed_run
    after = r.t > SETTLE
    err = r.q_est[:, 0:3] - r.q_true[:, 0:3]
    # Leg odometry assumes stance feet do not move: when the true feet slide by d (mean over
    # feet), the estimate lags the base by d. The push slides them by about a centimetre ...
    slip = (r.feet_true[:, :, 0:2] - r.feet_true[0:1, :, 0:2]).mean(axis=1)
    assert r.foot_slip_xy().max() > 0.003
    # ... and the estimate is exact up to that slip within 1 mm over 3 s (no drift): measured 0.3 mm
    assert np.abs(err[after, 0:2] + slip[after]).max() < 1e-3
    # height is observable (feet on flat ground at a known height): within 2 mm (measured 0.6 mm)
    assert np.abs(err[after, 2]).max() < 2e-3
    # the filter's own position std stays bounded (no covariance blow-up)
    assert np.all(r.pos_std[-1] < 0.01)


def test_base_velocity_tracks_ground_truth(pushed_run):
    r = pushed_run
    after = r.t > SETTLE
    err = r.v_est[after, 0:3] - r.v_true[after, 0:3]   # v_local, Pinocchio convention
    true = r.v_true[after, 0:3]
    assert np.abs(true[:, 1]).max() > 0.1               # the push moved the base
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    # measured about 5.7, 10.6, 1.6 mm/s rms (y includes the push's foot slip)
    assert np.all(rms < 0.015)
    # on the axes that move (y: sway and push, z: knee bend), well below the motion's rms
    assert np.all(rms[1:] < 0.25 * np.sqrt(np.mean(true[:, 1:] ** 2, axis=0)))
    assert np.abs(err).max() < 0.06                     # measured 0.04 m/s (y, during the push)
    assert abs(np.mean(err[:, 2])) < 2e-3               # no bias in the vertical rate


def test_orientation_angular_velocity_and_joints_are_the_sensors(pushed_run):
    r = pushed_run
    sigma_quat, sigma_gyro = _noise("imu_quat_wxyz"), _noise("imu_gyro_body")
    sigma_q, sigma_v = _noise("joint_q"), _noise("joint_v")
    # rotation noise delta ~ N(0, s^2 I3): |delta| has rms s sqrt(3); max over 3000 samples < 2.5 s sqrt(3)
    angle = r.orientation_error()
    assert math.sqrt(np.mean(angle ** 2)) == pytest.approx(sigma_quat * math.sqrt(3), rel=0.1)
    assert angle.max() < 2.5 * sigma_quat * math.sqrt(3)
    # angular velocity and joints straight from the sensors (no filter configured): errors are the noise
    om = r.v_est[:, 3:6] - r.v_true[:, 3:6]
    np.testing.assert_allclose(np.sqrt(np.mean(om ** 2, axis=0)), sigma_gyro, rtol=0.1)
    jq = r.q_est[:, 7:] - r.q_true[:, 7:]
    jv = r.v_est[:, 6:] - r.v_true[:, 6:]
    assert math.sqrt(np.mean(jq ** 2)) == pytest.approx(sigma_q, rel=0.05)
    assert math.sqrt(np.mean(jv ** 2)) == pytest.approx(sigma_v, rel=0.05)
    # the quaternion is unit and in Pinocchio order (q[3:7] = xyzw), v local
    np.testing.assert_allclose(np.linalg.norm(r.q_est[:, 3:7], axis=1), 1.0, atol=1e-12)
    assert r.rejected == 0


def test_a_slower_estimator_than_the_plant_still_tracks():
    """Every 3rd plant reading (333 Hz, near the WBC's 400 Hz): the IMU acceleration is then a sample
    of the last substep, not the mean over the step; measured 0.9 mm (xy, slip-corrected),
    0.65 mm (z), 6 / 11 / 2 mm/s rms."""
    r = run_standing(3.0, sway=True, push_force=100.0, estimator_every=3)
    after = r.t > SETTLE
    err = r.q_est[:, 0:3] - r.q_true[:, 0:3]
    slip = (r.feet_true[:, :, 0:2] - r.feet_true[0:1, :, 0:2]).mean(axis=1)
    assert np.abs(err[after, 0:2] + slip[after]).max() < 2e-3
    assert np.abs(err[after, 2]).max() < 2e-3
    rms = np.sqrt(np.mean((r.v_est[after, 0:3] - r.v_true[after, 0:3]) ** 2, axis=0))
    assert np.all(rms < 0.015)
    assert np.median(np.diff(r.t)) == pytest.approx(3e-3)


def test_height_contact_rule_keeps_all_feet_in_stance_on_the_plant():
    r = run_standing(1.0, sway=True, overrides=['base_estimator.contact.rule="height"'])
    after = r.t > SETTLE
    assert r.stance[after].all()
    err = r.q_est[after, 2] - r.q_true[after, 2]
    assert np.abs(err).max() < 2e-3


@pytest.mark.slow
def test_no_drift_over_ten_seconds_of_swaying():
    r = run_standing(10.0, sway=True)
    after = r.t > SETTLE
    err = r.q_est[:, 0:3] - r.q_true[:, 0:3]
    slip = (r.feet_true[:, :, 0:2] - r.feet_true[0:1, :, 0:2]).mean(axis=1)
    assert np.abs(err[after, 0:2] + slip[after]).max() < 1e-3
    assert np.abs(err[after, 2]).max() < 2e-3
    last = r.t > r.t[-1] - 2.0
    assert np.sqrt(np.mean((r.v_est[last, 0:3] - r.v_true[last, 0:3]) ** 2)) < 0.01


# -- synthetic sensors ------------------------------------------------------------------
def _settings(**changes) -> BaseEstimatorSettings:
    s = BaseEstimatorSettings.from_config(Config.load(BASE_CONFIG).table("base_estimator"))
    return BaseEstimatorSettings(**{**s.__dict__, **changes})


def _home_q(model) -> np.ndarray:
    from sim_bridge import scenes

    home = scenes.scene_config("b1_z1").table("robot").table("home")
    q = pin.neutral(model)
    q[0:3] = home.vector("base_pos", length=3)
    jq = home.table("joint_q")
    for j in range(2, model.njoints):
        q[model.joints[j].idx_q] = jq.number(model.names[j])
    return q


def _sensors(R_wb, omega_b, f_imu_b, joint_q, joint_v, R_bi=np.eye(3)) -> dict:
    return {"imu_quat_wxyz": quat_wxyz_from_rotation(R_wb @ R_bi), "imu_gyro_body": R_bi.T @ omega_b,
            "imu_accel_body": f_imu_b, "joint_q": joint_q, "joint_v": joint_v}


def _foot_heights(model, q, feet) -> np.ndarray:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return np.array([data.oMf[model.getFrameId(f)].translation[2] for f in feet])


def test_noiseless_static_robot_is_estimated_exactly():
    model = robot("b1_z1")
    q = _home_q(model)
    q[0:2] = [0.3, -0.2]
    R = rotation_from_zyx([0.4, 0.0, 0.0])  # yawed; feet at one height
    q[3:7] = pin.Quaternion(R).coeffs()
    s0 = _settings()
    h = _foot_heights(model, q, s0.feet)
    est = FloatingBaseEstimator(model, _settings(initial_base_xy=(0.3, -0.2), foot_contact_height=float(h.mean())))
    g = -model.gravity.linear
    n = model.nv - 6
    for k in range(200):
        out = est.step(k * 1e-3, _sensors(R, np.zeros(3), R.T @ g, q[7:], np.zeros(n)))
    np.testing.assert_allclose(out["q"][0:3], q[0:3], atol=1e-9)
    np.testing.assert_allclose(abs(out["q"][3:7] @ q[3:7]), 1.0, atol=1e-12)
    np.testing.assert_allclose(out["q"][7:], q[7:], atol=0)
    np.testing.assert_allclose(out["v"], 0.0, atol=1e-9)
    assert out["stance"].all()
    np.testing.assert_allclose(out["foot_pos_world"][:, 2], h, atol=1e-9)


def test_imu_placement_rotation_and_lever_arm_are_accounted_for():
    """IMU rotated and 22 cm off the base origin, base spinning at 1 rad/s about a tilted axis:
    the output orientation and rate are the base's, and the centripetal acceleration of the IMU
    is not mistaken for base motion (integrated 1 s with no leg measurement)."""
    model = robot("b1_z1")
    R_bi = rotation_from_zyx([0.3, -0.5, 0.2])
    r_bi = np.array([0.2, 0.1, -0.05])
    model.addFrame(pin.Frame("imu_offset", 1, model.getFrameId("base"), pin.SE3(R_bi, r_bi), pin.FrameType.OP_FRAME))
    q = _home_q(model)
    est = FloatingBaseEstimator(model, _settings(imu_frame="imu_offset", contact_rule="input"))
    omega_b = np.array([0.3, -0.4, 0.866])  # constant, base frame (and world: it spins about itself)
    g = model.gravity.linear
    n = model.nv - 6
    dt = 1e-3
    for k in range(1001):
        t = k * dt
        R_wb = pin.exp3(omega_b * t)        # constant body rate about a fixed axis: omega_world = omega_b
        lever_w = R_wb @ r_bi
        a_imu_w = np.cross(omega_b, np.cross(omega_b, lever_w))  # base origin at rest
        R_wi = R_wb @ R_bi
        f_imu = R_wi.T @ (a_imu_w - g)
        mask = np.full(4, k == 0)           # stance only to initialise; then pure IMU integration
        out = est.step(t, {**_sensors(R_wb, omega_b, f_imu, q[7:], np.zeros(n), R_bi), "stance_mask": mask})
        if k == 0:
            # the spinning base makes the feet move: the first (leg) velocity is -mean(omega x r_foot)
            v0 = out["base_vel_world"]
        R_est = rotation_from_quat_wxyz(quat_xyzw_to_wxyz(out["q"][3:7]))
        np.testing.assert_allclose(R_est, R_wb, atol=1e-12)
        np.testing.assert_allclose(out["v"][3:6], omega_b, atol=1e-12)
    # IMU integration keeps it: without the lever-arm term it would change by |omega|^2 |r| ~ 0.2 m/s^2
    np.testing.assert_allclose(out["base_vel_world"], v0, atol=1e-9)
    assert not out["stance"].any()


def _lift_front_left(model, duration: float, lift: float):
    """Sensors of a robot standing still at home while its FL foot rises (knee bend) over `duration`
    s, then stays up as long again."""
    q0 = _home_q(model)
    idx = {n: model.joints[model.getJointId(n)].idx_q - 7 for n in ("FL_thigh_joint", "FL_calf_joint")}
    g = -model.gravity.linear
    dt, steps = 1e-3, int(2 * duration / 1e-3)
    for k in range(steps + 1):
        t = k * dt
        d = lift * min(t / duration, 1.0)
        rate = lift / duration if t < duration else 0.0
        jq, jv = q0[7:].copy(), np.zeros(model.nv - 6)
        jq[idx["FL_thigh_joint"]] += d
        jq[idx["FL_calf_joint"]] -= 2 * d
        jv[idx["FL_thigh_joint"]] = rate
        jv[idx["FL_calf_joint"]] = -2 * rate
        yield t, _sensors(np.eye(3), np.zeros(3), g, jq, jv), q0


@pytest.mark.parametrize("rule", ["all", "height", "input"])
def test_contact_rules_on_a_lifted_foot(rule):
    model = robot("b1_z1")
    q0 = _home_q(model)
    s0 = _settings()
    h = float(_foot_heights(model, q0, s0.feet).mean())
    est = FloatingBaseEstimator(model, _settings(contact_rule=rule, foot_contact_height=h))
    fl = s0.feet.index("FL_foot")
    mask = np.ones(4, dtype=bool)
    mask[fl] = False
    for t, sensors, q_true in _lift_front_left(model, 0.5, 0.15):   # the foot rises ~8 cm
        if rule == "input":
            sensors["stance_mask"] = mask if t > 0 else np.ones(4, dtype=bool)
        out = est.step(t, sensors)
    err = np.abs(out["q"][0:3] - q_true[0:3])
    foot_rise = out["foot_pos_world"][fl, 2] - h
    if rule == "all":
        assert out["stance"].all()
        assert err[2] > 0.01        # a swinging foot taken for a stance foot drags the base down
    elif rule == "height":
        err_all = 0.02              # measured with rule "all"
        assert not out["stance"][fl] and out["stance"].sum() == 3
        # the rising foot, counted as stance below the 2 cm threshold, dragged the base down; the
        # three stance feet's known height brings z back (x, y have no absolute reference)
        assert err[2] < 0.1 * err_all and err.max() < 1e-3
        assert foot_rise > 0.05     # and then followed freely
    else:
        assert not out["stance"][fl]
        assert err.max() < 1e-9


def test_joint_velocity_low_pass_reduces_encoder_noise():
    """Encoder rates = a slow 0.5 Hz wave plus white noise: the configured low pass cuts the noise by
    the first-order filter's std ratio sqrt(a / (2 - a)), a = 1 - exp(-2 pi f_c dt) (0.36 at 20 Hz, 1 kHz)."""
    model = robot("b1_z1")
    q = _home_q(model)
    cutoff, dt, sigma = 20.0, 1e-3, _noise("joint_v")
    est = FloatingBaseEstimator(model, _settings(joint_v_cutoff_hz=cutoff))
    rng = np.random.default_rng(3)
    n = model.nv - 6
    errs = []
    for k in range(3000):
        t = k * dt
        true = 0.05 * math.sin(2 * math.pi * 0.5 * t) * np.ones(n)
        out = est.step(t, _sensors(np.eye(3), np.zeros(3), -model.gravity.linear, q[7:],
                                   true + sigma * rng.standard_normal(n)))
        errs.append(out["v"][6:] - true)
    rms = math.sqrt(np.mean(np.array(errs[500:]) ** 2))
    a = 1.0 - math.exp(-2 * math.pi * cutoff * dt)
    assert rms / sigma == pytest.approx(math.sqrt(a / (2 - a)), rel=0.1)


# -- bad input ----------------------------------------------------------------------------
def _one_sample(model):
    return next(_lift_front_left(model, 0.5, 0.0))[1]


@pytest.mark.parametrize("key,value", [("imu_gyro_body", np.array([0.0, np.nan, 0.0])),
                                       ("joint_q", np.zeros(18)),
                                       ("imu_quat_wxyz", np.zeros(4)),
                                       ("imu_accel_body", None)])
def test_bad_sensors_raise_naming_the_key(key, value):
    model = robot("b1_z1")
    est = FloatingBaseEstimator(model, _settings())
    good = _one_sample(model)
    est.step(0.0, good)
    bad = dict(good)
    if value is None:
        del bad[key]
    else:
        bad[key] = value
    before = est.state.copy()
    with pytest.raises(ValueError, match=key):
        est.step(1e-3, bad)
    np.testing.assert_array_equal(est.state, before)  # untouched
    with pytest.raises(ValueError, match="time must not go back"):
        est.step(-1.0, good)


def test_hold_policy_returns_the_last_estimate_and_counts():
    model = robot("b1_z1")
    est = FloatingBaseEstimator(model, _settings(on_invalid="hold"))
    good = _one_sample(model)
    with pytest.raises(ValueError):                     # nothing to hold on the first call
        est.step(0.0, {**good, "joint_v": np.full(19, np.inf)})
    first = est.step(0.0, good)
    held = est.step(1e-3, {**good, "imu_accel_body": np.array([np.nan, 0.0, 0.0])})
    assert est.rejected == 1
    for k in first:
        np.testing.assert_array_equal(held[k], first[k])  # same stamp: its age shows downstream
    assert est.step(2e-3, good)["stamp"] == pytest.approx(2e-3)


def test_input_rule_needs_a_mask_and_config_errors_name_the_key():
    model = robot("b1_z1")
    est = FloatingBaseEstimator(model, _settings(contact_rule="input"))
    with pytest.raises(ValueError, match="stance_mask"):
        est.step(0.0, _one_sample(model))
    with pytest.raises(ValueError, match="stance_mask"):
        est.step(0.0, {**_one_sample(model), "stance_mask": np.ones(3, dtype=bool)})
    with pytest.raises(ConfigError, match="contact.rule"):
        FloatingBaseEstimator.from_config(Config.load(BASE_CONFIG).with_overrides(["base_estimator.contact.rule=magic"]),
                                          model)
    with pytest.raises(ConfigError, match="accel_psd"):
        FloatingBaseEstimator.from_config(Config.load(BASE_CONFIG).with_overrides(["base_estimator.process.accel_psd=-1"]),
                                          model)
    with pytest.raises(ValueError, match="foot frame"):
        FloatingBaseEstimator(model, _settings(feet=("FL_foot", "no_such_foot")))


def test_low_pass_is_exact_for_any_step_split():
    """Step response of a first-order low pass: 1 - exp(-2 pi f_c T), however T is divided."""
    lp = LowPass(3.0)
    lp(np.zeros(2), 0.0)
    rng = np.random.default_rng(1)
    steps = rng.uniform(1e-4, 2e-2, 50)
    for dt in steps:
        y = lp(np.ones(2), dt)
    np.testing.assert_allclose(y, 1.0 - math.exp(-2 * math.pi * 3.0 * steps.sum()), rtol=1e-12)
    np.testing.assert_array_equal(LowPass(0.0)(np.array([1.0, 2.0]), 1e-3), [1.0, 2.0])
    with pytest.raises(ValueError, match="cutoff_hz"):
        LowPass(-1.0)
