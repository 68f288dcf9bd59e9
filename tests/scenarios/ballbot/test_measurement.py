"""The acceleration-error measurement (ErrorSampler) and the Kalman filter's sigma_r derived from it."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel
from robot_stack.scenarios.ballbot.closed_loop import (Z_INDEX, ErrorSampler, acceleration_kernel, kalman_sigma_r,
                                                      sampler_noise_var, slope_noise_var, slope_weights,
                                                      velocity_noise_std)
from robot_stack.scenarios.ballbot.ocp import ERROR_INPUTS, ERROR_OUTPUTS
from robot_stack.scenarios.ballbot.scenario import SCENARIO
from sim_bridge.tasks import load_task

DT = 1e-3


def test_slope_weights_give_the_least_squares_slope():
    rng = np.random.default_rng(0)
    t = np.arange(9) * 0.02
    v = rng.normal(size=9)
    expected = np.polyfit(t, v, 1)[0]
    assert slope_weights(9, 0.02) @ v == pytest.approx(expected, rel=1e-12)
    np.testing.assert_allclose(slope_weights(2, 0.5), [-2.0, 2.0])  # two points: the difference quotient


def test_acceleration_kernel_is_a_positive_window_summing_to_one_and_exact_for_the_step_recursion():
    c = acceleration_kernel(14, DT)
    assert c.shape == (13,) and np.all(c > 0) and c.sum() == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(c, c[::-1], atol=1e-15)  # symmetric about the window centre
    a = np.random.default_rng(1).normal(size=13)
    v = np.concatenate([[0.3], 0.3 + DT * np.cumsum(a)])  # v_{s+1} = v_s + dt a_s
    assert slope_weights(14, DT) @ v == pytest.approx(c @ a, rel=1e-10)


def test_slope_noise_variance_closed_form():
    # 12 sigma^2 / (dt^2 n (n^2 - 1)), and 2 sigma^2 / h^2 for the two-point difference
    assert slope_noise_var(np.array([0.01]), 14, DT)[0] == pytest.approx(12 * 0.01**2 / (DT**2 * 14 * (14**2 - 1)))
    assert slope_noise_var(np.array([0.01]), 2, 0.014)[0] == pytest.approx(2e-4 / 0.014**2)
    with pytest.raises(ValueError, match="n_points"):
        slope_weights(1, DT)
    with pytest.raises(ValueError, match="spacing_s"):
        slope_weights(5, 0.0)


class _KnownNominal:
    """A 'nominal model' whose acceleration is the true one minus a known error e(t)."""

    def __init__(self, accel, error):
        self.accel, self.error, self.t = accel, error, 0

    def __call__(self, q, v, u):
        a = self.accel(self.t) - self.error(self.t)
        self.t += 1
        return a


def _drive(sampler, accel, n_steps, noise_std=0.0, rng=None):
    """Integrate v_{s+1} = v_s + dt a_s for 8 states; sample every `window` steps like the closed loop."""
    v = np.zeros(8)
    q = np.zeros(8)
    samples, states = [], []
    for s in range(n_steps):
        meas = v + (noise_std * rng.normal(size=8) if noise_std else 0.0)
        sampler.record(q + s, meas, np.zeros(6))
        states.append(np.concatenate([q + s, meas]))
        v = v + DT * accel(s)
        if (s + 1) % sampler.window == 0:
            now = v + (noise_std * rng.normal(size=8) if noise_std else 0.0)
            samples.append((s + 1, sampler.sample(now)))
        else:
            assert sampler.sample(v) is None
    return samples, np.array(states)


def test_sampler_returns_the_kernel_weighted_error_and_state_of_non_overlapping_windows():
    W = 14
    accel = lambda s: np.sin(0.01 * s + np.arange(8))  # noqa: E731  true per-step accelerations
    error = lambda s: 2.5 + 0.5 * np.cos(0.02 * s + np.arange(8))  # noqa: E731
    sampler = ErrorSampler(_KnownNominal(accel, error), W, DT)
    samples, states = _drive(sampler, accel, 5 * W)
    c = acceleration_kernel(W, DT)
    assert [i for i, _ in samples] == [W, 2 * W, 3 * W, 4 * W, 5 * W]
    for i, (z, y) in samples:
        steps = np.arange(i - W + 1, i)  # the window's W - 1 steps (v_{i-W+1} .. v_i)
        np.testing.assert_allclose(y, c @ np.array([error(s) for s in steps]), atol=1e-9)
        np.testing.assert_allclose(z, (c @ states[steps])[Z_INDEX], atol=1e-12)


def test_sampler_noise_matches_its_variance_and_is_uncorrelated_between_samples():
    W, sigma = 14, 0.01
    zero = lambda s: np.zeros(8)  # noqa: E731
    sampler = ErrorSampler(_KnownNominal(zero, zero), W, DT)
    samples, _ = _drive(sampler, zero, 3000 * W, noise_std=sigma, rng=np.random.default_rng(3))
    y = np.array([s[1] for _, s in samples])
    expected = slope_noise_var(np.array([sigma]), W, DT)[0]
    np.testing.assert_allclose(y.var(axis=0), expected, rtol=0.1)
    lag1 = [np.corrcoef(y[1:, j], y[:-1, j])[0, 1] for j in range(8)]
    assert np.max(np.abs(lag1)) < 0.1  # windows share no velocity (the two-point version has -0.5)
    assert expected < 0.5 * slope_noise_var(np.array([sigma]), 2, W * DT)[0]


def test_sampler_rejects_a_window_without_a_slope():
    with pytest.raises(ValueError, match="window"):
        ErrorSampler(lambda q, v, u: np.zeros(8), 1, DT)


def test_velocity_noise_follows_the_task_noise_table():
    noise = load_task("ballbot_perturbed").noise_table()
    sv = velocity_noise_std(noise, "sensors")
    np.testing.assert_allclose(sv, [noise.number("ball_vel_xy")] * 2 + [noise.number("imu_gyro_body")] * 3
                               + [noise.number("joint_v")] * 3)
    np.testing.assert_array_equal(velocity_noise_std(noise, "ground_truth"), np.zeros(8))
    with pytest.raises(ValueError, match="source"):
        velocity_noise_std(noise, "mocap")
    settings = SCENARIO.settings(["closed_loop.state_source=sensors"])
    np.testing.assert_allclose(sampler_noise_var(settings, "ballbot_perturbed"),
                               slope_noise_var(sv, settings.learning.accel_window, DT))


def _offset_model(noise_var):
    comps = [ComponentModel(ConstantFeatures(13), prior_var=[1.0], noise_var=[nv]) for nv in noise_var]
    return ErrorModel(comps, input_names=ERROR_INPUTS, output_names=ERROR_OUTPUTS)


def test_kalman_sigma_r_is_the_true_noise_variance_with_a_floor_by_default():
    model = _offset_model([1e-6, 0.2, 0.3, 1e-6, 0.1, 1.0, 2.0, 0.05])
    lrn = SCENARIO.settings(["learning.sigma_r_min=0.01"]).learning
    assert lrn.sigma_r_mode == "true_variance"
    meas = np.array([0.44, 0.0, 0.3, 0.005, 0.44, 0.44, 0.1, 0.2])
    np.testing.assert_array_equal(kalman_sigma_r(lrn, model, meas), np.maximum(meas, 0.01))


def test_kalman_sigma_r_option_is_measurement_plus_model_residual_with_a_floor():
    model = _offset_model([1e-6, 0.2, 0.3, 1e-6, 0.1, 1.0, 2.0, 0.05])
    meas = np.full(8, 0.44)
    lrn = SCENARIO.settings(["learning.sigma_r_mode=noise_plus_residual", "learning.sigma_r_min=0.01"]).learning
    np.testing.assert_allclose(kalman_sigma_r(lrn, model, meas),
                               meas + np.array([1e-6, 0.2, 0.3, 1e-6, 0.1, 1.0, 2.0, 0.05]))
    floor = kalman_sigma_r(lrn, model, np.zeros(8))
    assert floor[0] == 0.01 and floor[6] == pytest.approx(2.0)
    fixed = SCENARIO.settings(["learning.sigma_r_mode=fixed", "learning.sigma_r=0.7"]).learning
    np.testing.assert_array_equal(kalman_sigma_r(fixed, model, meas), np.full(8, 0.7))
    with pytest.raises(ValueError, match="measurement_var"):
        kalman_sigma_r(lrn, model, np.full(3, 0.1))


def test_sigma_q_per_model_overrides_the_common_value():
    from robot_stack.scenarios.ballbot.closed_loop import kalman_sigma_q

    lrn = SCENARIO.settings(["learning.sigma_q=2e-5", "learning.sigma_q_per_model.offset=3e-4"]).learning
    assert kalman_sigma_q(lrn, "offset") == 3e-4
    assert kalman_sigma_q(lrn, "some_other_model") == 2e-5
