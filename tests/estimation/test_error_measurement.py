"""ErrorMeasurement: y = a_hat - f_n(x, u) recovers a known disturbance; rows fit TaskData / KalmanAdapter."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from robot_stack.config import Config, repo_configs_dir
from robot_stack.estimation import ConstantAccelerationFilter, ErrorLog, ErrorMeasurement
from robot_stack.learning import ComponentModel, ConstantFeatures, ErrorModel, KalmanAdapter, TaskData
from robot_stack.models.object_models import DoorHinge, PointMassLoad

LOAD_CONFIG = repo_configs_dir() / "estimation" / "load_acceleration.toml"
DOOR_CONFIG = repo_configs_dir() / "estimation" / "door_acceleration.toml"
GRAVITY = np.array([0.0, 0.0, -9.81])
MASS = 1.0                      # kg, the load tasks' load
NOISE_P, NOISE_V = 1e-3, 1e-2   # m, m/s: the load tasks' object_q / object_v noise
SIM_DT, MEAS_DT = 1e-4, 1e-3    # s


def _load_measurement() -> ErrorMeasurement:
    cfg = Config.load(LOAD_CONFIG).table("error_measurement")
    f_n = PointMassLoad(MASS, GRAVITY).function("dynamics")      # (x, f, e) -> [v; v_dot]
    return ErrorMeasurement.from_config(cfg, f_n, locations=lambda x, u: x[2:3], output_rows=(5,))


def _simulate_load(disturbance, duration: float, seed: int):
    """A 1 kg point mass under gravity, a known force u and a disturbance d(z) [N, world z].

    u: gravity compensation plus a PD (on the filter's estimate, as a controller would) towards a
    height that moves 10 cm at 0.3 Hz. Integrated at 10 kHz, measured with noise at 1 kHz, u held.
    Yields (t, filter estimate, u, true z, true disturbance acceleration) per measurement.
    """
    rng = np.random.default_rng(seed)
    flt = ConstantAccelerationFilter.from_config(Config.load(LOAD_CONFIG).table("filter"))
    p, v = np.array([0.4, 0.0, 0.5]), np.zeros(3)
    kp, kd = 60.0, 15.0
    u = -MASS * GRAVITY
    substeps = int(round(MEAS_DT / SIM_DT))
    for k in range(int(round(duration / MEAS_DT))):
        t = k * MEAS_DT
        est = flt.update(t, p + NOISE_P * rng.standard_normal(3), v + NOISE_V * rng.standard_normal(3))
        d_true = disturbance(p[2]) / MASS
        yield t, est, u.copy(), p[2], d_true
        ref = np.array([0.4, 0.0, 0.5 + 0.1 * math.sin(2 * math.pi * 0.3 * t)])
        u = -MASS * GRAVITY + MASS * (kp * (ref - est.position) - kd * est.velocity)
        for _ in range(substeps):      # semi-implicit Euler with the force held
            a = (u + np.array([0.0, 0.0, disturbance(p[2])])) / MASS + GRAVITY
            v = v + SIM_DT * a
            p = p + SIM_DT * v


def test_y_is_the_disturbance_acceleration_of_a_sine_task():
    """Load task 'sin w = 2': d = 3 sin(2 pi 2 z) N on 1 kg. y = a_hat - f_n equals d / m up to the
    filter's acceleration error, inside its 3-sigma band."""
    meas = _load_measurement()
    disturbance = lambda z: 3.0 * math.sin(2 * math.pi * 2.0 * z)  # noqa: E731
    log = ErrorLog(meas)
    err, std, dist = [], [], []
    for t, est, u, z_true, d_true in _simulate_load(disturbance, 6.0, seed=1):
        x = np.concatenate([est.position, est.velocity])
        sample = meas.measure(t, est.acceleration[2:3], x, u)
        if t < 1.0:
            continue                    # the filter converging from a = 0
        log.append(sample)
        err.append(sample.y[0] - d_true)
        std.append(math.sqrt(est.acceleration_var[2]))
        dist.append(d_true)
        assert sample.z[0] == pytest.approx(z_true, abs=5 * NOISE_P)
    err, std = np.array(err), np.array(std)
    assert np.ptp(dist) > 4.0            # the task spans most of the sine (+-3 m/s^2)
    assert np.mean(np.abs(err) < 3 * std) > 0.99
    assert abs(np.mean(err)) < 0.05      # m/s^2: no bias
    assert math.sqrt(np.mean(err ** 2)) < 0.3   # measured about 0.2 m/s^2 (the filter's noise and lag)
    # the rows are a TaskData, names from the config
    data = log.task_data("load_sin_w2")
    assert isinstance(data, TaskData) and data.n_samples == len(err)
    assert data.input_names == ["load_z"] and data.output_names == ["load_acc_z"]
    np.testing.assert_allclose(data.y[:, 0] - np.array(dist), err)


def test_adapter_learns_a_constant_disturbance_from_the_samples():
    """Load task 1 (d = -1.6 N): the samples at 70 Hz feed KalmanAdapter.update(z, y) directly and an
    offset model's K converges to -1.6 m/s^2."""
    meas = _load_measurement()
    model = ErrorModel([ComponentModel(ConstantFeatures(1), prior_var=[4.0], noise_var=[0.04])],
                       input_names=meas.input_names, output_names=meas.output_names)
    adapter = KalmanAdapter(model, sigma_q=1e-6, sigma_r=0.04)
    every = round(1.0 / 70.0 / MEAS_DT)  # one error measurement per MPC tick
    for k, (t, est, u, _, _) in enumerate(_simulate_load(lambda z: -1.6, 4.0, seed=2)):
        if t < 0.5 or k % every:
            continue
        s = meas.step(t, {"a_hat": est.acceleration[2:3], "x": np.concatenate([est.position, est.velocity]),
                          "u": u})
        adapter.update(s["z"], s["y"])
    assert adapter.stacked_mean()[0] == pytest.approx(-1.6 / MASS, abs=0.05)


def test_casadi_function_and_callable_agree_and_rows_select():
    """Door: f_n = alpha_ddot of DoorHinge's nominal model (row 1 of its dynamics), as a CasADi Function
    with the error input zeroed, or as a Python callable; y = a_hat - f_n exactly."""
    door = DoorHinge(inertia=2.5, hinge_position=[1.0, -0.5, 0.0], hinge_axis=[0.0, 0.0, 1.0],
                     handle_position_at_zero=[0.6, -0.5, 1.0], damping=1.5)
    cfg = Config.load(DOOR_CONFIG).table("error_measurement")
    via_casadi = ErrorMeasurement.from_config(cfg, door.function("dynamics"), locations=lambda x, u: x,
                                              output_rows=(1,))

    def alpha_ddot(x, u):
        return np.array([float(ca.evalf(door.angular_acceleration(x[0], x[1], u)))])
    via_python = ErrorMeasurement.from_config(cfg, alpha_ddot, locations=lambda x, u: x)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, u, a_hat = rng.normal(size=2), rng.normal(size=3) * 20, rng.normal(size=1)
        a = via_casadi.measure(0.0, a_hat, x, u)
        b = via_python.measure(0.0, a_hat, x, u)
        # by hand: I alpha_ddot = axis . ((p - o) x f) - d alpha_dot
        arm = np.asarray(ca.evalf(door.handle_position(x[0]))).ravel() - door.hinge_position
        by_hand = (np.cross(arm, u) @ door.hinge_axis - 1.5 * x[1]) / 2.5
        np.testing.assert_allclose(a.y, a_hat - by_hand, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(a.y, b.y, rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(a.z, x)
    assert via_casadi.input_names == ["door_angle", "door_rate"]


@pytest.mark.parametrize("field", ["a_hat", "x", "u", "z"])
def test_nan_is_rejected_and_nothing_is_recorded(field):
    meas = _load_measurement()
    log = ErrorLog(meas)
    args = {"a_hat": np.array([0.1]), "x": np.zeros(6), "u": np.array([0.0, 0.0, 9.81]), "z": np.array([0.5])}
    log.append(meas.measure(0.0, **args))
    args[field] = np.full_like(args[field], np.nan)
    with pytest.raises(ValueError, match=field):
        log.append(meas.measure(0.1, **args))
    assert len(log) == 1


def test_bad_shapes_and_bad_models():
    meas = _load_measurement()
    with pytest.raises(ValueError, match="a_hat must have 1 entries"):
        meas.measure(0.0, np.zeros(3), np.zeros(6), np.zeros(3))
    with pytest.raises(ValueError, match="x has 5 entries"):
        meas.measure(0.0, np.zeros(1), np.zeros(5), np.zeros(3))
    with pytest.raises(ValueError, match="t must be finite"):
        meas.measure(float("inf"), np.zeros(1), np.zeros(6), np.zeros(3))
    no_rows = ErrorMeasurement(PointMassLoad(MASS, GRAVITY).function("dynamics"), ["load_z"], ["load_acc_z"])
    with pytest.raises(ValueError, match="set output_rows"):
        no_rows.measure(0.0, np.zeros(1), np.zeros(6), np.zeros(3), z=[0.5])
    with pytest.raises(ValueError, match="z not given"):
        no_rows.measure(0.0, np.zeros(1), np.zeros(6), np.zeros(3))
    nan_model = ErrorMeasurement(lambda x, u: np.array([np.nan]), ["z0"], ["e0"])
    with pytest.raises(ValueError, match="non-finite"):
        nan_model.measure(0.0, np.zeros(1), np.zeros(2), np.zeros(1), z=[0.0])
    with pytest.raises(ValueError, match="callable"):
        ErrorMeasurement(3.0, ["z0"], ["e0"])
    with pytest.raises(ValueError, match="unique"):
        ErrorMeasurement(lambda x, u: x, ["a", "a"], ["e0"])
    log = ErrorLog(meas)
    log.append(meas.measure(1.0, [0.0], np.zeros(6), np.zeros(3)))
    with pytest.raises(ValueError, match="before the last one"):
        log.append(meas.measure(0.5, [0.0], np.zeros(6), np.zeros(3)))
    with pytest.raises(ValueError, match="inputs must hold 'u'"):
        meas.step(2.0, {"a_hat": [0.0], "x": np.zeros(6)})


def test_buffered_casadi_nominal_equals_function_call_and_returns_fresh_arrays():
    """The nominal Function on bound buffers gives Function.call's numbers bit for bit (extra
    inputs zero), for every output row and with rows picked; y and z of two samples share nothing."""
    f_n = PointMassLoad(MASS, GRAVITY).function("dynamics")
    all_rows = ErrorMeasurement(f_n, ["load_z"], [f"x_dot_{i}" for i in range(6)], locations=lambda x, u: x[2:3])
    meas = _load_measurement()
    rng = np.random.default_rng(4)
    previous = None
    for _ in range(10):
        x, u, a_hat = rng.normal(size=6), rng.normal(size=3) * 10, rng.normal(size=6)
        want = np.asarray(f_n(x, u, np.zeros(f_n.size1_in(2)))).ravel()
        np.testing.assert_array_equal(all_rows.measure(0.0, a_hat, x, u).y, a_hat - want)
        s = meas.measure(0.0, a_hat[5:6], x, u)
        np.testing.assert_array_equal(s.y, a_hat[5:6] - want[5:6])
        if previous is not None:
            assert not np.shares_memory(s.y, previous.y) and not np.shares_memory(s.z, previous.z)
        previous = s
