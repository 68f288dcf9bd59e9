"""The generated all-channel update equals the per-channel scalar code on Python floats, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from robot_stack import codegen
from robot_stack.estimation import ConstantAccelerationFilter
from robot_stack.estimation.acceleration_update import (BatchedUpdate, channel_correct_position,
                                                        channel_correct_position_velocity, channel_predict, full,
                                                        upper)


def _float_update(x, P, step, p, v, r_p, r_v):
    """The same update on Python floats, channel by channel: (x (n, 3), P (n, 3, 3))."""
    n = len(p)
    xs, Ps = [], []
    for i in range(n):
        xi, Pi = tuple(x[i].tolist()), upper(P[i].reshape(-1).tolist())
        if step is not None:
            s = step.tolist()
            xi, Pi = channel_predict(xi, Pi, s[0], s[1], s[2 + 6 * i:8 + 6 * i])
        if v is None:
            xi, Pi = channel_correct_position(xi, Pi, float(p[i]), float(r_p[i]))
        else:
            xi, Pi = channel_correct_position_velocity(xi, Pi, float(p[i]), float(v[i]), float(r_p[i]), float(r_v[i]))
        xs.append(xi)
        Ps.append(full(Pi))
    return np.array(xs), np.array(Ps).reshape(n, 3, 3)


@pytest.mark.parametrize("compiled", [True, False])
def test_batched_update_equals_the_float_channels_bit_for_bit(compiled):
    rng = np.random.default_rng(5)
    n = 3
    r_p, r_v = rng.uniform(1e-6, 1e-3, n), rng.uniform(1e-4, 1e-2, n)
    batch = BatchedUpdate(n, r_p, r_v, codegen.CodegenOptions(codegen=compiled, flags=("-O2", "-ffp-contract=off")))
    for k in range(30):
        A = rng.standard_normal((n, 3, 3))
        batch.state[:] = rng.standard_normal((n, 3))
        batch.covariance[:] = A @ A.transpose(0, 2, 1) + 0.1 * np.eye(3)
        x0, P0 = batch.state.copy(), batch.covariance.copy()
        dt = rng.uniform(1e-4, 0.05)
        step = None if k % 4 == 0 else np.concatenate([[dt, 0.5 * dt * dt], rng.uniform(0.0, 1e-3, 6 * n)])
        p, v = rng.standard_normal(n), (None if k % 3 == 1 else rng.standard_normal(n))
        batch.update(step, p, v)
        x_ref, P_ref = _float_update(x0, P0, step, p, v, r_p, r_v)
        np.testing.assert_array_equal(batch.state, x_ref)
        np.testing.assert_array_equal(batch.covariance, P_ref)
        np.testing.assert_array_equal(batch.estimate, np.concatenate([*x_ref.T, P_ref[:, 2, 2]]))


def test_no_predict_is_the_identity_then_the_correction():
    """A zero step (equal stamps) through the function's zero `step` input: the correction alone."""
    flt = ConstantAccelerationFilter(2, [3.0, 5.0], [1e-4, 2e-4], None, 1.0, 10.0)
    flt.update(0.0, [0.1, 0.2])
    flt.update(0.01, [0.12, 0.19])
    x, P = flt.state.copy(), flt.covariance.copy()
    flt.update(0.01, [0.13, 0.18])
    x_ref, P_ref = _float_update(x, P, None, [0.13, 0.18], None, flt.r_position, None)
    np.testing.assert_array_equal(flt.state, x_ref)
    np.testing.assert_array_equal(flt.covariance, P_ref)


def test_state_and_covariance_are_updated_in_place_and_estimates_are_fresh():
    flt = ConstantAccelerationFilter(3, 10.0, 1e-6, 1e-4, 1.0, 100.0)
    state, cov = flt.state, flt.covariance
    e0 = flt.update(0.0, np.zeros(3), np.zeros(3))
    e1 = flt.update(0.0025, np.full(3, 1e-3), np.full(3, 0.1))
    e2 = flt.update(0.005, np.full(3, 2e-3), np.full(3, 0.2))
    assert flt.state is state and flt.covariance is cov
    assert not np.shares_memory(e1.acceleration, e2.acceleration) and not np.shares_memory(e1.position, flt.state)
    assert np.all(e0.acceleration == 0.0) and np.all(e1.acceleration != e2.acceleration)
    flt.reset()
    assert flt.state is state and not flt.initialised and np.all(flt.state == 0.0)
