"""ConstantAccelerationFilter: discretisation, consistency with its covariance, exactness, variable dt."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from robot_stack.config import Config, ConfigError, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter
from robot_stack.estimation.acceleration_filter import process_noise, transition

LOAD_CONFIG = repo_configs_dir() / "estimation" / "load_acceleration.toml"
DOOR_CONFIG = repo_configs_dir() / "estimation" / "door_acceleration.toml"


@pytest.mark.parametrize("dt", [1e-4, 2.5e-3, 0.1, 1.3])
def test_discretisation_matches_van_loan_matrix_exponential(dt):
    """F = exp(A dt), Q = int_0^dt exp(A s) G q G' exp(A s)' ds (Van Loan 1978)."""
    q = 7.0
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    GqG = np.diag([0.0, 0.0, q])
    M = np.block([[-A, GqG], [np.zeros((3, 3)), A.T]]) * dt
    E = scipy.linalg.expm(M)
    F = E[3:, 3:].T
    Q = F @ E[0:3, 3:]
    np.testing.assert_allclose(transition(dt), scipy.linalg.expm(A * dt), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(transition(dt), F, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(process_noise(dt, q), Q, rtol=1e-8, atol=1e-14 * q)


def _white_jerk_run(q, r_p, r_v, dt_of_step, steps, rng, n=1):
    """A trajectory drawn from the filter's own model (exact discretisation), measured with the
    model's noise: the filter's covariance must then be the true error covariance."""
    flt = ConstantAccelerationFilter(n, q, r_p, r_v, initial_velocity_var=1.0, initial_acceleration_var=1.0)
    x = np.zeros((n, 3))
    x[:, 2] = rng.standard_normal(n)                       # a ~ N(0, initial_acceleration_var)
    t = 0.0
    nees = []
    for k in range(steps):
        if k:
            dt = dt_of_step(k)
            t += dt
            L = np.linalg.cholesky(process_noise(dt, q) + 1e-30 * np.eye(3))
            x = x @ transition(dt).T + (L @ rng.standard_normal((3, n))).T
        p = x[:, 0] + math.sqrt(r_p) * rng.standard_normal(n)
        v = None if r_v is None else x[:, 1] + math.sqrt(r_v) * rng.standard_normal(n)
        if k == 0 and r_v is None:
            x[:, 1] = 0.0                                   # the filter starts with v = 0 ...
            x[:, 1] += rng.standard_normal(n)               # ... and variance initial_velocity_var = 1
        est = flt.update(t, p, v)
        e = np.stack([x[:, 0] - est.position, x[:, 1] - est.velocity, x[:, 2] - est.acceleration], axis=1)
        nees.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(flt.covariance), e))
    return np.array(nees)


@pytest.mark.parametrize("r_v", [None, 1e-4])
def test_nees_on_trajectories_of_its_own_model_is_chi_square_3(r_v):
    rng = np.random.default_rng(11)
    nees = _white_jerk_run(10.0, 1e-6, r_v, lambda k: 1e-3, 2000, rng, n=20)
    # 20 channels x 2000 steps of a chi-square(3) variable: the mean is 3 within a few percent
    # (samples are correlated in time, so compare loosely)
    assert np.mean(nees) == pytest.approx(3.0, rel=0.1)
    assert np.mean(nees < 14.16) > 0.99                    # chi2(3) 99.7 % quantile


def test_nees_with_variable_steps():
    rng = np.random.default_rng(5)
    steps = rng.uniform(2e-4, 2e-2, 3000)
    nees = _white_jerk_run(10.0, 1e-6, 1e-4, lambda k: steps[k], 3000, rng, n=10)
    assert np.mean(nees) == pytest.approx(3.0, rel=0.1)


def test_sinusoid_with_noise_stays_within_its_three_sigma_band():
    """A 5 cm, 1 Hz load motion measured at 1 kHz with the load tasks' noise (1 mm, 1 cm/s), the
    configured q: the acceleration error is inside the filter's 3-sigma band (a smooth signal has
    less jerk than the white-jerk model, so the filter is conservative, never overconfident)."""
    flt = ConstantAccelerationFilter.from_config(Config.load(LOAD_CONFIG).table("filter"), n_channels=1)
    rng = np.random.default_rng(2)
    A, w, dt = 0.05, 2 * math.pi * 1.0, 1e-3
    err, std = [], []
    for k in range(5000):
        t = k * dt
        p = A * math.sin(w * t) + 1e-3 * rng.standard_normal()
        v = A * w * math.cos(w * t) + 1e-2 * rng.standard_normal()
        est = flt.update(t, [p], [v])
        err.append(est.acceleration[0] + A * w * w * math.sin(w * t))
        std.append(math.sqrt(est.acceleration_var[0]))
    err, std = np.array(err[1000:]), np.array(std[1000:])
    assert np.mean(np.abs(err) < 3 * std) > 0.997
    assert np.mean((err / std) ** 2) < 1.0                 # NEES below 1: conservative
    # and useful: rms error 0.23 m/s^2 measured on a 2 m/s^2 acceleration amplitude
    assert math.sqrt(np.mean(err ** 2)) < 0.15 * A * w * w


def test_load_acceleration_on_the_plant_matches_ground_truth():
    """b1_z1_load (task load_sin_w2), the robot swaying: the filter on the plant's noisy load
    position/velocity (world) estimates the load's true acceleration (object_acc) within its own
    3-sigma band; measured rms error 0.2 m/s^2 per axis."""
    from estimation_test_support import run_standing

    run = run_standing(2.0, sway=True, task="load_sin_w2", arm_kd=0.5)
    flt = ConstantAccelerationFilter.from_config(Config.load(LOAD_CONFIG).table("filter"))
    est = [flt.update(t, p, v) for t, p, v in zip(run.t, run.object_q, run.object_v)]
    a_hat = np.array([e.acceleration for e in est])
    std = np.sqrt(np.array([e.acceleration_var for e in est]))
    after = run.t > 0.5
    err = a_hat[after] - run.object_acc[after]
    assert run.object_acc[after, 2].std() > 0.1                # the load does move
    assert np.all(np.sqrt(np.mean(err ** 2, axis=0)) < 0.3)
    assert np.mean(np.abs(err) < 3 * std[after]) > 0.99


def test_door_acceleration_on_the_plant_matches_ground_truth():
    """b1_z1_door (task door_human: random pushes from 1 s), the grasping robot swaying: the door
    filter's angular acceleration against the hinge's true one; measured 0.16 rad/s^2 rms."""
    from estimation_test_support import run_standing

    run = run_standing(3.0, sway=True, task="door_human", arm_kd=0.5)
    flt = ConstantAccelerationFilter.from_config(Config.load(DOOR_CONFIG).table("filter"))
    est = [flt.update(t, p, v) for t, p, v in zip(run.t, run.object_q, run.object_v)]
    a_hat = np.array([e.acceleration for e in est])
    std = np.sqrt(np.array([e.acceleration_var for e in est]))
    after = run.t > 0.5
    err = a_hat[after] - run.object_acc[after]
    assert np.ptp(run.object_q[after]) > 0.01                 # rad: the door does move
    assert math.sqrt(np.mean(err ** 2)) < 0.25
    assert np.mean(np.abs(err) < 3 * std[after]) > 0.99


@pytest.mark.parametrize("variable_dt", [False, True])
def test_exact_on_a_noiseless_quadratic_after_convergence(variable_dt):
    p0, v0, a0 = np.array([0.3, -1.0, 2.0]), np.array([0.5, 0.0, -0.2]), np.array([-9.81, 1.6, 0.4])
    flt = ConstantAccelerationFilter(3, 10.0, 1e-6, 1e-4, 1.0, 100.0)
    rng = np.random.default_rng(0)
    t = 0.0
    for k in range(3000):
        if k:
            t += rng.uniform(1e-4, 5e-3) if variable_dt else 1e-3
        est = flt.update(t, p0 + v0 * t + 0.5 * a0 * t * t, v0 + a0 * t)
    np.testing.assert_allclose(est.acceleration, a0, rtol=0, atol=1e-7)
    np.testing.assert_allclose(est.velocity, v0 + a0 * t, atol=1e-9)
    # position only, too
    flt = ConstantAccelerationFilter(3, 10.0, 1e-6, None, 1.0, 100.0)
    for k in range(3000):
        t = k * 1e-3
        est = flt.update(t, p0 + v0 * t + 0.5 * a0 * t * t)
    np.testing.assert_allclose(est.acceleration, a0, atol=1e-6)


def test_channels_are_independent_and_per_channel_tuning_applies():
    rng = np.random.default_rng(4)
    q, rp = [1.0, 50.0], [1e-6, 4e-6]
    both = ConstantAccelerationFilter(2, q, rp, None, 1.0, 10.0)
    singles = [ConstantAccelerationFilter(1, q[i], rp[i], None, 1.0, 10.0) for i in range(2)]
    t = 0.0
    for _ in range(300):
        t += rng.uniform(1e-3, 1e-2)
        z = rng.standard_normal(2)
        e = both.update(t, z)
        for i in range(2):
            s = singles[i].update(t, z[i:i + 1])
            assert e.acceleration[i] == pytest.approx(s.acceleration[0], rel=1e-12, abs=1e-12)
            assert e.acceleration_var[i] == pytest.approx(s.acceleration_var[0], rel=1e-12)


def test_prediction_and_equal_stamps():
    flt = ConstantAccelerationFilter(1, 1.0, 1e-6, None, 1.0, 1.0)
    flt.update(0.0, [0.0])
    flt.state[0] = [1.0, 2.0, 4.0]
    e = flt.predict(0.5)
    assert e.position[0] == pytest.approx(1.0 + 2.0 * 0.5 + 0.5 * 4.0 * 0.25)
    assert e.velocity[0] == pytest.approx(2.0 + 4.0 * 0.5)
    P = flt.covariance.copy()
    flt.update(0.5, [e.position[0]])                       # same stamp: a measurement update only
    assert flt.covariance[0, 0, 0] < P[0, 0, 0]


def test_bad_input():
    flt = ConstantAccelerationFilter(3, 1.0, 1e-6, 1e-4, 1.0, 1.0)
    with pytest.raises(ValueError, match="before the first update"):
        flt.predict(0.0)
    flt.update(0.0, np.zeros(3), np.zeros(3))
    before = flt.state.copy()
    with pytest.raises(ValueError, match="position must be finite"):
        flt.update(0.1, [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="velocity must have shape"):
        flt.update(0.1, np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="time must not go back"):
        flt.update(-0.1, np.zeros(3))
    with pytest.raises(ValueError, match="t must be finite"):
        flt.update(float("nan"), np.zeros(3))
    np.testing.assert_array_equal(flt.state, before)
    assert flt.stamp == 0.0
    with pytest.raises(ValueError, match="no r_velocity"):
        ConstantAccelerationFilter(1, 1.0, 1e-6, None, 1.0, 1.0).update(0.0, [0.0], [0.0])
    with pytest.raises(ValueError, match="q_jerk"):
        ConstantAccelerationFilter(2, [1.0, -1.0], 1e-6, None, 1.0, 1.0)
    with pytest.raises(ValueError, match="r_position"):
        ConstantAccelerationFilter(2, 1.0, [1e-6, 1e-6, 1e-6], None, 1.0, 1.0)
    with pytest.raises(ValueError, match="inputs must hold 'position'"):
        flt.step(0.2, {"velocity": np.zeros(3)})


def test_skip_policy_predicts_and_counts():
    flt = ConstantAccelerationFilter(1, 1.0, 1e-6, 1e-4, 1.0, 1.0, on_invalid="skip")
    with pytest.raises(ValueError):                         # nothing to predict from yet
        flt.update(0.0, [np.nan])
    flt.update(0.0, [0.0], [1.0])
    e = flt.update(0.1, [np.inf], [1.0])
    assert flt.rejected == 1 and e.stamp == 0.1
    assert e.position[0] == pytest.approx(0.1)              # predicted with v = 1


def test_configs_load_and_name_bad_keys():
    load = ConstantAccelerationFilter.from_config(Config.load(LOAD_CONFIG).table("filter"))
    door = ConstantAccelerationFilter.from_config(Config.load(DOOR_CONFIG).table("filter"))
    assert load.n == 3 and door.n == 1 and load.r_velocity is not None
    out = door.step(0.0, {"position": np.array([0.1]), "velocity": np.array([0.0])})
    assert set(out) == {"stamp", "position", "velocity", "acceleration", "acceleration_var"}
    bad = Config.load(LOAD_CONFIG).with_overrides(["filter.q_jerk=-3"]).table("filter")
    with pytest.raises(ConfigError, match="filter.q_jerk"):
        ConstantAccelerationFilter.from_config(bad)
    bad = Config.load(LOAD_CONFIG).with_overrides(["filter.r_position=[1e-6, 1e-6]"]).table("filter")
    with pytest.raises(ConfigError, match="filter.r_position"):
        ConstantAccelerationFilter.from_config(bad)


@pytest.mark.parametrize("r_v", [None, [2e-4, 5e-3]])
def test_channel_updates_equal_the_matrix_form_kalman_filter(r_v):
    """The filter's batched predict / correct against the textbook matrix form, step by step:
    x <- F x, P <- F P F' + Q; K = P H' (H P H' + R)^-1, x <- x + K (z - H x),
    P <- (I - K H) P (I - K H)' + K R K' (H the measured rows of I)."""
    rng = np.random.default_rng(11)
    q, r_p = [3.0, 40.0], [1e-5, 3e-4]
    flt = ConstantAccelerationFilter(2, q, r_p, r_v, initial_velocity_var=2.0, initial_acceleration_var=5.0)
    m = 1 if r_v is None else 2
    H = np.eye(3)[:m]
    t, x, P = 0.0, None, None
    for k in range(200):
        if k:
            t += rng.choice([1e-3, 1e-3, 2.5e-3, rng.uniform(1e-4, 0.05)])
        p = rng.normal(size=2)
        v = None if r_v is None else rng.normal(size=2)
        flt.update(t, p, v)
        if k == 0:
            x, P = flt.state.copy(), flt.covariance.copy()
            t_prev = t
            continue
        dt = t - t_prev
        t_prev = t
        F = transition(dt)
        for i in range(2):
            xi = F @ x[i]
            Pi = F @ P[i] @ F.T + process_noise(dt, q[i])
            R = np.diag([r_p[i]] if r_v is None else [r_p[i], r_v[i]])
            z = np.array([p[i]] if r_v is None else [p[i], v[i]])
            K = Pi @ H.T @ np.linalg.inv(H @ Pi @ H.T + R)
            x[i] = xi + K @ (z - H @ xi)
            A = np.eye(3) - K @ H
            P[i] = A @ Pi @ A.T + K @ R @ K.T
        np.testing.assert_allclose(flt.state, x, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(flt.covariance, P, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(flt.covariance, flt.covariance.transpose(0, 2, 1), rtol=1e-12, atol=1e-18)


def test_alternating_steps_of_a_tick_grid_reuse_their_discretisation(monkeypatch):
    """400 Hz on a 1 ms grid steps 2, 3, 2, 3 ... ms: F(dt), Q(dt) are computed once per step
    length, and the result equals a filter that recomputes them every step."""
    import robot_stack.estimation.acceleration_filter as af

    calls = []
    real = af.transition
    monkeypatch.setattr(af, "transition", lambda dt: calls.append(dt) or real(dt))
    cached = ConstantAccelerationFilter(1, [20.0], [1e-6], [1e-4], initial_velocity_var=1.0, initial_acceleration_var=1.0)
    fresh = ConstantAccelerationFilter(1, [20.0], [1e-6], [1e-4], initial_velocity_var=1.0, initial_acceleration_var=1.0)
    rng = np.random.default_rng(3)
    t = 0.0
    for k in range(40):
        t = round(t + (0.002 if k % 2 else 0.003), 9)
        p, v = rng.normal(size=1), rng.normal(size=1)
        fresh._cached = []            # forget: recompute every step
        a, b = cached.update(t, p, v), fresh.update(t, p, v)
        np.testing.assert_allclose(a.acceleration, b.acceleration, rtol=1e-12)   # dt differs in its last bits
    assert len(calls) == 2 + 39       # cached: one per step length; fresh: every step after the first


def _reference_filter_run(n, q, r_p, r_v, init_v, init_a, readings):
    """A plain per-channel Kalman filter (3x3 numpy, no batching, no caching) on readings
    (t, p (n,) or None, v (n,) or None; p None: a rejected reading, predict only): per update
    the (n, 3) states and (n, 3, 3) covariances."""
    x, P, t_prev, out = np.zeros((n, 3)), np.zeros((n, 3, 3)), None, []
    for t, p, v in readings:
        for i in range(n):
            if t_prev is None:                                  # the first reading sets p (and v)
                x[i] = [p[i], 0.0 if v is None else v[i], 0.0]
                P[i] = np.diag([r_p[i], init_v[i] if v is None else r_v[i], init_a[i]])
                continue
            dt = t - t_prev
            if dt > 0.0:
                F = transition(dt)
                x[i] = F @ x[i]
                P[i] = F @ P[i] @ F.T + process_noise(dt, q[i])
            if p is None:
                continue
            H = np.eye(3)[:1] if v is None else np.eye(3)[:2]
            R = np.diag([r_p[i]] if v is None else [r_p[i], r_v[i]])
            z = np.array([p[i]] if v is None else [p[i], v[i]])
            K = P[i] @ H.T @ np.linalg.inv(H @ P[i] @ H.T + R)
            x[i] = x[i] + K @ (z - H @ x[i])
            A = np.eye(3) - K @ H
            P[i] = A @ P[i] @ A.T + K @ R @ K.T                 # Joseph form
        t_prev = t
        out.append((x.copy(), P.copy()))
    return out


@pytest.mark.parametrize("measure_velocity", [True, False])
def test_equals_a_per_channel_reference_filter_on_a_400_hz_tick_grid(measure_velocity):
    """400 Hz on a 1 ms grid (steps 2, 3, 2, 3 ... ms, stamps k * 1e-3 s as the plant's, so the
    cached F, Q serve steps that differ in their last bits), 3 channels with their own q and
    variances, a noisy motion of each; with a velocity filter, the velocity on 4 of 5 readings
    (position only on the rest); every 37th reading NaN (on_invalid = "skip": predict only).
    After every update the state and covariance equal `_reference_filter_run`'s to 1e-12 of their
    scale: each state column's largest magnitude, sqrt(P_ii P_jj) for P_ij (the filter writes the
    products out on floats; the reference is numpy's matrix products: the two round differently)."""
    n = 3
    q, r_p, init_v, init_a = [10.0, 3.0, 40.0], [1e-6, 4e-6, 1e-5], [1.0, 2.0, 0.5], [100.0, 10.0, 50.0]
    r_v = [1e-4, 4e-4, 2e-3] if measure_velocity else None
    flt = ConstantAccelerationFilter(n, q, r_p, r_v, init_v, init_a, on_invalid="skip")
    rng = np.random.default_rng(17)
    amplitude, omega, phase = np.array([0.05, 0.02, 0.3]), np.array([6.0, 12.0, 3.0]), rng.uniform(0, 6, n)
    readings, tick_ms = [], 0
    for k in range(400):
        tick_ms += 0 if k == 0 else (2 if k % 2 else 3)
        t = tick_ms * 1e-3
        p = amplitude * np.sin(omega * t + phase) + np.sqrt(r_p) * rng.standard_normal(n)
        v = amplitude * omega * np.cos(omega * t + phase) + 0.01 * rng.standard_normal(n)
        if k and k % 37 == 0:
            p = p.copy()
            p[1] = np.nan
            readings.append((t, None, None, p, v if measure_velocity else None))
        else:
            with_v = measure_velocity and k % 5 != 4
            readings.append((t, p, v if with_v else None, p, v if with_v else None))
    reference = _reference_filter_run(n, q, r_p, r_v, init_v, init_a, [r[:3] for r in readings])
    for (t, _, _, p, v), (x_ref, P_ref) in zip(readings, reference):
        est = flt.update(t, p, v)
        x_scale = np.abs(x_ref).max(axis=0)                        # (3,): p, v, a
        P_scale = np.sqrt(np.einsum("nii,njj->nij", P_ref, P_ref))
        assert np.all(np.abs(flt.state - x_ref) <= 1e-12 * x_scale), (t, flt.state - x_ref)
        assert np.all(np.abs(flt.covariance - P_ref) <= 1e-12 * P_scale), (t, flt.covariance - P_ref)
        np.testing.assert_array_equal(est.acceleration, flt.state[:, 2])
        np.testing.assert_array_equal(est.acceleration_var, flt.covariance[:, 2, 2])
    assert flt.rejected == len(readings) // 37 and est.stamp == readings[-1][0]
    assert np.abs(x_ref[:, 2]).max() > 0.5                         # the motion does accelerate (m/s^2)
